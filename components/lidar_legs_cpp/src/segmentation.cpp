#include "lidar_legs/segmentation.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace lidar_legs {

std::vector<Point> scan_to_points(const Scan& scan) {
  if (!std::isfinite(scan.angle_min) || !std::isfinite(scan.angle_increment)) {
    throw std::invalid_argument("scan: angle_min and angle_increment must be finite");
  }
  if (!(scan.range_max > scan.range_min)) {
    throw std::invalid_argument("scan: range_max (" + std::to_string(scan.range_max) +
                                ") must be greater than range_min (" + std::to_string(scan.range_min) + ")");
  }
  std::vector<Point> points;
  points.reserve(scan.ranges.size());
  for (std::size_t i = 0; i < scan.ranges.size(); ++i) {
    const double r = scan.ranges[i];
    if (!std::isfinite(r) || r < scan.range_min || r > scan.range_max) continue;
    const double angle = scan.angle_min + static_cast<double>(i) * scan.angle_increment;
    points.push_back(Point{r * std::cos(angle), r * std::sin(angle), i});
  }
  return points;
}

std::vector<Segment> jump_distance_segments(const std::vector<Point>& points,
                                            const SegmentationParams& params, bool circular) {
  if (!(params.jump_distance > 0.0)) {
    throw std::invalid_argument("segmentation: jump_distance must be > 0");
  }
  const double jump_sq = params.jump_distance * params.jump_distance;
  const auto far_apart = [jump_sq](const Point& a, const Point& b) {
    const double dx = a.x - b.x;
    const double dy = a.y - b.y;
    return dx * dx + dy * dy > jump_sq;
  };
  // Runs of consecutive close points, before the minimum-size filter (so that a small piece on either
  // side of a full circle's seam is joined before it is judged).
  std::vector<Segment> runs;
  for (const Point& p : points) {
    if (runs.empty() || far_apart(runs.back().points.back(), p)) runs.emplace_back();
    runs.back().points.push_back(p);
  }
  if (circular && runs.size() > 1 && !far_apart(runs.back().points.back(), runs.front().points.front())) {
    Segment& last = runs.back();
    last.points.insert(last.points.end(), runs.front().points.begin(), runs.front().points.end());
    runs.front() = std::move(last);
    runs.pop_back();
  }
  const auto dist = [](const Point& a, const Point& b) { return planar_norm(a.x - b.x, a.y - b.y); };
  // Across the seam of a full turn the beam indices do not say whether two points are adjacent, so the
  // seam's neighbours count as "nothing in front" (the default): one beam pair in a whole turn.
  const auto occlusion = [](const Point& outside, const Point& end) {
    const std::size_t beams = outside.beam > end.beam ? outside.beam - end.beam : end.beam - outside.beam;
    if (beams > kAdjacentBeams) return std::numeric_limits<double>::infinity();
    return planar_norm(outside.x, outside.y) - planar_norm(end.x, end.y);
  };
  const std::size_t n = runs.size();
  for (std::size_t i = 0; i < n; ++i) {
    const bool has_prev = i > 0 || (circular && n > 1);
    const bool has_next = i + 1 < n || (circular && n > 1);
    if (has_prev) {
      const Point& before = runs[(i + n - 1) % n].points.back();
      runs[i].gap_before = dist(before, runs[i].points.front());
      if (i > 0) runs[i].occlusion_before = occlusion(before, runs[i].points.front());
    }
    if (has_next) {
      const Point& after = runs[(i + 1) % n].points.front();
      runs[i].gap_after = dist(runs[i].points.back(), after);
      if (i + 1 < n) runs[i].occlusion_after = occlusion(after, runs[i].points.back());
    }
  }
  std::vector<Segment> segments;
  segments.reserve(runs.size());
  for (Segment& r : runs) {
    if (r.points.size() >= params.min_points) segments.push_back(std::move(r));
  }
  return segments;
}

bool scan_is_full_circle(const Scan& scan) {
  const double inc = std::fabs(scan.angle_increment);
  const double span = static_cast<double>(scan.ranges.size()) * inc;
  return inc > 0.0 && std::fabs(span - 2.0 * M_PI) <= 0.5 * inc;
}

std::vector<Segment> segment_scan(const Scan& scan, const SegmentationParams& params) {
  return jump_distance_segments(scan_to_points(scan), params, scan_is_full_circle(scan));
}

}  // namespace lidar_legs
