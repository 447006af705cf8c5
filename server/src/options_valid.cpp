/// @file options_valid.cpp
/// @brief IsValid of strata::server's options (ServerOptions, ServiceOptions), in the style
/// of TsdfOptions's: one rule a line, each written positively inside !( ). TicketOptions,
/// of strata::server_core, is in options_valid_core.cpp.
#include <chrono>
#include <cstdint>
#include <limits>
#include <string>

#include "strata/server/http_server.h"
#include "strata/server/tile_service.h"

namespace strata::server {
namespace {

/// A timer's duration: steady_clock::now() + d must not overflow.
constexpr std::chrono::milliseconds kMaxDuration = std::chrono::hours(24);

}  // namespace

bool ServiceOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(store_handles >= 1 && store_handles <= 256))
    return fail("store_handles must be in [1, 256]");
  // The diff cache evicts its first entry when full: it holds at least one.
  if (!(diff_cache_entries >= 1)) return fail("diff_cache_entries must be >= 1");
  return true;
}

bool ServerOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  using std::chrono::milliseconds;
  if (store_dir.empty()) return fail("store_dir must not be empty");
  if (!(bind.rfind(':') != std::string::npos)) return fail("bind must be host:port");
  // As `strata serve --threads`.
  if (!(threads >= 1 && threads <= 256)) return fail("threads must be in [1, 256]");
  if (!(tls_cert_file.empty() == tls_key_file.empty()))
    return fail("tls_cert_file and tls_key_file must be given both or neither");
  // Beast's header limit is 32-bit.
  if (!(max_header_bytes >= 1 && max_header_bytes <= std::numeric_limits<uint32_t>::max()))
    return fail("max_header_bytes must be in [1, 2^32 - 1]");
  if (!(max_body_bytes >= 1)) return fail("max_body_bytes must be >= 1");
  if (!(max_ingest_bytes >= 1)) return fail("max_ingest_bytes must be >= 1");
  if (!(max_ws_message_bytes >= 1)) return fail("max_ws_message_bytes must be >= 1");
  if (!(max_ws_ingest_frame_bytes >= 1)) return fail("max_ws_ingest_frame_bytes must be >= 1");
  if (!(ws_queue_messages >= 1)) return fail("ws_queue_messages must be >= 1");
  if (!(ws_stall_timeout >= milliseconds(0) && ws_stall_timeout <= kMaxDuration))
    return fail("ws_stall_timeout must be in [0, 24 h]");
  if (!(socket_send_buffer_bytes >= 1)) return fail("socket_send_buffer_bytes must be >= 1");
  if (!(max_connections >= 1)) return fail("max_connections must be >= 1");
  if (!(read_timeout > milliseconds(0) && read_timeout <= kMaxDuration))
    return fail("read_timeout must be in (0, 24 h]");
  if (!(idle_timeout > milliseconds(0) && idle_timeout <= kMaxDuration))
    return fail("idle_timeout must be in (0, 24 h]");
  if (!(poll_interval > milliseconds(0) && poll_interval <= kMaxDuration))
    return fail("poll_interval must be in (0, 24 h]");
  if (!(shutdown_grace >= milliseconds(0) && shutdown_grace <= kMaxDuration))
    return fail("shutdown_grace must be in [0, 24 h]");
  return true;
}

}  // namespace strata::server
