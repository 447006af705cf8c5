#include "strata/server/auth.h"

#include <fcntl.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <system_error>

namespace strata::server {
namespace {

using nlohmann::json;

Error Corrupt(std::string_view source, const std::string& what) {
  return MakeError(ErrorCode::kCorrupt, std::string(source) + ": " + what);
}

std::string ErrnoText() { return std::error_code(errno, std::generic_category()).message(); }

bool IsValidName(std::string_view name) {
  return !name.empty() && name.size() <= 64 && std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

std::optional<Digest> ParseHexDigest(const std::string& hex) {
  if (hex.size() != 64) return std::nullopt;
  Digest d{};
  for (std::size_t i = 0; i < 64; ++i) {
    const char c = hex[i];
    int v = -1;
    if (c >= '0' && c <= '9') v = c - '0';
    if (c >= 'a' && c <= 'f') v = c - 'a' + 10;
    if (c >= 'A' && c <= 'F') v = c - 'A' + 10;
    if (v < 0) return std::nullopt;
    d[i / 2] = static_cast<uint8_t>(d[i / 2] * 16 + v);
  }
  return d;
}

Result<TokenEntry> ParseEntry(const json& j, const std::string& where, std::string_view source) {
  if (!j.is_object()) return Corrupt(source, where + ": expected an object");
  for (const auto& [key, value] : j.items()) {
    if (key != "name" && key != "role" && key != "sha256") {
      return Corrupt(
          source, where + ": unknown field (fields: name, role, sha256; tokens are stored hashed)");
    }
  }
  TokenEntry e;
  const auto name = j.find("name");
  if (name == j.end() || !name->is_string() || !IsValidName(name->get_ref<const std::string&>())) {
    return Corrupt(source, where + ".name: expected 1 to 64 characters of [A-Za-z0-9._-]");
  }
  e.name = name->get<std::string>();
  const auto role = j.find("role");
  std::optional<Role> parsed_role;
  if (role != j.end() && role->is_string()) {
    parsed_role = ParseRole(role->get_ref<const std::string&>());
  }
  if (!parsed_role) {
    return Corrupt(source, where + ".role: expected \"read\", \"ingest\" or \"admin\"");
  }
  e.role = *parsed_role;
  const auto sha = j.find("sha256");
  std::optional<Digest> digest;
  if (sha != j.end() && sha->is_string()) {
    digest = ParseHexDigest(sha->get_ref<const std::string&>());
  }
  if (!digest) {
    return Corrupt(source, where +
                               ".sha256: expected 64 hex digits (the SHA-256 of the token, "
                               "not the token)");
  }
  e.sha256 = *digest;
  return e;
}

// Writes `text` to `path` atomically: temporary file in the same directory, fsync,
// rename, fsync of the directory (POSIX rename(2) replaces the target atomically).
Result<void> WriteAtomically(const std::string& path, const std::string& text) {
  const std::filesystem::path target(path);
  const std::filesystem::path dir =
      target.has_parent_path() ? target.parent_path() : std::filesystem::path(".");
  std::string tmp = (dir / ("." + target.filename().string() + ".XXXXXX")).string();
  const int fd = ::mkstemp(tmp.data());  // mode 0600
  if (fd < 0) {
    return MakeError(ErrorCode::kIo, path + ": cannot create a temporary: " + ErrnoText());
  }
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  const bool ok = done == text.size() && ::fsync(fd) == 0;
  const std::string why = ok ? "" : ErrnoText();
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = ok ? ErrnoText() : why;
    ::unlink(tmp.c_str());
    return MakeError(ErrorCode::kIo, path + ": cannot write: " + reason);
  }
  if (const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY); dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return {};
}

bool IsTchar(char c) {  // RFC 7230 section 3.2.6
  if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9')) return true;
  return std::string_view("!#$%&'*+-.^_`|~").find(c) != std::string_view::npos;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

}  // namespace

const char* ToString(Role role) {
  switch (role) {
    case Role::kRead:
      return "read";
    case Role::kIngest:
      return "ingest";
    case Role::kAdmin:
      return "admin";
  }
  return "read";
}

std::optional<Role> ParseRole(std::string_view name) {
  for (Role r : {Role::kRead, Role::kIngest, Role::kAdmin}) {
    if (name == ToString(r)) return r;
  }
  return std::nullopt;
}

Result<TokenFile> ParseTokenFile(std::string_view text, std::string_view source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    // e.what() quotes the text last read, which could be a token pasted by mistake.
    return Corrupt(source, "not JSON (error at byte " + std::to_string(e.byte) + ")");
  }
  if (!j.is_object()) {
    return Corrupt(source, "expected an object {\"read\": ..., \"tokens\": [...]}");
  }
  for (const auto& [key, value] : j.items()) {
    if (key != "read" && key != "tokens") {
      return Corrupt(source, "unknown field (fields: read, tokens)");
    }
  }
  TokenFile file;
  const auto read = j.find("read");
  if (read == j.end() || !read->is_string() || (*read != "open" && *read != "token")) {
    return Corrupt(source, "read: expected \"open\" or \"token\"");
  }
  file.read = *read == "open" ? ReadAccess::kOpen : ReadAccess::kToken;
  const auto tokens = j.find("tokens");
  if (tokens == j.end() || !tokens->is_array()) return Corrupt(source, "tokens: expected an array");
  std::set<std::string> names;
  std::set<Digest> digests;
  for (std::size_t i = 0; i < tokens->size(); ++i) {
    const std::string where = "tokens[" + std::to_string(i) + "]";
    auto entry = ParseEntry((*tokens)[i], where, source);
    if (!entry.ok()) return entry.error();
    if (!names.insert(entry->name).second) return Corrupt(source, where + ".name: duplicate name");
    if (!digests.insert(entry->sha256).second) {
      return Corrupt(source, where + ".sha256: same token as an earlier entry");
    }
    file.tokens.push_back(std::move(*entry));
  }
  return file;
}

Result<TokenFile> ReadTokenFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return MakeError(ErrorCode::kIo, path + ": cannot open: " + ErrnoText());
  std::string text(kMaxTokenFileBytes + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) return MakeError(ErrorCode::kIo, path + ": cannot read: " + ErrnoText());
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (text.size() > kMaxTokenFileBytes) {
    return MakeError(ErrorCode::kIo,
                     path + ": larger than " + std::to_string(kMaxTokenFileBytes) + " bytes");
  }
  return ParseTokenFile(text, path);
}

