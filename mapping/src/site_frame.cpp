#include "strata/mapping/site_frame.h"

#include <GeographicLib/LocalCartesian.hpp>

namespace strata::mapping {

struct SiteFrame::Impl {
  GeographicLib::LocalCartesian lc;
};

SiteFrame::SiteFrame(const Geodetic& origin)
    : origin_(origin),
      impl_(std::make_unique<Impl>(
          Impl{GeographicLib::LocalCartesian(origin.lat_deg, origin.lon_deg, origin.height_m)})) {}
SiteFrame::~SiteFrame() = default;
SiteFrame::SiteFrame(const SiteFrame& o)
    : origin_(o.origin_), impl_(std::make_unique<Impl>(*o.impl_)) {}
SiteFrame& SiteFrame::operator=(const SiteFrame& o) {
  origin_ = o.origin_;
  impl_ = std::make_unique<Impl>(*o.impl_);
  return *this;
}

Eigen::Vector3d SiteFrame::ToEnu(const Geodetic& g) const {
  Eigen::Vector3d p;
  impl_->lc.Forward(g.lat_deg, g.lon_deg, g.height_m, p.x(), p.y(), p.z());
  return p;
}

Geodetic SiteFrame::ToGeodetic(const Eigen::Vector3d& p_enu) const {
  Geodetic g;
  impl_->lc.Reverse(p_enu.x(), p_enu.y(), p_enu.z(), g.lat_deg, g.lon_deg, g.height_m);
  return g;
}

}  // namespace strata::mapping
