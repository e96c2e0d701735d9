#include "lidar_legs/detector.hpp"

#include <cmath>
#include <utility>

namespace lidar_legs {

Detector::Detector(LegClassifier classifier, DetectorParams params)
    : classifier_(std::move(classifier)), params_(std::move(params)) {
  if (std::isnan(params_.margin_threshold)) params_.margin_threshold = classifier_.threshold();
  if (!std::isfinite(params_.margin_threshold) || !(params_.max_leg_distance >= 0.0)) {
    throw std::invalid_argument("detector: margin_threshold must be finite (or NaN) and max_leg_distance >= 0");
  }
}

Detection Detector::detect(const Scan& scan) const {
  Detection out;
  const std::vector<Segment> segments = segment_scan(scan, params_.segmentation);
  out.segments = segments.size();
  const std::vector<FeatureVector> features = compute_features(segments);
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const FeatureVector& f = features[i];
    // segments beyond the leg range are dropped before the 150-tree walk, not after it
    if (params_.max_leg_distance > 0.0 && f[kDistance] > params_.max_leg_distance) continue;
    const double m = classifier_.margin(f);
    if (!(m > params_.margin_threshold)) continue;
    const SegmentGeometry g = segment_geometry(segments[i]);
    Leg leg;
    leg.x = params_.use_median ? g.mx : g.cx;
    leg.y = params_.use_median ? g.my : g.cy;
    leg.sx = std::sqrt(g.sxx);
    leg.sy = std::sqrt(g.syy);
    leg.margin = m;
    // relative to the threshold: 0.5 at the decision boundary, towards 1 the surer the vote, whatever
    // threshold the model was calibrated at (a calibrated threshold below 0 would otherwise give a
    // barely detected leg a score near 0, and a person's confidence c_type x score with it)
    leg.score = LegClassifier::score_of_margin(m - params_.margin_threshold);
    leg.segment = i;
    out.legs.push_back(leg);
  }
  out.persons = pair_legs(out.legs, params_.persons);
  return out;
}

}  // namespace lidar_legs
