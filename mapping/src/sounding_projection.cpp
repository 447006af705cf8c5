// Map-frame soundings into the site's projected CRS (strata export soundings).
#include "strata/mapping/sounding_projection.h"

#include <ogr_spatialref.h>

namespace strata::mapping {

/// The frame, the two CRSs and the transformation between them (kept together: the
/// transformation was made from these objects).
struct SoundingProjection::Impl {
  explicit Impl(const SiteFrame& f, const std::string& c) : frame(f), crs(c) {}
  SiteFrame frame;
  std::string crs;
  OGRSpatialReference geo, dst;
  std::unique_ptr<OGRCoordinateTransformation> to_proj;
};

Result<SoundingProjection> SoundingProjection::Create(const SiteFrame& frame,
                                                      const std::string& crs) {
  auto impl = std::make_unique<Impl>(frame, crs);
  OGRSpatialReference &geo = impl->geo, &dst = impl->dst;
  geo.importFromEPSG(4326);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);  // lon, lat
  if (dst.SetFromUserInput(crs.c_str()) != OGRERR_NONE || !dst.IsProjected())
    return MakeError(ErrorCode::kInvalidArgument, "'" + crs + "' is not a projected CRS");
  dst.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  impl->to_proj.reset(OGRCreateCoordinateTransformation(&geo, &dst));
  if (!impl->to_proj)
    return MakeError(ErrorCode::kUnsupported, "no transformation from WGS84 to " + crs);
  return SoundingProjection(std::move(impl));
}

SoundingProjection::SoundingProjection(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SoundingProjection::~SoundingProjection() = default;
SoundingProjection::SoundingProjection(SoundingProjection&&) noexcept = default;
SoundingProjection& SoundingProjection::operator=(SoundingProjection&&) noexcept = default;

Result<void> SoundingProjection::Project(std::span<const Eigen::Vector3f> points_map,
                                         ProjectedPoints& out) {
  const size_t m = points_map.size();
  std::vector<double>&x = out.x, &y = out.y, &z = out.z;
  x.resize(m), y.resize(m), z.assign(m, 0.0);
  for (size_t i = 0; i < m; ++i) {
    // Horizontal position at the datum, as the COG maps a cell centre into the map frame
    // (ToEnu at the origin height); the height stays map-frame z, the COG's elevation.
    const auto& p = points_map[i];
    const Geodetic g = impl_->frame.ToGeodetic({p.x(), p.y(), 0.0});
    x[i] = g.lon_deg, y[i] = g.lat_deg;
  }
  if (!impl_->to_proj->Transform(m, x.data(), y.data(), z.data()))
    return MakeError(ErrorCode::kInternal, "transform to " + impl_->crs + " failed");
  for (size_t i = 0; i < m; ++i) z[i] = points_map[i].z();
  return {};
}

}  // namespace strata::mapping
