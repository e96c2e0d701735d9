#include "lidar_legs/features.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace lidar_legs {

const std::array<const char*, kFeatureCount> kFeatureNames = {
    "num_points",      "std_dev",         "mean_dev_from_median", "jump_before",
    "jump_after",      "width",           "linearity",            "line_residual",
    "circularity",     "circle_radius",   "boundary_length",      "boundary_regularity",
    "mean_curvature",  "mean_angular_difference",                 "distance",
    "nearest_segment", "nearest_similar_segment",                 "segments_nearby",
    "convexity",       "inscribed_angle_mean",                    "inscribed_angle_std",
    "occlusion_min",   "occlusion_max",                           "incidence",
    "points_per_expected",
};

namespace {

double median_of(std::vector<double>& v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (v.size() % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

double capped_jump(double gap) { return gap < 0.0 ? kJumpCap : std::min(gap, kJumpCap); }

double clamp_abs(double v, double cap) { return std::max(-cap, std::min(v, cap)); }

// Mean and standard deviation of the angle at each inner point between the first and the last point.
std::array<double, 2> inscribed_angles(const std::vector<Point>& pts) {
  const Point& a = pts.front();
  const Point& b = pts.back();
  double sum = 0.0, sum_sq = 0.0;
  std::size_t count = 0;
  for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
    const double ux = a.x - pts[i].x, uy = a.y - pts[i].y;
    const double vx = b.x - pts[i].x, vy = b.y - pts[i].y;
    if (planar_norm(ux, uy) < 1e-9 || planar_norm(vx, vy) < 1e-9) continue;  // no angle at an end point
    const double angle = std::fabs(std::atan2(ux * vy - uy * vx, ux * vx + uy * vy));
    sum += angle;
    sum_sq += angle * angle;
    ++count;
  }
  if (count == 0) return {M_PI, 0.0};  // a segment of repeated points: nothing bends
  const double mean = sum / static_cast<double>(count);
  return {mean, std::sqrt(std::max(0.0, sum_sq / static_cast<double>(count) - mean * mean))};
}

// Points a kExpectedWidth object facing the sensor at `range` gives, at the segment's beam spacing.
double expected_points(const std::vector<Point>& pts, double range) {
  const Point& a = pts.front();
  const Point& b = pts.back();
  const double beams = std::fabs(static_cast<double>(b.beam) - static_cast<double>(a.beam));
  const double angle = std::fabs(std::atan2(a.x * b.y - a.y * b.x, a.x * b.x + a.y * b.y));
  if (beams < 1.0 || angle < 1e-12 || range < 1e-9) return 1.0;  // no spacing to measure
  return kExpectedWidth / (range * angle / beams);
}

}  // namespace

SegmentGeometry segment_geometry(const Segment& segment) {
  SegmentGeometry g;
  const auto& pts = segment.points;
  if (pts.empty()) return g;
  const double n = static_cast<double>(pts.size());
  for (const Point& p : pts) {
    g.cx += p.x;
    g.cy += p.y;
  }
  g.cx /= n;
  g.cy /= n;
  for (const Point& p : pts) {
    const double dx = p.x - g.cx;
    const double dy = p.y - g.cy;
    g.sxx += dx * dx;
    g.sxy += dx * dy;
    g.syy += dy * dy;
  }
  g.sxx /= n;
  g.sxy /= n;
  g.syy /= n;
  std::vector<double> coord(pts.size());
  std::transform(pts.begin(), pts.end(), coord.begin(), [](const Point& p) { return p.x; });
  g.mx = median_of(coord);
  std::transform(pts.begin(), pts.end(), coord.begin(), [](const Point& p) { return p.y; });
  g.my = median_of(coord);
  return g;
}

namespace {

FeatureVector features_of(const Segment& segment, const SegmentGeometry& g) {
  const auto& pts = segment.points;
  const std::size_t count = pts.size();
  const double n = static_cast<double>(count);
  FeatureVector f{};

  f[kNumPoints] = static_cast<float>(n);
  const double scatter = (g.sxx + g.syy) * n;  // sum |p - mean|^2
  f[kStdDev] = static_cast<float>(std::sqrt(scatter / (n - 1.0)));
  double dev = 0.0;
  for (const Point& p : pts) dev += planar_norm(p.x - g.mx, p.y - g.my);
  f[kMeanDevFromMedian] = static_cast<float>(dev / n);
  f[kJumpBefore] = static_cast<float>(capped_jump(segment.gap_before));
  f[kJumpAfter] = static_cast<float>(capped_jump(segment.gap_after));
  f[kWidth] = static_cast<float>(planar_norm(pts.back().x - pts.front().x, pts.back().y - pts.front().y));

  // Line: eigenvalues of the 2x2 covariance.
  const double half_trace = 0.5 * (g.sxx + g.syy);
  const double root = std::sqrt(0.25 * (g.sxx - g.syy) * (g.sxx - g.syy) + g.sxy * g.sxy);
  const double l_max = half_trace + root;
  const double l_min = std::max(0.0, half_trace - root);
  f[kLinearity] = static_cast<float>(l_max > 0.0 ? 1.0 - l_min / l_max : 0.0);
  f[kLineResidual] = static_cast<float>(l_min * n);

  // Circle (Kasa): in coordinates centred on the centroid, u^2 + v^2 = 2 a u + 2 b v + c, whose normal
  // equations decouple because sum u = sum v = 0.
  double suu = 0.0, suv = 0.0, svv = 0.0, suz = 0.0, svz = 0.0, sz = 0.0;
  for (const Point& p : pts) {
    const double u = p.x - g.cx;
    const double v = p.y - g.cy;
    const double z = u * u + v * v;
    suu += u * u;
    suv += u * v;
    svv += v * v;
    suz += u * z;
    svz += v * z;
    sz += z;
  }
  const double det = suu * svv - suv * suv;
  double radius = kMaxRadius;
  double ccx = 0.0, ccy = 0.0;
  bool circle_ok = false;
  if (det > 1e-12 * (suu + svv) * (suu + svv)) {
    const double a = 0.5 * (svv * suz - suv * svz) / det;
    const double b = 0.5 * (suu * svz - suv * suz) / det;
    const double r = std::sqrt(sz / n + a * a + b * b);
    if (std::isfinite(r) && r < kMaxRadius) {
      radius = r;
      ccx = g.cx + a;
      ccy = g.cy + b;
      circle_ok = true;
    }
  }
  double circ = 0.0;
  if (circle_ok) {
    for (const Point& p : pts) {
      const double e = radius - planar_norm(p.x - ccx, p.y - ccy);
      circ += e * e;
    }
  } else {
    circ = l_min * n;  // a circle too large to fit: the line is the limit of the circle
  }
  f[kCircularity] = static_cast<float>(circ);
  f[kCircleRadius] = static_cast<float>(radius);

  // Boundary: consecutive distances, curvature, turning angles.
  const auto step = [&pts](std::size_t i) {  // distance from point i - 1 to point i
    return planar_norm(pts[i].x - pts[i - 1].x, pts[i].y - pts[i - 1].y);
  };
  double length = 0.0, length_sq = 0.0;
  for (std::size_t i = 1; i < count; ++i) {
    const double d = step(i);
    length += d;
    length_sq += d * d;
  }
  const double steps = static_cast<double>(count - 1);
  const double mean_step = length / steps;
  f[kBoundaryLength] = static_cast<float>(length);
  f[kBoundaryRegularity] = static_cast<float>(std::sqrt(std::max(0.0, length_sq / steps - mean_step * mean_step)));

  // +1 when the points go counter-clockwise around the sensor, -1 otherwise.
  const double direction = pts.front().x * pts.back().y - pts.front().y * pts.back().x >= 0.0 ? 1.0 : -1.0;
  double curvature = 0.0, turning = 0.0;
  std::size_t triples = 0;
  for (std::size_t i = 1; i + 1 < count; ++i) {
    const double ax = pts[i].x - pts[i - 1].x, ay = pts[i].y - pts[i - 1].y;
    const double bx = pts[i + 1].x - pts[i].x, by = pts[i + 1].y - pts[i].y;
    const double la = step(i), lb = step(i + 1);
    const double lc = planar_norm(pts[i + 1].x - pts[i - 1].x, pts[i + 1].y - pts[i - 1].y);
    if (la < 1e-9 || lb < 1e-9 || lc < 1e-9) continue;  // repeated points carry no shape
    const double cross = ax * by - ay * bx;
    curvature += 2.0 * std::fabs(cross) / (la * lb * lc);
    turning += -direction * std::atan2(cross, ax * bx + ay * by);
    ++triples;
  }
  if (triples > 0) {
    curvature /= static_cast<double>(triples);
    turning /= static_cast<double>(triples);
  }
  f[kMeanCurvature] = static_cast<float>(curvature);
  f[kMeanAngularDifference] = static_cast<float>(turning);
  const double range = planar_norm(g.cx, g.cy);
  f[kDistance] = static_cast<float>(range);

  f[kConvexity] =
      static_cast<float>(circle_ok ? clamp_abs(planar_norm(ccx, ccy) - range, kConvexityCap) : 0.0);
  const std::array<double, 2> inscribed = inscribed_angles(pts);
  f[kInscribedAngleMean] = static_cast<float>(inscribed[0]);
  f[kInscribedAngleStd] = static_cast<float>(inscribed[1]);
  const double occ_before = clamp_abs(segment.occlusion_before, kOcclusionCap);  // +inf: free space
  const double occ_after = clamp_abs(segment.occlusion_after, kOcclusionCap);
  f[kOcclusionMin] = static_cast<float>(std::min(occ_before, occ_after));
  f[kOcclusionMax] = static_cast<float>(std::max(occ_before, occ_after));
  // Main axis of the scatter matrix, against the ray to the centroid; a blob has no axis (0).
  const double axis = 0.5 * std::atan2(2.0 * g.sxy, g.sxx - g.syy);
  f[kIncidence] = static_cast<float>(root > 1e-12 * (g.sxx + g.syy) && range > 1e-9
                                         ? std::fabs(std::cos(axis - std::atan2(g.cy, g.cx)))
                                         : 0.0);
  f[kPointsPerExpected] = static_cast<float>(n / expected_points(pts, range));
  f[kNearestSegment] = static_cast<float>(kFarJump);
  f[kNearestSimilarSegment] = static_cast<float>(kFarJump);
  f[kSegmentsNearby] = 0.0f;
  return f;
}

}  // namespace

FeatureVector compute_features(const Segment& segment) {
  if (segment.points.size() < 3) {
    throw std::invalid_argument("features: a segment needs at least 3 points, this one has " +
                                std::to_string(segment.points.size()));
  }
  return features_of(segment, segment_geometry(segment));
}

std::vector<FeatureVector> compute_features(const std::vector<Segment>& segments) {
  std::vector<FeatureVector> out;
  out.reserve(segments.size());
  std::vector<std::array<double, 2>> centre;
  centre.reserve(segments.size());
  for (const Segment& s : segments) {
    if (s.points.size() < 3) out.push_back(compute_features(s));  // throws, naming the size
    const SegmentGeometry g = segment_geometry(s);
    out.push_back(features_of(s, g));
    centre.push_back({g.cx, g.cy});
  }
  // Each pair once (the distance and the width test are symmetric): half the hypot calls, which are
  // a good part of a cluttered scan's feature time.
  const std::size_t m = out.size();
  std::vector<double> nearest(m, kFarJump), similar(m, kFarJump);
  std::vector<int> nearby(m, 0);
  for (std::size_t i = 0; i < m; ++i) {
    for (std::size_t j = i + 1; j < m; ++j) {
      const double d = planar_norm(centre[i][0] - centre[j][0], centre[i][1] - centre[j][1]);
      nearest[i] = std::min(nearest[i], d);
      nearest[j] = std::min(nearest[j], d);
      if (std::fabs(out[i][kWidth] - out[j][kWidth]) < kSimilarWidth) {
        similar[i] = std::min(similar[i], d);
        similar[j] = std::min(similar[j], d);
      }
      if (d <= kNeighbourhood) ++nearby[i], ++nearby[j];
    }
  }
  for (std::size_t i = 0; i < m; ++i) {
    out[i][kNearestSegment] = static_cast<float>(nearest[i]);
    out[i][kNearestSimilarSegment] = static_cast<float>(similar[i]);
    out[i][kSegmentsNearby] = static_cast<float>(nearby[i]);
  }
  return out;
}

}  // namespace lidar_legs
