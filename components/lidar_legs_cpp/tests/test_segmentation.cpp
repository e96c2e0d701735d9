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
