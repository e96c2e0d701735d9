#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "lidar_legs/features.hpp"

using namespace lidar_legs;

namespace {

// Points on a circle of radius r centred at (cx, cy), from angle a0 to a1 (radians), n points.
Segment arc(double cx, double cy, double r, double a0, double a1, std::size_t n) {
  Segment s;
  for (std::size_t i = 0; i < n; ++i) {
    const double a = a0 + (a1 - a0) * static_cast<double>(i) / static_cast<double>(n - 1);
    s.points.push_back(Point{cx + r * std::cos(a), cy + r * std::sin(a), i});
  }
  return s;
}

// Points on a straight line from (x0, y0) to (x1, y1).
Segment line(double x0, double y0, double x1, double y1, std::size_t n) {
  Segment s;
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / static_cast<double>(n - 1);
    s.points.push_back(Point{x0 + t * (x1 - x0), y0 + t * (y1 - y0), i});
  }
  return s;
}

}  // namespace

TEST(Features, ArcGivesItsRadiusCurvatureAndWidth) {
  // The near half of a 7 cm leg 2 m ahead, as a sensor at the origin sees it (counter-clockwise).
  const double r = 0.07;
  const Segment s = arc(2.0, 0.0, r, M_PI / 2 + M_PI, M_PI / 2, 15);
  const FeatureVector f = compute_features(s);
  EXPECT_FLOAT_EQ(f[kNumPoints], 15.0f);
  EXPECT_NEAR(f[kCircleRadius], r, 1e-6);
  EXPECT_NEAR(f[kCircularity], 0.0, 1e-9);
  EXPECT_NEAR(f[kMeanCurvature], 1.0 / r, 1e-3);
  EXPECT_NEAR(f[kWidth], 2 * r, 1e-6);
  EXPECT_NEAR(f[kBoundaryLength], 2 * r * std::sin(M_PI / 28) * 14, 1e-6);  // 14 chords of pi/14
  EXPECT_NEAR(f[kBoundaryRegularity], 0.0, 1e-7);
  EXPECT_NEAR(f[kMeanAngularDifference], M_PI / 14, 1e-5);  // bulges towards the sensor: positive
  EXPECT_LT(f[kLinearity], 0.9);
  double cx = 0.0;
  for (const Point& p : s.points) cx += p.x / 15.0;
  EXPECT_NEAR(f[kDistance], cx, 1e-6);  // the centroid is on the x axis
  EXPECT_NEAR(f[kDistance], 2.0 - r * 2.0 / M_PI, 0.005);
}

TEST(Features, LegArcIsConvexWithConstantInscribedAngleAndFacesTheSensor) {
  // The near half of a 7 cm leg 2 m ahead, 15 points over the sensor's beams: the circle's centre lies
  // 2r/pi behind the centroid; every inscribed angle over a half circle's diameter is a right angle.
  const double r = 0.07;
  Segment s = arc(2.0, 0.0, r, M_PI / 2 + M_PI, M_PI / 2, 15);
  for (std::size_t i = 0; i < s.points.size(); ++i) s.points[i].beam = 100 + i;
  const FeatureVector f = compute_features(s);
  double cx = 0.0;
  for (const Point& p : s.points) cx += p.x / 15.0;
  EXPECT_NEAR(f[kConvexity], 2.0 - cx, 1e-5);
  EXPECT_NEAR(f[kConvexity], r * 2.0 / M_PI, 0.005);
  EXPECT_NEAR(f[kInscribedAngleMean], M_PI / 2, 1e-5);
  EXPECT_NEAR(f[kInscribedAngleStd], 0.0, 1e-3);
  EXPECT_NEAR(f[kIncidence], 0.0, 1e-5);  // the chord is across the ray
  // the end points are 0.14 m apart at 2 m over 14 beams: a 0.1 m object gives 10 beams' worth
  const double beam = 2.0 * std::atan2(r, 2.0) / 14.0;
  EXPECT_NEAR(f[kPointsPerExpected], 15.0 / (kExpectedWidth / (cx * beam)), 1e-4);
  // no neighbour at either end: free space on both sides, capped
  EXPECT_FLOAT_EQ(f[kOcclusionMin], static_cast<float>(kOcclusionCap));
  EXPECT_FLOAT_EQ(f[kOcclusionMax], static_cast<float>(kOcclusionCap));
}

TEST(Features, ConcaveArcAndGrazedLineAndCorner) {
  // the inside of a 1 m circle around the sensor: its centre (the sensor) is 1 m nearer than the points
  const FeatureVector concave = compute_features(arc(0.0, 0.0, 1.0, -0.3, 0.3, 20));
  EXPECT_LT(concave[kConvexity], -0.9);
  // a wall seen along the ray (grazed): main axis along the ray; a line's inscribed angles are pi
  const FeatureVector grazed = compute_features(line(1.0, 0.0, 1.3, 0.0, 10));
  EXPECT_NEAR(grazed[kIncidence], 1.0, 1e-6);
  EXPECT_NEAR(grazed[kInscribedAngleMean], M_PI, 1e-6);
  EXPECT_NEAR(grazed[kInscribedAngleStd], 0.0, 1e-6);
  EXPECT_FLOAT_EQ(grazed[kConvexity], 0.0f);  // no circle fits a line
  // a right-angled corner of two 0.2 m sides, 0.05 m steps: the angle at its apex is pi/2, at the
  // point at distance d from the apex on either side it is pi/2 + atan(d / 0.2)
  Segment corner = line(1.0, 0.2, 1.0, 0.0, 5);
  const Segment side = line(1.0, 0.0, 1.2, 0.0, 5);
  corner.points.insert(corner.points.end(), side.points.begin() + 1, side.points.end());
  std::vector<double> angles = {M_PI / 2};
  for (double d : {0.05, 0.1, 0.15}) angles.insert(angles.end(), 2, M_PI / 2 + std::atan(d / 0.2));
  double mean = 0.0, sq = 0.0;
  for (double a : angles) mean += a / 7.0;
  for (double a : angles) sq += (a - mean) * (a - mean) / 7.0;
  const FeatureVector c = compute_features(corner);
  EXPECT_NEAR(c[kInscribedAngleMean], mean, 1e-6);
  EXPECT_NEAR(c[kInscribedAngleStd], std::sqrt(sq), 1e-5);
  EXPECT_GT(c[kInscribedAngleStd], 0.1);  // unlike an arc's or a line's
}

