// Fuzz the vehicle log reader: any bytes, with and without --skip-corrupt, must end in a
// clean end or a clear error, never a crash, hang or out-of-bounds read.
#include <cstddef>
#include <cstdint>
#include <string>

#include "strata/ingest/log_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace strata::ingest;
  for (bool skip : {false, true}) {
    auto reader = LogReader::FromBytes(std::string(reinterpret_cast<const char*>(data), size),
                                       {.skip_corrupt = skip, .chunk_bytes = 4096});
    if (!reader.ok()) continue;
    strata::proto::LogRecord record;
    while (true) {
      auto next = (*reader)->Next(record);
      if (!next.ok() || !*next) break;
    }
    if ((*reader)->offset() > size) __builtin_trap();
  }
  // The live-stream frame decoder sees the same bytes as one WebSocket message.
  strata::proto::LogRecord record;
  (void)DecodeFrame(data, size, record);
  return 0;
}
