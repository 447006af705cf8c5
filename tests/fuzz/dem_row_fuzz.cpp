// Fuzz the store's DEM row decoder (strata::mapping::UnpackDemTile, SDT2 and SDT1): a row
// read from a damaged or hostile store must give a tile or a kCorrupt error, never a
// crash, an out-of-bounds read or undefined behaviour (the build has ASan and UBSan).
// A tile it gives must be whole (three grids of size x size) and pack again into a row
// that decodes to a tile of the same size.
//
// Input: the raw bytes are the row. Rows that declare a tile larger than 1024 px are
// skipped (the code paths are the same; 4096 px tiles make each run slow).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "strata/mapping/dem_tile.h"

namespace {

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace strata;
  using namespace strata::mapping;
  const std::string row(reinterpret_cast<const char*>(data), size);
  if (size >= 8) {
    uint32_t px = 0;
    std::memcpy(&px, data + 4, 4);
    if (px > 1024) return 0;
  }
  const TileId id{20, 5, 7};
  auto t = UnpackDemTile(id, row);
  if (!t) {
    Check(t.error().code == strata::ErrorCode::kCorrupt);
    Check(t.error().message.find(id.ToString()) != std::string::npos);
    return 0;
  }
  const size_t cells = static_cast<size_t>(t->size) * t->size;
  Check(t->size > 0 && t->z_m.size() == cells && t->count.size() == cells &&
        t->sigma_m.size() == cells);
  const std::string again = PackDemTile(*t);
  auto back = UnpackDemTile(id, again);
  Check(back.ok() && back->size == t->size);
  return 0;
}