TEST(Features, OcclusionIsTheNeighboursRangeDifferenceCapped) {
  Segment s = line(1.0, 0.0, 1.0, 0.1, 5);
  s.occlusion_before = 0.2;                                   // the wall beside it is 0.2 m behind
  s.occlusion_after = -3.0;                                   // something far in front hides this end
  FeatureVector f = compute_features(s);
  EXPECT_NEAR(f[kOcclusionMin], -kOcclusionCap, 1e-6);
  EXPECT_NEAR(f[kOcclusionMax], 0.2, 1e-6);
}

TEST(Features, ConcaveArcHasNegativeAngularDifference) {
  // The inside of a 1 m circle around the sensor, seen from its centre, bends away from it.
  const Segment s = arc(0.0, 0.0, 1.0, -0.3, 0.3, 20);
  const FeatureVector f = compute_features(s);
  EXPECT_LT(f[kMeanAngularDifference], 0.0);
  EXPECT_NEAR(f[kCircleRadius], 1.0, 1e-6);
  EXPECT_NEAR(f[kDistance], 1.0, 0.02);
}

TEST(Features, AngularDifferenceSignDoesNotDependOnScanDirection) {
  Segment s = arc(2.0, 0.0, 0.07, 3 * M_PI / 2, M_PI / 2, 15);
  const float ccw = compute_features(s)[kMeanAngularDifference];
  std::reverse(s.points.begin(), s.points.end());
  EXPECT_NEAR(compute_features(s)[kMeanAngularDifference], ccw, 1e-6);
}

TEST(Features, LineHasLinearityOneAndNoCurvature) {
  const Segment s = line(1.0, -1.0, 1.0, 1.0, 30);
  const FeatureVector f = compute_features(s);
  EXPECT_NEAR(f[kLinearity], 1.0, 1e-9);
  EXPECT_NEAR(f[kLineResidual], 0.0, 1e-9);
  EXPECT_NEAR(f[kMeanCurvature], 0.0, 1e-9);
  EXPECT_NEAR(f[kMeanAngularDifference], 0.0, 1e-9);
  EXPECT_FLOAT_EQ(f[kCircleRadius], static_cast<float>(kMaxRadius));  // degenerate fit, capped
  EXPECT_NEAR(f[kWidth], 2.0, 1e-6);
  EXPECT_NEAR(f[kBoundaryLength], 2.0, 1e-6);
  EXPECT_NEAR(f[kDistance], 1.0, 1e-6);
  // centroid and median are (1, 0): both deviations reduce to sums over |y|
  double ss = 0.0, sa = 0.0;
  for (const Point& p : s.points) ss += p.y * p.y, sa += std::fabs(p.y);
  EXPECT_NEAR(f[kStdDev], std::sqrt(ss / 29.0), 1e-6);
  EXPECT_NEAR(f[kMeanDevFromMedian], sa / 30.0, 1e-6);
}

TEST(Features, NoisyLineIsStillNearlyLinear) {
  Segment s = line(0.5, 2.0, 1.5, 2.0, 40);
  for (std::size_t i = 0; i < s.points.size(); ++i) s.points[i].y += (i % 2 ? 0.005 : -0.005);
  const FeatureVector f = compute_features(s);
  EXPECT_GT(f[kLinearity], 0.99);
  EXPECT_NEAR(f[kLineResidual], 40 * 0.005 * 0.005, 1e-5);
}

TEST(Features, JumpsComeFromTheSegmentGapsAndAreCapped) {
  Segment s = line(1.0, 0.0, 1.0, 0.1, 5);
  s.gap_before = 0.2;
  s.gap_after = -1.0;  // no neighbour
  FeatureVector f = compute_features(s);
  EXPECT_NEAR(f[kJumpBefore], 0.2, 1e-6);
  EXPECT_FLOAT_EQ(f[kJumpAfter], static_cast<float>(kJumpCap));
  s.gap_after = 50.0;
  f = compute_features(s);
  EXPECT_FLOAT_EQ(f[kJumpAfter], static_cast<float>(kJumpCap));
}

TEST(Features, MedianAndGeometry) {
  Segment s = line(1.0, 0.0, 1.0, 0.2, 5);
  s.points.back().x = 3.0;  // an outlier moves the centroid, not the median
  const SegmentGeometry g = segment_geometry(s);
  EXPECT_NEAR(g.mx, 1.0, 1e-12);
  EXPECT_NEAR(g.my, 0.1, 1e-12);
  EXPECT_NEAR(g.cx, 1.4, 1e-12);
}

TEST(Features, TooFewPointsIsAnError) {
  EXPECT_THROW(compute_features(line(0, 0, 1, 1, 2)), std::invalid_argument);
}

TEST(Features, AllFiniteOnRepeatedPoints) {
  Segment s;
  for (std::size_t i = 0; i < 5; ++i) s.points.push_back(Point{1.0, 1.0, i});
  const FeatureVector f = compute_features(s);
  for (float v : f) EXPECT_TRUE(std::isfinite(v));
}
