/// @file auth.h
/// @brief Bearer tokens with roles, read from a file of SHA-256 hashes, and the header
/// forms that carry them (DESIGN.md section 8).
///
/// Token file (JSON, written by `strata token add`; only hashes, never tokens):
/// @code
/// {"read": "open",                        // or "token": reads need a read token too
///  "tokens": [{"name": "asv-1", "role": "ingest", "sha256": "<64 hex digits>"}]}
/// @endcode
/// `sha256` is the lower-case hex SHA-256 of the token's ASCII text. Names are
/// [A-Za-z0-9._-]{1,64} and unique; they are what logs may show.
///
/// No file (a default-constructed Auth): reads are open and there are no tokens, so
/// ingest and admin are always refused (401); the server cannot be written to until a
/// token file exists.
///
/// No token value ever appears in an Error message or a returned string other than
/// GenerateToken / AddToken / TicketBook::Issue.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "strata/result.h"

namespace strata::server {

/// Roles in increasing order of power; a role includes every role below it.
enum class Role { kRead = 0, kIngest = 1, kAdmin = 2 };

/// "read", "ingest", "admin".
const char* ToString(Role role);
/// The role named `name` (exact, lower case), or nullopt.
std::optional<Role> ParseRole(std::string_view name);
/// Whether `have` includes `need` (read < ingest < admin).
inline bool Allows(Role have, Role need) {
  return static_cast<int>(have) >= static_cast<int>(need);
}

/// Who presented a valid token: the entry's name and role. No secret in it.
struct Principal {
  std::string name;
  Role role = Role::kRead;
  bool operator==(const Principal&) const = default;
};

/// Whether GET routes need a token with the read role.
enum class ReadAccess { kOpen, kToken };

/// SHA-256 digest, 32 bytes.
using Digest = std::array<uint8_t, 32>;

/// One token file entry.
struct TokenEntry {
  std::string name;
  Role role = Role::kRead;
  Digest sha256{};  ///< SHA-256 of the token's text
};

/// The parsed token file.
struct TokenFile {
  ReadAccess read = ReadAccess::kOpen;
  std::vector<TokenEntry> tokens;
};

/// Largest token file accepted, in bytes.
inline constexpr std::size_t kMaxTokenFileBytes = 1 << 20;
/// Longest token Authorize() hashes; longer ones are refused without hashing.
inline constexpr std::size_t kMaxTokenBytes = 256;

/// Parses the token file format above. `source` names the file in messages.
/// Errors: kCorrupt naming the field and entry index ("tokens[2].sha256: ..."): not
/// JSON (with its byte offset), unknown or missing fields, a bad role, a digest that is
/// not 64 hex digits, duplicate names or digests.
Result<TokenFile> ParseTokenFile(std::string_view json, std::string_view source);
/// Reads and parses a token file. Errors: kIo (cannot read, too large), as ParseTokenFile.
Result<TokenFile> ReadTokenFile(const std::string& path);
/// The token file as JSON (2-space indent, entries in file order, trailing newline).
std::string SerializeTokenFile(const TokenFile& file);

/// The authoriser the server holds: immutable after construction, so Authorize may be
/// called from any number of threads at once.
class Auth {
 public:
  /// No token file: reads open, no tokens (ingest refused).
  Auth() = default;
  explicit Auth(TokenFile file) : file_(std::move(file)) {}

  /// Whether reads need a token.
  ReadAccess read_access() const { return file_.read; }
  /// The entries (names, roles and digests; no secrets).
  const std::vector<TokenEntry>& entries() const { return file_.tokens; }

  /// The principal whose digest matches SHA-256(`token`), or nullopt (also for an empty
  /// token or one over kMaxTokenBytes). Compares the digest with every entry using
  /// CRYPTO_memcmp and no early exit, so the time taken does not depend on which entry
  /// (if any) matches or on how many leading bytes agree.
  std::optional<Principal> Authorize(std::string_view token) const;

