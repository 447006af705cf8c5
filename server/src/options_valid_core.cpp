/// @file options_valid_core.cpp
/// @brief IsValid of strata::server_core's options (TicketOptions), in the style of
/// TsdfOptions's. A file of its own: strata::server_core is a library of its own (the fuzz
/// build has it without strata::server).
#include <chrono>
#include <string>

#include "strata/server/auth.h"

namespace strata::server {

bool TicketOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  // steady_clock::now() + lifetime must not overflow.
  if (!(lifetime >= std::chrono::milliseconds(1) && lifetime <= std::chrono::hours(24)))
    return fail("lifetime must be in [1 ms, 24 h]");
  if (!(max_tickets >= 1 && max_tickets <= std::size_t{1} << 20))
    return fail("max_tickets must be in [1, 2^20]");
  return true;
}

}  // namespace strata::server
