// Internal: what the HTTP session checks of a request's framing and reads of its header
// (Beast types, no session state; included by http_session.h).
#pragma once

#include <algorithm>
#include <boost/beast/http.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "strata/server/handler.h"
#include "strata/server/request_target.h"

namespace strata::server::http_session {

namespace beast = boost::beast;
namespace http = beast::http;

/// The request as the handler sees it: the method, the target and the headers the
/// handler and the session read (copying every header cost more than the rest of a
/// cached tile's answer).
inline HttpRequest ToRequest(const http::request_header<>& h) {
  HttpRequest r;
  r.method = std::string(h.method_string());
  r.target = std::string(h.target());
  static constexpr std::pair<http::field, const char*> kRead[] = {
      {http::field::accept_encoding, "accept-encoding"},
      {http::field::authorization, "authorization"},
      {http::field::expect, "expect"},
      {http::field::host, "host"},
      {http::field::if_none_match, "if-none-match"},
      {http::field::sec_websocket_protocol, "sec-websocket-protocol"}};
  for (const auto& [field, name] : kRead) {
    if (auto it = h.find(field); it != h.end()) r.headers[name] = std::string(it->value());
  }
  return r;
}

/// Whether a body read failed on bytes that break HTTP's framing (a bad chunk size or
/// chunk end), as opposed to a connection that ended or timed out.
inline bool IsMalformedBody(beast::error_code ec) {
  return ec && ec.category() == beast::error_code(http::error::bad_chunk).category() &&
         ec != http::error::partial_message && ec != http::error::end_of_stream &&
         ec != http::error::body_limit;
}

/// The name an uploader gives its log with `?name=` (its versions' provenance): 1 to 128
/// letters, digits, '.', '_' or '-', not starting with '.'. "upload-N.slog" when none is
/// given (N counts this server's uploads).
inline Result<std::string> UploadName(const Target& target, uint64_t n) {
  const auto name = target.Get("name");
  if (!name) return "upload-" + std::to_string(n) + ".slog";
  const bool ok = !name->empty() && name->size() <= 128 && name->front() != '.' &&
                  std::all_of(name->begin(), name->end(), [](char c) {
                    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') ||
                           (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
                  });
  if (!ok)
    return MakeError(ErrorCode::kInvalidArgument,
                     "query parameter 'name' must be 1 to 128 letters, digits, '.', '_' or '-', "
                     "not starting with '.'");
  return *name;
}

/// Whether an upload's body read failed writing the staged file (a file-size limit, a
/// full or read-only disk), as opposed to reading the connection.
inline bool IsStagingFailure(beast::error_code ec) {
  return ec == std::errc::file_too_large || ec == std::errc::no_space_on_device ||
         ec == std::errc::io_error || ec == std::errc::read_only_file_system ||
         ec == std::errc::permission_denied;
}

/// What RFC 9112 makes a server refuse before it reads a body: a status and a message,
/// or nothing. Transfer-Encoding must end in chunked and have no other coding (else the
/// body's end is unknown, and a body read as the next request smuggles one: 400, or
/// 501 for a coding this server does not implement; section 6.1, 6.3), and not come in
/// HTTP/1.0; HTTP/1.1 has exactly one Host and 1.0 at most one (section 3.2).
inline std::optional<std::pair<int, std::string>> CheckFraming(const http::request_header<>& h) {
  const auto hosts = h.count(http::field::host);
  if (hosts > 1 || (h.version() >= 11 && hosts == 0))
    return std::pair<int, std::string>(400, "a request needs exactly one Host header field");
  if (h.count(http::field::transfer_encoding) == 0) return std::nullopt;
  if (h.version() < 11)
    return std::pair<int, std::string>(400, "Transfer-Encoding in an HTTP/1.0 request");
  std::vector<std::string> codings;
  for (auto [it, end] = h.equal_range(http::field::transfer_encoding); it != end; ++it) {
    const std::string_view v(it->value().data(), it->value().size());
    size_t pos = 0;
    while (pos <= v.size()) {
      const size_t comma = std::min(v.find(',', pos), v.size());
      std::string_view item = v.substr(pos, comma - pos);
      while (!item.empty() && (item.front() == ' ' || item.front() == '\t')) item.remove_prefix(1);
      while (!item.empty() && (item.back() == ' ' || item.back() == '\t')) item.remove_suffix(1);
      std::string c(item);
      for (char& ch : c) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      if (!c.empty()) codings.push_back(std::move(c));  // RFC 9110 5.6.1: empty elements ignored
      pos = comma + 1;
    }
  }
  if (codings.empty() || codings.back() != "chunked" ||
      std::count(codings.begin(), codings.end(), "chunked") != 1)
    return std::pair<int, std::string>(
        400, "Transfer-Encoding must end in chunked, once (the body's length is unknown)");
  for (const auto& c : codings) {
    if (c != "chunked")
      return std::pair<int, std::string>(
          501, "transfer coding '" + c.substr(0, 32) + "' is not implemented (only chunked)");
  }
  return std::nullopt;
}

}  // namespace strata::server::http_session
