// Laser scan to points, and jump-distance segmentation.
//
// A scan is a fan of ranges at fixed angular steps. Readings that are NaN, infinite or outside
// [range_min, range_max] carry no point: drivers use them for "no return", and treating them as a
// point at range_max would invent a wall. Jump-distance segmentation then walks the valid points in
// beam order and starts a new segment wherever two consecutive valid points are farther apart than
// `jump_distance`; a leg seen by a 2D LIDAR is a short arc of closely spaced points, so it comes out
// as one segment separated from the wall behind it.
#pragma once

#include <cmath>
#include <cstddef>
#include <limits>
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

// Length of (dx, dy). Not std::hypot: its guard against overflow and underflow, which laser
// coordinates in metres never come near, made it a fifth of a scan's time.
inline double planar_norm(double dx, double dy) { return std::sqrt(dx * dx + dy * dy); }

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
  // Distances (metres) from the first point to the valid point before it and from the last point to
  // the valid point after it, whatever segment those belong to (also one dropped for being small);
  // negative when there is no such point (the edge of a scan with a field of view below 360 degrees,
  // or nothing else valid in the scan). They are the jump-distance features of Arras et al.
  double gap_before = -1.0;
  double gap_after = -1.0;
  // Occlusion at each end: the range of the valid point just outside the segment minus the range of
  // the segment's end point, metres (> 0: what is beside the segment is behind it, as beside a leg;
  // < 0: something in front hides part of it). When the beams just outside are invalid ("no return")
  // or farther than kAdjacentBeams away, nothing hides the segment: +infinity. Features cap it.
  double occlusion_before = std::numeric_limits<double>::infinity();
  double occlusion_after = std::numeric_limits<double>::infinity();
};

// A neighbouring point counts for the occlusion only if at most this many beams away (the beams in
// between being invalid): farther away it is something else, seen past a gap.
inline constexpr std::size_t kAdjacentBeams = 2;

// Splits the valid points of a scan into segments at every jump larger than params.jump_distance.
// Invalid readings between two valid ones do not split by themselves; the distance between the valid
// points on either side decides. With `circular` false (the default) the first and last points are not
// neighbours, as for any scanner whose field of view is below 360 degrees. With `circular` true (a full
// turn, see scan_is_full_circle) the last and first points are neighbours too: a segment that straddles
// the seam comes out as one segment, starting at the seam's far side (so its points stay in angular
// order).
std::vector<Segment> jump_distance_segments(const std::vector<Point>& points,
                                            const SegmentationParams& params = {}, bool circular = false);

// True when the scan's beams cover a full turn (n * |angle_increment| within half a beam of 2 pi), so
// that its last beam is the first beam's neighbour.
bool scan_is_full_circle(const Scan& scan);

// scan_to_points then jump_distance_segments, circular when the scan covers a full turn.
std::vector<Segment> segment_scan(const Scan& scan, const SegmentationParams& params = {});

}  // namespace lidar_legs
