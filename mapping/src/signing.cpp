#include "strata/mapping/signing.h"

#include <openssl/evp.h>
#include <openssl/pem.h>

#include <stdexcept>

namespace strata::mapping {
namespace {

EVP_PKEY* Key(void* p) { return static_cast<EVP_PKEY*>(p); }

std::string BioText(BIO* bio) {
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio, &data);
  std::string s(data, static_cast<size_t>(n));
  BIO_free(bio);
  return s;
}

}  // namespace

SiteKey SiteKey::Generate() {
  EVP_PKEY* key = nullptr;
  EVP_PKEY_CTX* ctx = EVP_PKEY_CTX_new_id(EVP_PKEY_ED25519, nullptr);
  if (!ctx || EVP_PKEY_keygen_init(ctx) != 1 || EVP_PKEY_keygen(ctx, &key) != 1) {
    EVP_PKEY_CTX_free(ctx);
    throw std::runtime_error("Ed25519 key generation failed");
  }
  EVP_PKEY_CTX_free(ctx);
  return SiteKey(key, true);
}

Result<SiteKey> SiteKey::FromPem(const std::string& pem) {
  BIO* bio = BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size()));
  EVP_PKEY* key = PEM_read_bio_PrivateKey(bio, nullptr, nullptr, nullptr);
  BIO_free(bio);
  if (key) return SiteKey(key, true);
  bio = BIO_new_mem_buf(pem.data(), static_cast<int>(pem.size()));
  key = PEM_read_bio_PUBKEY(bio, nullptr, nullptr, nullptr);
  BIO_free(bio);
  if (!key || EVP_PKEY_id(key) != EVP_PKEY_ED25519) {
    if (key) EVP_PKEY_free(key);
    return MakeError(ErrorCode::kInvalidArgument, "not an Ed25519 key in PEM form");
  }
  return SiteKey(key, false);
}

SiteKey::~SiteKey() {
  if (pkey_) EVP_PKEY_free(Key(pkey_));
}
SiteKey::SiteKey(SiteKey&& o) noexcept : pkey_(o.pkey_), has_private_(o.has_private_) {
  o.pkey_ = nullptr;
}
SiteKey& SiteKey::operator=(SiteKey&& o) noexcept {
  std::swap(pkey_, o.pkey_);
  std::swap(has_private_, o.has_private_);
  return *this;
}

std::string SiteKey::PrivatePem() const {
  if (!has_private_) return {};
  BIO* bio = BIO_new(BIO_s_mem());
  PEM_write_bio_PrivateKey(bio, Key(pkey_), nullptr, nullptr, 0, nullptr, nullptr);
  return BioText(bio);
}

std::string SiteKey::PublicPem() const {
  BIO* bio = BIO_new(BIO_s_mem());
  PEM_write_bio_PUBKEY(bio, Key(pkey_));
  return BioText(bio);
}

Result<std::string> SiteKey::Sign(const std::string& message) const {
  if (!has_private_) return MakeError(ErrorCode::kInvalidArgument, "no private key to sign with");
  std::string sig(64, '\0');
  size_t len = sig.size();
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  const bool ok =
      EVP_DigestSignInit(ctx, nullptr, nullptr, nullptr, Key(pkey_)) == 1 &&
      EVP_DigestSign(ctx, reinterpret_cast<unsigned char*>(sig.data()), &len,
                     reinterpret_cast<const unsigned char*>(message.data()), message.size()) == 1;
  EVP_MD_CTX_free(ctx);
  if (!ok) return MakeError(ErrorCode::kInternal, "Ed25519 signing failed");
  sig.resize(len);
  return sig;
}

bool SiteKey::Verify(const std::string& message, const std::string& signature) const {
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  const bool ok =
      EVP_DigestVerifyInit(ctx, nullptr, nullptr, nullptr, Key(pkey_)) == 1 &&
      EVP_DigestVerify(ctx, reinterpret_cast<const unsigned char*>(signature.data()),
                       signature.size(), reinterpret_cast<const unsigned char*>(message.data()),
                       message.size()) == 1;
  EVP_MD_CTX_free(ctx);
  return ok;
}

}  // namespace strata::mapping