 private:
  TokenFile file_;
};

/// Reads a token file into an Auth. Errors as ReadTokenFile.
Result<Auth> LoadAuth(const std::string& path);

/// SHA-256 of a token's text.
Digest HashToken(std::string_view token);
/// Lower-case hex of a digest (64 characters).
std::string ToHex(const Digest& digest);

/// A new random token: 32 bytes from RAND_bytes, base64url without padding (43
/// characters of [A-Za-z0-9_-], valid in a header, a subprotocol and a URL).
/// @throw std::runtime_error if the OpenSSL RNG fails (a broken platform, not input).
std::string GenerateToken();

/// Adds a new token called `name` with `role` to the token file at `path` and returns
/// the token, to be shown once. Creates the file (with "read": "open") if it does not
/// exist; replaces the entry of the same name if there is one (rotation). The file is
/// written to a temporary in the same directory (mode 0600), fsynced and renamed over
/// `path`, so readers see the old or the new file, never a mix.
/// Errors: kInvalidArgument (bad name), as ReadTokenFile for an existing file, kIo.
Result<std::string> AddToken(const std::string& path, std::string_view name, Role role);

/// The token in an `Authorization` header value "Bearer <token68>" (RFC 6750 section
/// 2.1; scheme case-insensitive), or nullopt for any other scheme or a malformed value.
std::optional<std::string_view> BearerToken(std::string_view authorization);

/// WebSocket subprotocol carrying Strata's JSON messages; the only value the server
/// ever echoes in `Sec-WebSocket-Protocol`.
inline constexpr std::string_view kWsSubprotocol = "strata.v1";
/// Prefix of the subprotocol item that carries a token: "bearer.<token>".
inline constexpr std::string_view kWsBearerPrefix = "bearer.";

/// What a client offered in `Sec-WebSocket-Protocol`.
struct WsProtocols {
  bool strata_v1 = false;            ///< kWsSubprotocol was offered
  std::optional<std::string> token;  ///< from a "bearer.<token>" item
};

/// Parses a `Sec-WebSocket-Protocol` request header value: a comma-separated list of
/// tokens (RFC 6455 section 4.1 and 11.3.4), e.g. "strata.v1, bearer.<token>".
/// Browsers set it with `new WebSocket(url, ["strata.v1", "bearer." + token])`. The
/// server must answer with `Sec-WebSocket-Protocol: strata.v1` only (never the bearer
/// item), and refuse a handshake that carries a token but does not offer strata.v1.
/// Errors (kInvalidArgument): empty items, characters outside RFC 7230 tchar, more than
/// 8 items, more than one bearer item, an empty token.
Result<WsProtocols> ParseWsProtocols(std::string_view header);

/// Limits of a TicketBook; the defaults suit a browser that connects right after asking.
struct TicketOptions {
  std::chrono::milliseconds lifetime{30'000};  ///< from Issue to the last valid Redeem
  std::size_t max_tickets = 4096;              ///< outstanding tickets; the oldest go first
  /// False with a reason naming the field for a value out of range.
  bool IsValid(std::string* why) const;
};

/// One-time WebSocket tickets: an authenticated HTTP call (e.g. POST /api/v1/ws-ticket)
/// gets a ticket, and the browser opens `/ws?ticket=<ticket>` within the lifetime. A
/// ticket is redeemed once; it is useless after that or after it expires, so finding
/// it in a log later gives nothing. Only SHA-256 digests of tickets are kept.
/// Thread-safe: every member takes one mutex for a short, bounded time.
class TicketBook {
 public:
  using Clock = std::function<std::chrono::steady_clock::time_point()>;

  /// `clock` is injectable for tests; lifetime is raised to at least 1 ms and
  /// max_tickets to at least 1.
  explicit TicketBook(TicketOptions options = {}, Clock clock = std::chrono::steady_clock::now);

  /// A new ticket (as GenerateToken) for `who`. Drops expired tickets first and, if
  /// max_tickets are still outstanding, the oldest.
  std::string Issue(const Principal& who);
  /// The principal of a ticket issued less than `lifetime` ago and not yet redeemed;
  /// the ticket is removed either way. nullopt for an unknown, used or expired ticket.
  std::optional<Principal> Redeem(std::string_view ticket);
  /// Tickets outstanding (including expired ones not yet dropped).
  std::size_t size() const;

 private:
  struct Entry {
    Principal who;
    std::chrono::steady_clock::time_point expires;
  };
  TicketOptions options_;
  Clock clock_;
  mutable std::mutex mutex_;
  std::map<Digest, Entry> tickets_;                                             // guarded by mutex_
  std::deque<std::pair<std::chrono::steady_clock::time_point, Digest>> order_;  // issue order
};

}  // namespace strata::server