std::string SerializeTokenFile(const TokenFile& file) {
  json tokens = json::array();
  for (const TokenEntry& e : file.tokens) {
    json entry = json::object();  // nlohmann sorts keys: name, role, sha256
    entry["name"] = e.name;
    entry["role"] = ToString(e.role);
    entry["sha256"] = ToHex(e.sha256);
    tokens.push_back(std::move(entry));
  }
  json j = {{"read", file.read == ReadAccess::kOpen ? "open" : "token"}, {"tokens", tokens}};
  return j.dump(2) + "\n";
}

std::optional<Principal> Auth::Authorize(std::string_view token) const {
  if (token.empty() || token.size() > kMaxTokenBytes) return std::nullopt;
  const Digest d = HashToken(token);
  // Every entry is compared; the match is selected with masks, not a branch.
  std::size_t found = 0, index = 0;
  for (std::size_t i = 0; i < file_.tokens.size(); ++i) {
    const std::size_t eq = CRYPTO_memcmp(d.data(), file_.tokens[i].sha256.data(), d.size()) == 0;
    const std::size_t mask = std::size_t{0} - eq;
    index = (index & ~mask) | (i & mask);
    found |= eq;
  }
  if (!found) return std::nullopt;
  return Principal{file_.tokens[index].name, file_.tokens[index].role};
}

Result<Auth> LoadAuth(const std::string& path) {
  auto file = ReadTokenFile(path);
  if (!file.ok()) return file.error();
  return Auth(std::move(*file));
}

Digest HashToken(std::string_view token) {
  Digest d{};
  unsigned int n = 0;
  if (EVP_Digest(token.data(), token.size(), d.data(), &n, EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("EVP_Digest(SHA-256) failed");
  }
  return d;
}

std::string ToHex(const Digest& digest) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  out.reserve(64);
  for (uint8_t b : digest) {
    out.push_back(kHex[b >> 4]);
    out.push_back(kHex[b & 15]);
  }
  return out;
}

std::string GenerateToken() {
  std::array<uint8_t, 32> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) {
    throw std::runtime_error("RAND_bytes failed: no secure random numbers");
  }
  // Base64url without padding (RFC 4648 section 5).
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out;
  uint32_t acc = 0;
  int bits = 0;
  for (uint8_t b : bytes) {
    acc = (acc << 8) | b;
    bits += 8;
    while (bits >= 6) {
      bits -= 6;
      out.push_back(kAlphabet[(acc >> bits) & 63]);
    }
  }
  if (bits > 0) out.push_back(kAlphabet[(acc << (6 - bits)) & 63]);
  OPENSSL_cleanse(bytes.data(), bytes.size());
  return out;
}

