// The whole per-scan pipeline: segmentation, features, classification, persons.
#pragma once

#include <limits>
#include <vector>

#include "lidar_legs/classifier.hpp"
#include "lidar_legs/features.hpp"
#include "lidar_legs/persons.hpp"
#include "lidar_legs/segmentation.hpp"

namespace lidar_legs {

struct DetectorParams {
  SegmentationParams segmentation;
  // A segment is a leg when the classifier's margin exceeds this; NaN (the default) takes the model's
  // calibrated LegClassifier::threshold(). Raise it to trade recall for precision.
  double margin_threshold = std::numeric_limits<double>::quiet_NaN();
  // Legs farther than this from the sensor (metres) are ignored: beyond it a leg is 2-3 points and
  // the training data had none. 0 = no limit.
  double max_leg_distance = 0.0;
  // Pose of a leg: the median of its points when true (robust to a stray point from the background
  // at the segment's edge), the centroid otherwise.
  bool use_median = false;
  PersonParams persons;
};

struct Detection {
  std::size_t segments = 0;  // segments in the scan
  std::vector<Leg> legs;
  std::vector<Person> persons;
};

class Detector {
 public:
  Detector(LegClassifier classifier, DetectorParams params);
  // Throws std::invalid_argument for a scan with unusable geometry (see scan_to_points).
  Detection detect(const Scan& scan) const;
  const DetectorParams& params() const { return params_; }
  const LegClassifier& classifier() const { return classifier_; }

 private:
  LegClassifier classifier_;
  DetectorParams params_;
};

}  // namespace lidar_legs
