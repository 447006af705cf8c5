/// @file client.h
/// @brief The C++ client of a Strata server: what a VR integration links against
/// (`strata::client`). It speaks only the public HTTP API of DESIGN.md section 8 and the
/// README, with one keep-alive connection per Client.
///
/// Blocking calls with a timeout each; a Client is used from one thread at a time (give
/// each thread its own). Beast stays in the .cpp files.
///
/// @code
/// auto ep = strata::client::Endpoint::Parse("http://10.0.0.5:8080");
/// strata::client::Client c(*ep);
/// auto tj = c.GetJson("/tiles/dem.json");
/// auto tile = c.Get("/tiles/dem/19/271050/196340.png?v=12");
/// @endcode
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "strata/result.h"

namespace strata::client {

/// Where a server is: `http://HOST[:PORT][/PREFIX]` (a prefix when it is behind a
/// reverse proxy under a path). IPv6 hosts in brackets. https is not spoken by this
/// client: terminate TLS in front of it (SECURITY.md) or use a local tunnel.
struct Endpoint {
  std::string host;
  std::string port = "80";
  std::string prefix;  ///< "" or "/path" without a trailing slash

  /// Errors (kInvalidArgument): not http://, no host, a bad port, a query or fragment.
  static Result<Endpoint> Parse(std::string_view url);
  /// http://host:port/prefix
  std::string Url() const;
};

struct ClientOptions {
  /// Bearer token for servers whose reads (or the route) need one; "" = none.
  std::string token;
  /// Connect, and each request's write + read, separately.
  std::chrono::milliseconds timeout{30'000};
  /// Largest response body accepted.
  uint64_t max_body_bytes = uint64_t{256} << 20;
  /// False with a reason naming the field for a value out of range (Client::Get's).
  bool IsValid(std::string* why) const;
};

/// One HTTP response, whatever its status.
struct Response {
  int status = 0;
  std::string body;
  std::string etag;           ///< ETag header, quotes included; "" if none
  std::string content_type;   ///< "" if none
  std::string cache_control;  ///< "" if none
  /// The JSON error message of a 4xx/5xx answer ({"error":...}), else the status text.
  std::string ErrorText() const;
};

/// A keep-alive connection to one server.
class Client {
 public:
  explicit Client(Endpoint endpoint, ClientOptions options = {});
  ~Client();
  Client(Client&&) noexcept;
  Client& operator=(Client&&) noexcept;

  const Endpoint& endpoint() const { return endpoint_; }
  const ClientOptions& options() const { return options_; }

  /// GET `target` (an origin-form path below the endpoint's prefix, "/api/v1/site").
  /// Sends If-None-Match when `if_none_match` is given. Any status is a Response; errors
  /// are of the transport only (kIo: connect, timeout, closed; kCorrupt: not HTTP). A
  /// kept-alive connection that the server had closed is reopened once, transparently.
  Result<Response> Get(std::string_view target, std::string_view if_none_match = {});
  /// GET and parse a JSON body. A non-2xx status is an error naming the target, the
  /// status and the server's message (kNotFound for 404, kInvalidArgument for 400,
  /// kConflict for 401/403, kIo otherwise).
  Result<nlohmann::json> GetJson(std::string_view target);

  /// The version ids of the store, oldest first, after `after` (pages through
  /// /api/v1/versions).
  Result<std::vector<nlohmann::json>> Versions(int64_t after = 0);
  /// The newest version id (0 for an empty store), from /healthz.
  Result<int64_t> Latest();

 private:
  struct Connection;
  Result<Response> GetOnce(std::string_view target, std::string_view if_none_match, bool* fresh);

  Endpoint endpoint_;
  ClientOptions options_;
  std::unique_ptr<Connection> conn_;
};

/// Percent-encodes a query value (RFC 3986 unreserved characters stay).
std::string QueryEscape(std::string_view s);

}  // namespace strata::client
