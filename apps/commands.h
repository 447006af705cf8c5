/// @file commands.h
/// @brief Subcommand registration and the CLI's error convention.
///
/// Exit codes: 0 success, 1 data error (one-line message on stderr), 2 usage error.
#pragma once

#include <CLI/CLI.hpp>

#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "strata/result.h"

namespace strata::apps {

/// Thrown by a subcommand for bad data or a failed operation; main prints
/// "strata: error: <message>" and exits 1.
struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The value of `r`, or a DataError with its message.
template <class T>
T Unwrap(Result<T> r) {
  if (!r.ok()) throw DataError(r.error().message);
  return std::move(r).value();
}
inline void Unwrap(Result<void> r) {
  if (!r.ok()) throw DataError(r.error().message);
}

/// `--boresight X,Y,Z` (degrees about body x, y, z, as strata slam prints it)
/// as a rotation vector in radians; a CLI::ValidationError naming the flag otherwise.
inline std::array<double, 3> ParseBoresightDeg(const std::string& text) {
  double v[3];
  char end = 0;
  if (std::sscanf(text.c_str(), "%lf,%lf,%lf%c", &v[0], &v[1], &v[2], &end) != 3 ||
      !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) || std::abs(v[0]) > 10 ||
      std::abs(v[1]) > 10 || std::abs(v[2]) > 10)
    throw CLI::ValidationError("--boresight",
                               "expected X,Y,Z in degrees (each within 10), got '" + text + "'");
  constexpr double kRad = 3.14159265358979323846 / 180;
  return {v[0] * kRad, v[1] * kRad, v[2] * kRad};
}

/// `strata log info|cat|sample`.
void RegisterLogCommands(CLI::App& app);
/// `strata simulate`.
void RegisterSimulateCommand(CLI::App& app);
/// `strata export tiles|dem|soundings`, `strata diff`.
void RegisterExportCommands(CLI::App& app);
/// `strata export soundings`, under the `export` command.
void AddSoundingsCommand(CLI::App* exp);
/// `strata eval dem`, under the `eval` command.
void AddDemEvalCommand(CLI::App* eval);
/// `strata localize`.
void RegisterLocalizeCommand(CLI::App& app);
/// `strata ingest`, `strata versions`, `strata verify`.
void RegisterStoreCommands(CLI::App& app);
/// `strata eval ape|rpe`, `strata calibrate`.
void RegisterEvalCommands(CLI::App& app);
/// `strata eval consistency`, under the `eval` command.
void AddConsistencyCommand(CLI::App* eval);
/// `strata slam`.
void RegisterSlamCommand(CLI::App& app);
/// `strata serve`, `strata token add`.
void RegisterServeCommands(CLI::App& app);
/// `strata fetch`, `strata watch` (clients/cpp).
void RegisterClientCommands(CLI::App& app);

}  // namespace strata::apps
