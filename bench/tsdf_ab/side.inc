// One side of the A/B: included by side_a.cpp / side_b.cpp after that side's integrator
// sources, with AB_RUN naming the function.
#include <chrono>
#include <type_traits>
#include <utility>

namespace {
struct Hasher {
  uint64_t h = 1469598103934665603ull;  // FNV-1a
  void Add(const void* p, size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  template <class T>
  void Pod(const T& v) {
    Add(&v, sizeof v);
  }
};
}  // namespace

AbResult AB_RUN(const std::vector<std::vector<AbScan>>& batches, double band) {
  openvdb::initialize();
  // The options type by what config() returns: TsdfOptions now, TsdfConfig in older revisions.
  std::remove_cvref_t<decltype(std::declval<strata::mapping::TsdfVolume&>().config())> config;
  config.carve_band_m = band;
  strata::mapping::TsdfVolume volume(config);
  Hasher h;
  AbResult r;
  for (const auto& batch : batches) {
    std::vector<strata::mapping::ScanView> views;
    for (const auto& s : batch) {
      strata::mapping::ScanView v{s.origin, &s.points, 1.0f};
      v.beam_width_rad = s.beam;
      views.push_back(v);
    }
    const auto t0 = std::chrono::steady_clock::now();
    const auto st = volume.IntegrateRays(views);
    r.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    h.Pod(st.rays), h.Pod(st.surface_updates), h.Pod(st.carved), h.Pod(st.removed);
    r.rays += st.rays, r.updates += st.surface_updates, r.carved += st.carved;
    r.removed += st.removed;
    const auto cs = volume.TakeChanges();
    for (const auto& c : cs.leaves) h.Pod(c);
    h.Pod(cs.bbox.min()), h.Pod(cs.bbox.max());
  }
  for (auto it = volume.sdf()->tree().cbeginLeaf(); it; ++it) {
    h.Pod(it->origin());
    h.Add(it->buffer().data(), it->SIZE * sizeof(float));
    h.Add(&it->getValueMask(), sizeof(it->getValueMask()));
  }
  for (auto it = volume.weight()->tree().cbeginLeaf(); it; ++it) {
    h.Pod(it->origin());
    h.Add(it->buffer().data(), it->SIZE * sizeof(uint16_t));
    h.Add(&it->getValueMask(), sizeof(it->getValueMask()));
  }
  r.voxels = volume.ActiveVoxels();
  r.hash = h.h;
  return r;
}
