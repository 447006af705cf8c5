/// @file signing.h
/// @brief The site's Ed25519 key: sign version hashes, verify them (OpenSSL).
#pragma once

#include <memory>
#include <string>

#include "strata/result.h"

namespace strata::mapping {

/// An Ed25519 key pair, or a public key only. Thread-safe after construction.
class SiteKey {
 public:
  /// A new random key pair.
  static SiteKey Generate();
  /// From PEM text: a private key (PKCS#8) or a public key (SubjectPublicKeyInfo).
  static Result<SiteKey> FromPem(const std::string& pem);
  ~SiteKey();
  SiteKey(SiteKey&&) noexcept;
  SiteKey& operator=(SiteKey&&) noexcept;

  bool has_private() const { return has_private_; }
  std::string PrivatePem() const;  ///< empty without a private key
  std::string PublicPem() const;
  /// 64-byte signature. Errors: kInvalidArgument without a private key.
  Result<std::string> Sign(const std::string& message) const;
  bool Verify(const std::string& message, const std::string& signature) const;

 private:
  SiteKey(void* pkey, bool priv) : pkey_(pkey), has_private_(priv) {}
  void* pkey_ = nullptr;  // EVP_PKEY*
  bool has_private_ = false;
};

}  // namespace strata::mapping
