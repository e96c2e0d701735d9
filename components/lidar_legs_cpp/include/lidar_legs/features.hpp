// Geometric features of a laser segment, for telling legs from everything else.
//
// After K. O. Arras, O. Martinez Mozos, W. Burgard, "Using Boosted Features for the Detection of People
// in 2D Range Data", ICRA 2007, and A. Leigh et al.'s leg_tracker (ICRA 2015): each feature is cheap,
// weak on its own, and AdaBoost picks and weights them. They are invariant to the segment's bearing, so
// a leg seen at the left edge of the scan looks like one seen straight ahead.
//
// The features are fixed: a trained model is only valid for the exact list below (kFeatureNames, which
// the model file records and the loader checks), so nothing here is a run-time parameter.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "lidar_legs/segmentation.hpp"

namespace lidar_legs {

// Order of the entries of a FeatureVector.
enum Feature : std::size_t {
  kNumPoints = 0,         // number of points
  kStdDev,                // sqrt(sum |p - mean|^2 / (n - 1)), metres
  kMeanDevFromMedian,     // mean |p - median|, the median taken per coordinate, metres
  kJumpBefore,            // Segment::gap_before, metres, at most kJumpCap (also with no point before)
  kJumpAfter,             // Segment::gap_after, metres, at most kJumpCap (also with no point after)
  kWidth,                 // |last - first|, metres
  kLinearity,             // 1 - l_min / l_max of the points' scatter matrix: 1 on a line, 0 on a blob
  kLineResidual,          // sum of squared orthogonal distances to the total-least-squares line, m^2
  kCircularity,           // sum of squared radial residuals to the fitted circle, m^2 (0 on a circle)
  kCircleRadius,          // radius of the least-squares circle (Kasa fit), metres, at most kMaxRadius
  kBoundaryLength,        // sum of distances between consecutive points, metres
  kBoundaryRegularity,    // standard deviation of those distances, metres
  kMeanCurvature,         // mean Menger curvature 4 A / (a b c) over consecutive triples, 1/metres
  kMeanAngularDifference, // mean turning angle between consecutive chords, radians; > 0 when the
                          // boundary bulges towards the sensor (a leg), < 0 for a concave corner
  kDistance,              // distance from the sensor to the centroid, metres
  // Context: where the segment stands among the scan's other segments. A leg usually has its partner
  // within a stride and little else around it; a chair leg has three more, clutter has many.
  kNearestSegment,        // centroid distance to the nearest other segment, metres (<= kFarJump)
  kNearestSimilarSegment, // same, among segments whose width differs by < kSimilarWidth
  kSegmentsNearby,        // number of other segments whose centroid is within kNeighbourhood
  // Shape against the sensor's view, for leg-sized pieces of furniture and wall.
  kConvexity,             // range of the fitted circle's centre minus range of the centroid, metres, in
                          // [-kConvexityCap, kConvexityCap]: > 0 when the arc bulges towards the sensor
                          // (about 2r/pi for a leg's near half), < 0 when it is concave; 0 with no circle
  kInscribedAngleMean,    // mean over the inner points of the angle first-point, point, last-point,
                          // radians (Xavier et al. 2005): constant on a circle's arc, pi on a line
  kInscribedAngleStd,     // their standard deviation, radians: ~0 on an arc or a line, large on a corner
  kOcclusionMin,          // the smaller of Segment::occlusion_before/after, metres, in
                          // [-kOcclusionCap, kOcclusionCap]: < 0 when something in front hides an end
  kOcclusionMax,          // the larger of them, same units and cap
  kIncidence,             // |cos| of the angle between the points' main axis and the sensor's ray to the
                          // centroid: ~0 for a leg (its chord faces the sensor), ~1 for a grazed wall
  kPointsPerExpected,     // number of points / the number a 0.1 m object facing the sensor at the
                          // centroid's range would give (from the segment's own beam spacing)
  kFeatureCount
};

using FeatureVector = std::array<float, kFeatureCount>;

// Names of the features in FeatureVector order, as written into model files.
extern const std::array<const char*, kFeatureCount> kFeatureNames;

// Distances to other segments larger than this (metres) are reported as this, as is a missing one:
// past a few metres a distance says only "nothing close", and capping keeps scanners with a longer
// range inside the trained domain.
inline constexpr double kFarJump = 10.0;
// Cap of the jump distances (metres). A jump is always above the segmentation's jump_distance; up to
// about a stride it says what stands beside the segment (the other leg, a chair), beyond it only
// "free space". leg_tracker's positive bags were cut out of their scenes, so their long jumps
// describe the cutting, not legs: capping at 0.3 m keeps what is real and drops that (measured while
// developing, on the held-out bags: segment recall 0.81 against 0.77 uncapped, at 0.5 false legs per
// scan; the training report compares the jumps used and ignored).
inline constexpr double kJumpCap = 0.3;
// Radius reported for (nearly) collinear segments, whose circle fit is degenerate, and the cap of all
// fitted radii (metres).
inline constexpr double kMaxRadius = 10.0;

// Two segments are "similar" for kNearestSimilarSegment when their widths differ by less than this
// (metres): two legs of one person differ little, a leg and a wall piece a lot.
inline constexpr double kSimilarWidth = 0.08;
// Radius (metres) of the neighbourhood counted by kSegmentsNearby: about a person's footprint.
inline constexpr double kNeighbourhood = 1.0;

// Cap of kConvexity (metres): beyond it the fit says only "flat".
inline constexpr double kConvexityCap = 1.0;
// Cap of the occlusion features (metres): a background farther behind than this, or none at all (no
// return, or leg_tracker's positive scans cut out around their legs), is just "free space".
inline constexpr double kOcclusionCap = 0.5;
// Width (metres) of the object kPointsPerExpected compares with: about a leg's.
inline constexpr double kExpectedWidth = 0.1;

// Where a segment is and how spread out it is, for the pose of a detection.
struct SegmentGeometry {
  double cx = 0.0, cy = 0.0;  // centroid (laser frame, metres)
  double mx = 0.0, my = 0.0;  // per-coordinate median
  double sxx = 0.0, sxy = 0.0, syy = 0.0;  // covariance of the points (population), m^2
};

SegmentGeometry segment_geometry(const Segment& segment);

// The features of one segment on its own: the context features say "alone" (kFarJump, kFarJump, 0).
// Throws std::invalid_argument for a segment of fewer than 3 points (segmentation's min_points should
// be at least 3).
FeatureVector compute_features(const Segment& segment);

// The features of each segment of one scan, in order, context features included.
std::vector<FeatureVector> compute_features(const std::vector<Segment>& segments);

}  // namespace lidar_legs
