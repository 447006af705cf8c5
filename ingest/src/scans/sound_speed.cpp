#include "strata/ingest/sound_speed.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace strata::ingest {

SoundSpeedProfile::SoundSpeedProfile() : depth_{0.0}, speed_{1500.0} {}

SoundSpeedProfile::SoundSpeedProfile(std::vector<double> depth_m, std::vector<double> speed_mps)
    : depth_(std::move(depth_m)), speed_(std::move(speed_mps)) {
  if (depth_.empty() || depth_.size() != speed_.size()) {
    throw std::invalid_argument(
        "sound speed profile: depths and speeds differ in count or are empty");
  }
  for (size_t k = 0; k < depth_.size(); ++k) {
    if (!(speed_[k] > 0) || !std::isfinite(speed_[k]) || !std::isfinite(depth_[k]) ||
        (k > 0 && !(depth_[k] > depth_[k - 1]))) {
      throw std::invalid_argument("sound speed profile: sample " + std::to_string(k) +
                                  " is not finite, positive and deeper than the one before");
    }
  }
}

double SoundSpeedProfile::SpeedAt(double d) const {
  if (d <= depth_.front()) return speed_.front();
  if (d >= depth_.back()) return speed_.back();
  const size_t k = std::upper_bound(depth_.begin(), depth_.end(), d) - depth_.begin();
  const double f = (d - depth_[k - 1]) / (depth_[k] - depth_[k - 1]);
  return speed_[k - 1] + f * (speed_[k] - speed_[k - 1]);
}

RayWalker::RayWalker(const SoundSpeedProfile& profile, double depth0_m, double beta0_rad)
    : ssp_(&profile), beta_(beta0_rad) {
  p_ = std::sin(beta0_rad) / profile.SpeedAt(depth0_m);
  const auto& d = profile.depths();
  layer_ = std::upper_bound(d.begin(), d.end(), depth0_m) - d.begin();  // first sample below
  top_ = {depth0_m, 0.0, 0.0};
  EnterLayer(layer_);
}

void RayWalker::EnterLayer(size_t k) {
  // The layer spans [top_.depth, depth[k]) with speed linear between them; beyond the
  // last sample the speed is constant.
  layer_ = k;
  const auto& d = ssp_->depths();
  c_top_ = ssp_->SpeedAt(top_.depth_m);
  if (k < d.size()) {
    layer_bottom_ = d[k];
    g_ = (ssp_->SpeedAt(layer_bottom_) - c_top_) / (layer_bottom_ - top_.depth_m);
  } else {
    layer_bottom_ = std::numeric_limits<double>::infinity();
    g_ = 0;
  }
}

RayPoint RayWalker::At(double depth_m) {
  while (depth_m > layer_bottom_) {
    const RayPoint bottom = At(layer_bottom_);
    top_ = bottom;
    EnterLayer(layer_ + 1);
  }
  const double dz = depth_m - top_.depth_m;
  const double c = c_top_ + g_ * dz;
  const double s0 = p_ * c_top_, s1 = p_ * c;  // sin(beta) at the top and at depth
  const double cos0 = std::sqrt(std::max(0.0, 1 - s0 * s0));
  const double cos1 = std::sqrt(std::max(0.0, 1 - s1 * s1));
  beta_ = std::asin(std::min(1.0, s1));
  RayPoint r{depth_m, top_.horizontal_m, top_.time_s};
  if (std::fabs(g_) * dz < 1e-9 * c_top_) {
    // Constant speed: a straight line.
    const double cosb = std::max(cos0, 1e-9);
    r.horizontal_m += dz * s0 / cosb;
    r.time_s += dz / (c_top_ * cosb);
    return r;
  }
  if (p_ < 1e-9) {
    // (Nearly) vertical ray: dt = ln(c1 / c0) / g; dx -> p (c1^2 - c0^2) / (2 g) as p -> 0.
    r.horizontal_m += p_ * (c * c - c_top_ * c_top_) / (2 * g_);
    r.time_s += std::log(c / c_top_) / g_;
    return r;
  }
  // Circular arc of radius 1 / (p g): dx = (cos b0 - cos b1) / (p g),
  // dt = ln[(c1 / c0) (1 + cos b0) / (1 + cos b1)] / g.
  r.horizontal_m += (cos0 - cos1) / (p_ * g_);
  r.time_s += std::log((c / c_top_) * (1 + cos0) / (1 + cos1)) / g_;
  return r;
}

RayPoint RayWalker::AtTime(double time_s) {
  while (true) {
    const double cos_top = std::sqrt(std::max(0.0, 1 - p_ * c_top_ * p_ * c_top_));
    if (std::isinf(layer_bottom_) || std::fabs(g_) < 1e-12) {
      // Constant speed: straight, dz = dt c cos(beta).
      const double dz = std::max(0.0, time_s - top_.time_s) * c_top_ * std::max(cos_top, 1e-9);
      if (std::isinf(layer_bottom_) || top_.depth_m + dz <= layer_bottom_)
        return At(top_.depth_m + dz);
    } else {
      const RayPoint bottom = At(layer_bottom_);
      if (bottom.time_s >= time_s) {
        // Newton on depth: dt/dz = 1 / (c cos(beta)); t(z) is increasing and smooth here.
        double z = top_.depth_m + (time_s - top_.time_s) / (bottom.time_s - top_.time_s) *
                                      (layer_bottom_ - top_.depth_m);
        RayPoint r = At(z);
        for (int it = 0; it < 8 && std::fabs(r.time_s - time_s) > 1e-12; ++it) {
          const double c = c_top_ + g_ * (z - top_.depth_m);
          z = std::clamp(z + (time_s - r.time_s) * c * std::cos(beta_), top_.depth_m,
                         layer_bottom_);
          r = At(z);
        }
        return r;
      }
    }
    top_ = At(layer_bottom_);
    EnterLayer(layer_ + 1);
  }
}

RayPoint PointAtTime(const SoundSpeedProfile& profile, double depth0_m, double beta0_rad,
                     double time_s) {
  return RayWalker(profile, depth0_m, beta0_rad).AtTime(time_s);
}

}  // namespace strata::ingest
