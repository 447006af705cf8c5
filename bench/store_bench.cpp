// Store read-side timings on an existing store: verification, and reconstruction of
// the first, middle and last versions (target: any version of bejanca under 2 s).
// Usage: store_bench STORE_DIR
#include <chrono>
#include <cstdio>

#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"
#include "strata/mapping/verify.h"

int main(int argc, char** argv) {
  using namespace strata::mapping;
  if (argc != 2) {
    std::fprintf(stderr, "usage: store_bench STORE_DIR\n");
    return 2;
  }
  auto store = OpenSqliteStore(argv[1], OpenMode::kRead);
  if (!store) {
    std::fprintf(stderr, "%s\n", store.error().message.c_str());
    return 1;
  }
  auto versions = (*store)->Versions();
  if (!versions || versions->empty()) return 1;
  auto seconds = [](auto t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto t0 = std::chrono::steady_clock::now();
  const auto key = SiteKey::FromPem((*store)->public_key_pem());
  const VerifyReport r = VerifyStore(**store, *key);
  std::printf("verify %lld versions: %s in %.2f s\n", static_cast<long long>(r.versions),
              r.ok ? "ok" : r.problem.c_str(), seconds(t0));
  const int64_t last = versions->back().id;
  for (int64_t id : {int64_t{1}, (last + 1) / 2, last}) {
    TsdfVolume volume((*store)->site().tsdf);
    t0 = std::chrono::steady_clock::now();
    if (auto rec = (*store)->Reconstruct(id, volume); !rec) return 1;
    std::printf("reconstruct version %lld of %lld: %.2f s, %llu active voxels\n",
                static_cast<long long>(id), static_cast<long long>(last), seconds(t0),
                static_cast<unsigned long long>(volume.ActiveVoxels()));
  }
  return r.ok ? 0 : 1;
}
