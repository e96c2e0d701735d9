// Laser scan to points, and jump-distance segmentation.
//
// A scan is a fan of ranges at fixed angular steps. Readings that are NaN, infinite or outside
// [range_min, range_max] carry no point: drivers use them for "no return", and treating them as a
// point at range_max would invent a wall. Jump-distance segmentation then walks the valid points in
// beam order and starts a new segment wherever two consecutive valid points are farther apart than
// `jump_distance`; a leg seen by a 2D LIDAR is a short arc of closely spaced points, so it comes out
// as one segment separated from the wall behind it.
#pragma once

#include <cstddef>
#include <vector>

namespace lidar_legs {

// One laser scan, as sensor_msgs/LaserScan describes it. Angles in radians, ranges in metres.
struct Scan {
  std::vector<float> ranges;
  double angle_min = 0.0;        // angle of ranges[0] in the laser frame (x forward, y left)
  double angle_increment = 0.0;  // angle between consecutive beams, > 0 for a counter-clockwise scan
  double range_min = 0.0;        // readings below this are invalid (the sensor's blind zone)
  double range_max = 0.0;        // readings above this are invalid (no return)
};

// A valid reading turned into a point of the laser frame; `beam` is its index in Scan::ranges.
struct Point {
  double x = 0.0;
  double y = 0.0;
  std::size_t beam = 0;
};

// The valid readings of `scan` as points, in beam order. Throws std::invalid_argument if the scan's
// geometry is unusable (a non-finite angle or increment, range_max <= range_min).
std::vector<Point> scan_to_points(const Scan& scan);

struct SegmentationParams {
  // Two consecutive valid points farther apart than this (metres) belong to different segments.
  // 0.13 m is leg_tracker's cluster distance: wider than the gap between points on one leg at 5 m
  // (0.35 deg beams give 3 cm), narrower than the usual gap between a leg and what stands behind it.
  double jump_distance = 0.13;
  // Segments with fewer points are dropped: two points say nothing about a shape.
  std::size_t min_points = 3;
};

// A segment: consecutive valid points of one scan, in beam order.
struct Segment {
  std::vector<Point> points;
};

// Splits the valid points of a scan into segments at every jump larger than params.jump_distance.
// Invalid readings between two valid ones do not split by themselves; the distance between the valid
// points on either side decides. The scan is not treated as circular: the first and last beams of a
// scan with a field of view below 360 degrees are not neighbours.
std::vector<Segment> jump_distance_segments(const std::vector<Point>& points,
                                            const SegmentationParams& params = {});

}  // namespace lidar_legs
