#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "lidar_legs/segmentation.hpp"

using namespace lidar_legs;

namespace {

// A scan over [-pi/2, pi/2] with `n` beams, every range set to `r`.
Scan flat_scan(std::size_t n, float r) {
  Scan s;
  s.ranges.assign(n, r);
  s.angle_min = -M_PI / 2;
  s.angle_increment = M_PI / static_cast<double>(n - 1);
  s.range_min = 0.05;
  s.range_max = 10.0;
  return s;
}

}  // namespace

TEST(ScanToPoints, SkipsNaNInfiniteAndOutOfRange) {
  Scan s = flat_scan(7, 2.0f);
  s.ranges[1] = std::numeric_limits<float>::quiet_NaN();
  s.ranges[2] = std::numeric_limits<float>::infinity();
  s.ranges[3] = 0.01f;  // below range_min
  s.ranges[4] = 20.0f;  // above range_max
  const auto pts = scan_to_points(s);
  ASSERT_EQ(pts.size(), 3u);
  EXPECT_EQ(pts[0].beam, 0u);
  EXPECT_EQ(pts[1].beam, 5u);
  EXPECT_EQ(pts[2].beam, 6u);
  // beam 0 looks right (-90 degrees): x = 0, y = -2
  EXPECT_NEAR(pts[0].x, 0.0, 1e-9);
  EXPECT_NEAR(pts[0].y, -2.0, 1e-9);
}

TEST(ScanToPoints, RejectsUnusableGeometry) {
  Scan s = flat_scan(5, 1.0f);
  s.range_max = s.range_min;
  EXPECT_THROW(scan_to_points(s), std::invalid_argument);
  s = flat_scan(5, 1.0f);
  s.angle_increment = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(scan_to_points(s), std::invalid_argument);
}

TEST(JumpDistance, SplitsAtGapsAndDropsSmallSegments) {
  // 181 beams of 1 degree at 1 m: neighbours are 1.7 cm apart. Put a near object on beams 50-59
  // (0.5 m away) and a single stray point on beam 120.
  Scan s = flat_scan(181, 1.0f);
  for (std::size_t i = 50; i < 60; ++i) s.ranges[i] = 0.5f;
  s.ranges[120] = 0.3f;
  const auto segs = jump_distance_segments(scan_to_points(s));
  // wall [0,49], object [50,59], wall [60,119], wall [121,180]; the stray single point is dropped
  ASSERT_EQ(segs.size(), 4u);
  EXPECT_EQ(segs[0].points.front().beam, 0u);
  EXPECT_EQ(segs[0].points.back().beam, 49u);
  EXPECT_EQ(segs[1].points.size(), 10u);
  EXPECT_EQ(segs[2].points.back().beam, 119u);
  EXPECT_EQ(segs[3].points.front().beam, 121u);
}

TEST(JumpDistance, InvalidReadingsDoNotSplitByThemselves) {
  Scan s = flat_scan(181, 1.0f);
  s.ranges[90] = std::numeric_limits<float>::quiet_NaN();  // a 2-degree hole is 3.5 cm at 1 m
  const auto segs = jump_distance_segments(scan_to_points(s));
  ASSERT_EQ(segs.size(), 1u);
  EXPECT_EQ(segs[0].points.size(), 180u);
}

TEST(JumpDistance, EmptyScanGivesNoSegment) {
  Scan s = flat_scan(10, std::numeric_limits<float>::quiet_NaN());
  EXPECT_TRUE(jump_distance_segments(scan_to_points(s)).empty());
}

TEST(JumpDistance, SinglePointsBetweenGapsAreDropped) {
  // Every other beam invalid at 5 m (1 degree beams: 8.7 cm apart, 17 cm across a hole): isolated points.
  Scan s = flat_scan(41, 5.0f);
  for (std::size_t i = 0; i < s.ranges.size(); i += 2) s.ranges[i] = std::numeric_limits<float>::quiet_NaN();
  SegmentationParams p;
  EXPECT_TRUE(jump_distance_segments(scan_to_points(s), p).empty());
  p.min_points = 1;
  EXPECT_EQ(jump_distance_segments(scan_to_points(s), p).size(), 20u);
}

