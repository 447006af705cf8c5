/// @file options_check.h
/// @brief Test helper of the options_valid tests of every library: an options struct's
/// IsValid accepts (ExpectValid) or refuses naming the field (EXPECT_REFUSED).
#pragma once

#include <gtest/gtest.h>

#include <limits>
#include <string>

namespace strata::testing {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Why `o` is refused (a failure, and "", if it is accepted).
template <class T>
std::string Why(const T& o) {
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  return why;
}

template <class T>
void ExpectValid(const T& o) {
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  EXPECT_TRUE(o.IsValid(nullptr));
}

}  // namespace strata::testing

/// `o` is refused with a message that names `field`.
#define EXPECT_REFUSED(o, field)                                          \
  do {                                                                    \
    const std::string why_ = ::strata::testing::Why(o);                   \
    EXPECT_NE(why_.find(field), std::string::npos) << "'" << why_ << "'"; \
  } while (0)
