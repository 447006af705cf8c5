#include "strata/mapping/head.h"

#include <nlohmann/json.hpp>

namespace strata::mapping {
namespace {

using nlohmann::json;

std::string Hex(const std::string& bytes) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (unsigned char c : bytes) {
    out += kHex[c >> 4];
    out += kHex[c & 15];
  }
  return out;
}

bool Unhex(const std::string& hex, std::string& out) {
  if (hex.size() % 2) return false;
  out.clear();
  for (size_t i = 0; i < hex.size(); i += 2) {
    auto v = [](char c) {
      return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
    };
    const int hi = v(hex[i]), lo = v(hex[i + 1]);
    if (hi < 0 || lo < 0) return false;
    out.push_back(static_cast<char>(hi * 16 + lo));
  }
  return true;
}

Error Bad(const std::string& what) {
  return MakeError(ErrorCode::kInvalidArgument, "head: " + what);
}

}  // namespace

Head HeadOf(const VersionRecord& v, const std::string& site) {
  return {site, v.id, v.hash, v.commit_time_s, v.signature};
}

std::string HeadJson(const Head& h) {
  return json{{"format", "strata-head/1"},
              {"site", h.site},
              {"version", h.version},
              {"hash", ToHex(h.hash)},
              {"commit_time_s", h.commit_time_s},
              {"signature_ed25519", Hex(h.signature)}}
      .dump();
}

Result<Head> ParseHead(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (!j.is_object()) return Bad("not a JSON object");
  if (j.value("format", "") != "strata-head/1") return Bad("\"format\" is not \"strata-head/1\"");
  Head h;
  if (!j.contains("version") || !j["version"].is_number_integer() ||
      j["version"].get<int64_t>() < 1)
    return Bad("\"version\" is not a positive integer");
  h.version = j["version"].get<int64_t>();
  if (!j.contains("hash") || !j["hash"].is_string() ||
      !FromHex(j["hash"].get<std::string>(), h.hash))
    return Bad("\"hash\" is not 64 hex digits");
  if (!j.contains("signature_ed25519") || !j["signature_ed25519"].is_string() ||
      !Unhex(j["signature_ed25519"].get<std::string>(), h.signature) || h.signature.size() != 64)
    return Bad("\"signature_ed25519\" is not 128 hex digits");
  if (j.contains("site") && j["site"].is_string()) h.site = j["site"].get<std::string>();
  if (j.contains("commit_time_s") && j["commit_time_s"].is_number())
    h.commit_time_s = j["commit_time_s"].get<double>();
  return h;
}

Result<void> CheckHead(const Store& store, const SiteKey& key, const Head& head) {
  if (!key.Verify(std::string(head.hash.begin(), head.hash.end()), head.signature))
    return MakeError(ErrorCode::kInvalidArgument,
                     "the head's signature does not verify with the site's public key: it is "
                     "not a head of this site");
  auto versions = store.Versions();
  if (!versions) return versions.error();
  const int64_t latest = versions->empty() ? 0 : versions->back().id;
  const std::string kept = "the head kept at version " + std::to_string(head.version) + " (hash " +
                           ToHex(head.hash).substr(0, 16) + ")";
  for (const auto& v : *versions) {
    if (v.id != head.version) continue;
    if (v.hash != head.hash)
      return MakeError(ErrorCode::kCorrupt, "version " + std::to_string(v.id) + " has hash " +
                                                ToHex(v.hash).substr(0, 16) + ", not that of " +
                                                kept + ": the history was rewritten");
    return {};
  }
  return MakeError(ErrorCode::kCorrupt, "the store no longer reaches " + kept +
                                            ": its latest version is " + std::to_string(latest) +
                                            "; its history was rolled back");
}

}  // namespace strata::mapping
