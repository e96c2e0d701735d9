#include "lidar_legs/segmentation.hpp"

#include <cmath>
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
                                            const SegmentationParams& params) {
  if (!(params.jump_distance > 0.0)) {
    throw std::invalid_argument("segmentation: jump_distance must be > 0");
  }
  std::vector<Segment> segments;
  Segment current;
  const auto close_current = [&]() {
    if (current.points.size() >= params.min_points) segments.push_back(std::move(current));
    current = Segment{};
  };
  const double jump_sq = params.jump_distance * params.jump_distance;
  for (const Point& p : points) {
    if (!current.points.empty()) {
      const Point& last = current.points.back();
      const double dx = p.x - last.x;
      const double dy = p.y - last.y;
      if (dx * dx + dy * dy > jump_sq) close_current();
    }
    current.points.push_back(p);
  }
  close_current();
  return segments;
}

}  // namespace lidar_legs
