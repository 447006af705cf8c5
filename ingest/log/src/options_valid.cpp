/// @file options_valid.cpp
/// @brief IsValid of strata::log's options (LogReaderOptions), in the style of TsdfOptions's.
#include "strata/ingest/log_reader.h"

namespace strata::ingest {

bool LogReaderOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  // The reader's window grows by a chunk at a time (at least 4096 bytes): a chunk is held
  // in memory, so it is bounded.
  if (!(chunk_bytes >= 4096 && chunk_bytes <= size_t{1} << 30))
    return fail("chunk_bytes must be in [4096, 2^30]");
  return true;
}

}  // namespace strata::ingest