TEST(JumpDistance, GapsGiveNeighbourDistances) {
  Scan s = flat_scan(181, 1.0f);
  for (std::size_t i = 50; i < 60; ++i) s.ranges[i] = 0.5f;
  const auto segs = segment_scan(s);
  ASSERT_EQ(segs.size(), 3u);
  EXPECT_LT(segs[0].gap_before, 0.0);  // the edge of the field of view: no neighbour
  EXPECT_NEAR(segs[0].gap_after, 0.5, 0.02);
  EXPECT_NEAR(segs[1].gap_before, 0.5, 0.02);
  EXPECT_NEAR(segs[1].gap_after, 0.5, 0.02);
  EXPECT_LT(segs[2].gap_after, 0.0);
}

TEST(JumpDistance, OcclusionSaysWhetherTheNeighbourIsInFrontOrBehind) {
  // an object at 0.5 m before a wall at 1 m: the wall beside it is 0.5 m behind, the object beside
  // the wall 0.5 m in front
  Scan s = flat_scan(181, 1.0f);
  for (std::size_t i = 50; i < 60; ++i) s.ranges[i] = 0.5f;
  auto segs = segment_scan(s);
  ASSERT_EQ(segs.size(), 3u);
  EXPECT_NEAR(segs[1].occlusion_before, 0.5, 1e-6);
  EXPECT_NEAR(segs[1].occlusion_after, 0.5, 1e-6);
  EXPECT_NEAR(segs[0].occlusion_after, -0.5, 1e-6);
  EXPECT_NEAR(segs[2].occlusion_before, -0.5, 1e-6);
  EXPECT_TRUE(std::isinf(segs[0].occlusion_before));  // the field of view's edge: nothing in front
  // no return on the beams beside the object (more than kAdjacentBeams of them): free space
  for (std::size_t i = 45; i < 50; ++i) s.ranges[i] = std::numeric_limits<float>::quiet_NaN();
  segs = segment_scan(s);
  ASSERT_EQ(segs.size(), 3u);
  EXPECT_TRUE(std::isinf(segs[1].occlusion_before));
  EXPECT_TRUE(std::isinf(segs[0].occlusion_after));
  EXPECT_NEAR(segs[1].occlusion_after, 0.5, 1e-6);
}

TEST(JumpDistance, FieldOfViewEdgesAreNotNeighboursBelowAFullTurn) {
  // 270 degrees: the first and last beams are 90 degrees apart, never one segment.
  Scan s;
  s.ranges.assign(271, 1.0f);
  s.angle_min = -3.0 * M_PI / 4.0;
  s.angle_increment = M_PI / 180.0;
  s.range_min = 0.05;
  s.range_max = 10.0;
  EXPECT_FALSE(scan_is_full_circle(s));
  EXPECT_EQ(segment_scan(s).size(), 1u);
  EXPECT_LT(segment_scan(s)[0].gap_before, 0.0);
}

TEST(JumpDistance, FullTurnWrapsAtTheSeam) {
  // 360 one-degree beams on a 1 m circle; an object on beams 355..359 and 0..4 straddles the seam.
  Scan s;
  s.ranges.assign(360, 1.0f);
  s.angle_min = -M_PI;
  s.angle_increment = M_PI / 180.0;
  s.range_min = 0.05;
  s.range_max = 10.0;
  ASSERT_TRUE(scan_is_full_circle(s));
  for (std::size_t i = 0; i < 5; ++i) s.ranges[i] = 0.5f;
  for (std::size_t i = 355; i < 360; ++i) s.ranges[i] = 0.5f;
  const auto segs = segment_scan(s);
  ASSERT_EQ(segs.size(), 2u);
  // the straddling object is one segment of 10 points in angular order: 355..359 then 0..4
  const Segment& obj = segs[0];
  ASSERT_EQ(obj.points.size(), 10u);
  EXPECT_EQ(obj.points.front().beam, 355u);
  EXPECT_EQ(obj.points.back().beam, 4u);
  EXPECT_EQ(segs[1].points.size(), 350u);
  EXPECT_NEAR(obj.gap_before, 0.5, 0.02);
  EXPECT_NEAR(obj.gap_after, 0.5, 0.02);
  // a plain wall all around is one closed segment
  s.ranges.assign(360, 1.0f);
  EXPECT_EQ(segment_scan(s).size(), 1u);
  // without the wrap the same object is two pieces of 5 points
  for (std::size_t i = 0; i < 5; ++i) s.ranges[i] = 0.5f;
  for (std::size_t i = 355; i < 360; ++i) s.ranges[i] = 0.5f;
  EXPECT_EQ(jump_distance_segments(scan_to_points(s), {}, false).size(), 3u);
}
