#include "strata/mapping/version.h"

#include <openssl/evp.h>

#include <cstdio>

namespace strata::mapping {
namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

std::string Num(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

}  // namespace

Digest Sha256(const void* data, size_t size) {
  Digest d{};
  unsigned int len = 0;
  EVP_Digest(data, size, d.data(), &len, EVP_sha256(), nullptr);
  return d;
}

std::string ToHex(const Digest& d) {
  static const char* kHex = "0123456789abcdef";
  std::string s;
  for (uint8_t b : d) {
    s += kHex[b >> 4];
    s += kHex[b & 15];
  }
  return s;
}

bool FromHex(const std::string& hex, Digest& out) {
  if (hex.size() != 64) return false;
  auto nib = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  for (size_t i = 0; i < 32; ++i) {
    const int hi = nib(hex[2 * i]), lo = nib(hex[2 * i + 1]);
    if (hi < 0 || lo < 0) return false;
    out[i] = static_cast<uint8_t>(hi << 4 | lo);
  }
  return true;
}

std::string CanonicalMetadata(const VersionRecord& v) {
  std::string s = "strata-version-v1\n";
  auto line = [&](const char* key, const std::string& value) {
    s += key;
    s += '=';
    s += value;
    s += '\n';
  };
  line("id", std::to_string(v.id));
  line("parent", std::to_string(v.parent));
  line("commit_time_s", Num(v.commit_time_s));
  line("data_t0_s", Num(v.data_t0_s));
  line("data_t1_s", Num(v.data_t1_s));
  line("vehicle", Escape(v.vehicle));
  line("log_name", Escape(v.log_name));
  line("log_sha256", Escape(v.log_sha256));
  line("software", Escape(v.software));
  line("parameters", Escape(v.parameters));
  line("calibration", Escape(v.calibration));
  line("pings", std::to_string(v.pings));
  line("points", std::to_string(v.points));
  line("rejected", std::to_string(v.rejected));
  std::string bbox;
  for (size_t i = 0; i < 6; ++i) bbox += (i ? " " : "") + std::to_string(v.bbox[i]);
  line("bbox", bbox);
  line("leaves", std::to_string(v.leaves));
  return s;
}

Digest ComputeVersionHash(const Digest& parent_hash, const VersionRecord& v) {
  std::string buf(parent_hash.begin(), parent_hash.end());
  buf.append(v.delta_hash.begin(), v.delta_hash.end());
  buf.append(v.tiles_hash.begin(), v.tiles_hash.end());
  buf += CanonicalMetadata(v);
  return Sha256(buf.data(), buf.size());
}

}  // namespace strata::mapping