Result<std::string> AddToken(const std::string& path, std::string_view name, Role role) {
  if (!IsValidName(name)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "token name: expected 1 to 64 characters of [A-Za-z0-9._-]");
  }
  TokenFile file;
  std::error_code ec;
  if (std::filesystem::exists(path, ec)) {
    auto existing = ReadTokenFile(path);
    if (!existing.ok()) return existing.error();
    file = std::move(*existing);
  }
  std::string token = GenerateToken();
  TokenEntry entry{std::string(name), role, HashToken(token)};
  const auto same = std::find_if(file.tokens.begin(), file.tokens.end(),
                                 [&](const TokenEntry& e) { return e.name == name; });
  if (same != file.tokens.end()) {
    *same = std::move(entry);
  } else {
    file.tokens.push_back(std::move(entry));
  }
  if (auto written = WriteAtomically(path, SerializeTokenFile(file)); !written.ok()) {
    return written.error();
  }
  return token;
}

std::optional<std::string_view> BearerToken(std::string_view value) {
  value = Trim(value);
  constexpr std::string_view kScheme = "bearer";
  if (value.size() <= kScheme.size() + 1) return std::nullopt;
  for (std::size_t i = 0; i < kScheme.size(); ++i) {
    if ((value[i] | 0x20) != kScheme[i]) return std::nullopt;  // ASCII case-insensitive
  }
  if (value[kScheme.size()] != ' ') return std::nullopt;
  std::string_view token = Trim(value.substr(kScheme.size() + 1));
  // token68 = 1*( ALPHA / DIGIT / "-" / "." / "_" / "~" / "+" / "/" ) *"=" (RFC 7235 2.1)
  std::size_t i = 0;
  while (i < token.size() &&
         (std::isalnum(static_cast<unsigned char>(token[i])) ||
          std::string_view("-._~+/").find(token[i]) != std::string_view::npos)) {
    ++i;
  }
  if (i == 0) return std::nullopt;
  while (i < token.size() && token[i] == '=') ++i;
  if (i != token.size()) return std::nullopt;
  return token;
}

Result<WsProtocols> ParseWsProtocols(std::string_view header) {
  WsProtocols out;
  header = Trim(header);
  if (header.empty()) return out;
  const auto bad = [](const std::string& why) {
    return MakeError(ErrorCode::kInvalidArgument, "Sec-WebSocket-Protocol: " + why);
  };
  std::size_t items = 0;
  std::size_t pos = 0;
  while (pos <= header.size()) {
    const std::size_t end = std::min(header.find(',', pos), header.size());
    const std::string_view item = Trim(header.substr(pos, end - pos));
    if (++items > 8) return bad("more than 8 subprotocols");
    if (item.empty()) return bad("empty subprotocol in the list");
    if (!std::all_of(item.begin(), item.end(), IsTchar)) return bad("invalid characters");
    if (item == kWsSubprotocol) {
      out.strata_v1 = true;
    } else if (item.starts_with(kWsBearerPrefix)) {
      if (out.token) return bad("more than one bearer subprotocol");
      if (item.size() == kWsBearerPrefix.size()) return bad("empty bearer token");
      out.token = std::string(item.substr(kWsBearerPrefix.size()));
    }
    pos = end + 1;
  }
  return out;
}

TicketBook::TicketBook(TicketOptions options, Clock clock)
    : options_(options), clock_(std::move(clock)) {
  options_.lifetime = std::max(options_.lifetime, std::chrono::milliseconds(1));
  options_.max_tickets = std::max<std::size_t>(options_.max_tickets, 1);
}

std::string TicketBook::Issue(const Principal& who) {
  std::string ticket = GenerateToken();
  const Digest digest = HashToken(ticket);
  std::lock_guard lock(mutex_);
  const auto now = clock_();
  // order_ is in issue order, so expiry order: drop from the front.
  while (!order_.empty() &&
         (order_.front().first <= now || order_.size() >= options_.max_tickets)) {
    tickets_.erase(order_.front().second);
    order_.pop_front();
  }
  const auto expires = now + options_.lifetime;
  tickets_[digest] = Entry{who, expires};
  order_.emplace_back(expires, digest);
  return ticket;
}

std::optional<Principal> TicketBook::Redeem(std::string_view ticket) {
  if (ticket.empty() || ticket.size() > kMaxTokenBytes) return std::nullopt;
  const Digest digest = HashToken(ticket);
  std::lock_guard lock(mutex_);
  const auto it = tickets_.find(digest);
  if (it == tickets_.end()) return std::nullopt;
  Entry entry = std::move(it->second);
  tickets_.erase(it);
  if (clock_() >= entry.expires) return std::nullopt;
  return std::move(entry.who);
}

std::size_t TicketBook::size() const {
  std::lock_guard lock(mutex_);
  return tickets_.size();
}

}  // namespace strata::server
