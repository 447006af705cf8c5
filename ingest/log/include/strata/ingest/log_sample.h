/// @file log_sample.h
/// @brief Synthetic sample records of every type, for tests, docs and format benchmarks.
///
/// The values are plausible but not a physical simulation: `strata simulate` (sim/)
/// produces logs whose sensors agree with a ground truth.
#pragma once

#include <functional>

#include "strata/log.pb.h"

namespace strata::ingest {

/// A header as a real vehicle writes it: site near 40.7 N 8.1 W, extrinsics of every sensor.
proto::LogHeader SampleHeader();

/// Generates `seconds` of records of every payload type at realistic rates (IMU 200 Hz,
/// multibeam 10 Hz with 256 beams, DVL 5 Hz, ...), time-ordered, deterministic. Calls
/// `sink` once per record, so any length streams in constant memory.
void ForEachSampleRecord(double seconds, const std::function<void(const proto::LogRecord&)>& sink);

}  // namespace strata::ingest
