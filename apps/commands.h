/// @file commands.h
/// @brief Subcommand registration and the CLI's error convention.
///
/// Exit codes: 0 success, 1 data error (one-line message on stderr), 2 usage error.
#pragma once

#include <CLI/CLI.hpp>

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
