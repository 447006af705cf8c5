/// @file text_util.h
/// @brief Small message helpers shared by the evaluation and calibration sources.
#pragma once

#include <cstdio>
#include <string>
#include <utility>

#include "strata/result.h"

namespace strata::ingest::detail {

/// A number as a person writes it ("0.01", not "0.010000").
inline std::string Num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

inline Error Invalid(std::string message) {
  return MakeError(ErrorCode::kInvalidArgument, std::move(message));
}

}  // namespace strata::ingest::detail
