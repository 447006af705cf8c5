/// @file site_frame.h
/// @brief Geodetic <-> local map ENU at the site origin (GeographicLib LocalCartesian).
#pragma once

#include <memory>

#include <Eigen/Core>

namespace strata::mapping {

/// WGS84 geodetic coordinates; height above the ellipsoid, metres.
struct Geodetic {
  double lat_deg = 0;
  double lon_deg = 0;
  double height_m = 0;
};

/// The site's local frame: ENU metres at a geodetic origin. Immutable, thread-safe.
class SiteFrame {
 public:
  explicit SiteFrame(const Geodetic& origin);
  ~SiteFrame();
  SiteFrame(const SiteFrame&);
  SiteFrame& operator=(const SiteFrame&);

  const Geodetic& origin() const { return origin_; }
  /// Geodetic point in map ENU, metres.
  Eigen::Vector3d ToEnu(const Geodetic& g) const;
  /// Map ENU point as geodetic.
  Geodetic ToGeodetic(const Eigen::Vector3d& p_enu) const;

 private:
  struct Impl;
  Geodetic origin_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace strata::mapping
