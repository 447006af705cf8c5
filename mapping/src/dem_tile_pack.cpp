// The store's row format of a DEM tile (dem_tile.h PackDemTile).
#include <zlib.h>

#include <bit>
#include <cstring>
#include <stdexcept>

#include "strata/mapping/dem_tile.h"

namespace strata::mapping {
namespace {

static_assert(std::endian::native == std::endian::little, "the row format is little-endian");

constexpr char kMagic[4] = {'S', 'D', 'T', '1'};
constexpr int kMaxSize = 4096;

}  // namespace

std::string PackDemTile(const DemTile& t) {
  const size_t cells = static_cast<size_t>(t.size) * t.size;
  if (t.size <= 0 || t.size > kMaxSize || t.z_m.size() != cells || t.count.size() != cells ||
      t.sigma_m.size() != cells)
    throw std::invalid_argument("PackDemTile: tile " + t.id.ToString() +
                                " grids are not size x size");
  // Byte planes: plane b of grid g holds byte b of every value.
  std::string raw(3 * cells * 4, '\0');
  const std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  for (int g = 0; g < 3; ++g) {
    const auto* src = reinterpret_cast<const uint8_t*>(grids[g]->data());
    char* dst = raw.data() + g * cells * 4;
    for (size_t i = 0; i < cells; ++i)
      for (int b = 0; b < 4; ++b) dst[b * cells + i] = static_cast<char>(src[4 * i + b]);
  }
  uLongf n = compressBound(raw.size());
  std::string out(8 + n, '\0');
  std::memcpy(out.data(), kMagic, 4);
  const uint32_t size = static_cast<uint32_t>(t.size);
  std::memcpy(out.data() + 4, &size, 4);
  compress2(reinterpret_cast<Bytef*>(out.data() + 8), &n,
            reinterpret_cast<const Bytef*>(raw.data()), raw.size(), 6);
  out.resize(8 + n);
  return out;
}

Result<DemTile> UnpackDemTile(const TileId& id, const std::string& bytes) {
  const std::string where = "DEM tile " + id.ToString() + ": ";
  if (bytes.size() < 8 || std::memcmp(bytes.data(), kMagic, 4) != 0)
    return MakeError(ErrorCode::kCorrupt, where + "not a packed DEM tile");
  uint32_t size = 0;
  std::memcpy(&size, bytes.data() + 4, 4);
  if (size == 0 || size > kMaxSize)
    return MakeError(ErrorCode::kCorrupt, where + "size " + std::to_string(size));
  const size_t cells = size_t{size} * size;
  std::string raw(3 * cells * 4, '\0');
  uLongf n = raw.size();
  if (uncompress(reinterpret_cast<Bytef*>(raw.data()), &n,
                 reinterpret_cast<const Bytef*>(bytes.data() + 8), bytes.size() - 8) != Z_OK ||
      n != raw.size())
    return MakeError(ErrorCode::kCorrupt, where + "does not decompress");
  DemTile t;
  t.id = id;
  t.size = static_cast<int>(size);
  std::vector<float>* grids[3] = {&t.z_m, &t.count, &t.sigma_m};
  for (int g = 0; g < 3; ++g) {
    grids[g]->resize(cells);
    auto* dst = reinterpret_cast<uint8_t*>(grids[g]->data());
    const char* src = raw.data() + g * cells * 4;
    for (size_t i = 0; i < cells; ++i)
      for (int b = 0; b < 4; ++b) dst[4 * i + b] = static_cast<uint8_t>(src[b * cells + i]);
  }
  return t;
}

}  // namespace strata::mapping
