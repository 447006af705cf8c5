// Store read-side timings on an existing store: verification, and reconstruction of
// every version (target: any version of bejanca under 2 s).
// Usage: store_bench STORE_DIR [--no-verify]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "strata/huge_pages.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"
#include "strata/mapping/verify.h"

int main(int argc, char** argv) {
  strata::ReexecWithHugePageMalloc(argv);
  using namespace strata::mapping;
  const bool verify = !(argc == 3 && std::string(argv[2]) == "--no-verify");
  if (argc != 2 && verify) {
    std::fprintf(stderr, "usage: store_bench STORE_DIR [--no-verify]\n");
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
  VerifyReport r;
  r.ok = true;
  if (verify) r = VerifyStore(**store, *key);
  std::printf("verify %lld versions: %s in %.2f s\n", static_cast<long long>(r.versions),
              r.ok ? "ok" : r.problem.c_str(), seconds(t0));
  const int64_t last = versions->back().id;
  std::vector<double> times;
  for (int64_t id = 1; id <= last; ++id) {
    TsdfVolume volume((*store)->site().tsdf);
    t0 = std::chrono::steady_clock::now();
    if (auto rec = (*store)->Reconstruct(id, volume); !rec) return 1;
    times.push_back(seconds(t0));
    std::printf("reconstruct version %lld of %lld: %.2f s, %llu active voxels\n",
                static_cast<long long>(id), static_cast<long long>(last), times.back(),
                static_cast<unsigned long long>(volume.ActiveVoxels()));
  }
  std::vector<double> sorted = times;
  std::sort(sorted.begin(), sorted.end());
  std::printf("reconstruct, all %zu versions: median %.2f s, max %.2f s\n", sorted.size(),
              sorted[sorted.size() / 2], sorted.back());
  return r.ok ? 0 : 1;
}
