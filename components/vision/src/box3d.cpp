// The one translation unit that includes PCL (its templates compile slowly).
#include "vision/box3d.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <pcl/ModelCoefficients.h>
#include <pcl/console/print.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

namespace vision {
namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
constexpr int kWindow = 2;  // grid neighbours within this many cells (a hole of one sample does not split)

void validate(const DepthView& d, const Intrinsics& k, const BoxParams& p, double x0, double y0, double x1, double y1) {
  if ((d.u16 == nullptr) == (d.f32 == nullptr))
    throw std::invalid_argument("box3d: the depth image must be either uint16 or float32");
  if (d.width <= 0 || d.height <= 0) throw std::invalid_argument("box3d: the depth image is empty");
  if (d.u16 != nullptr && !(d.scale > 0.0 && std::isfinite(d.scale)))
    throw std::invalid_argument("box3d: depth scale must be a positive number (units per metre), got " + std::to_string(d.scale));
  if (!(k.fx > 0.0 && k.fy > 0.0 && std::isfinite(k.fx) && std::isfinite(k.fy) && std::isfinite(k.cx) && std::isfinite(k.cy)))
    throw std::invalid_argument("box3d: intrinsics must be finite with positive focal lengths");
  if (!(std::isfinite(x0) && std::isfinite(y0) && std::isfinite(x1) && std::isfinite(y1)))
    throw std::invalid_argument("box3d: the 2D box has a non-finite coordinate");
  // the shrink margins are fractions of the size, so the size itself must be a finite number
  if (!(std::isfinite(x1 - x0) && std::isfinite(y1 - y0)))
    throw std::invalid_argument("box3d: the 2D box is too large to measure");
  if (!(p.min_depth >= 0.0 && p.max_depth > p.min_depth))
    throw std::invalid_argument("box3d: need 0 <= min_depth < max_depth");
  if (!(p.shrink >= 0.0 && p.shrink < 0.5)) throw std::invalid_argument("box3d: shrink must lie in [0, 0.5)");
  if (p.max_samples < 0 || p.outlier_min_neighbours < 0 || p.min_cluster_points < 1 || p.floor_iterations < 1)
    throw std::invalid_argument("box3d: max_samples, outlier_min_neighbours >= 0, min_cluster_points, floor_iterations >= 1 required");
  if (!(p.cluster_tolerance > 0.0)) throw std::invalid_argument("box3d: cluster_tolerance must be positive");
  if (!(p.noise_factor >= 0.0)) throw std::invalid_argument("box3d: noise_factor must be >= 0");
  if (p.clustering != "organized" && p.clustering != "kdtree")
    throw std::invalid_argument("box3d: clustering '" + p.clustering + "' is neither 'organized' nor 'kdtree'");
  if (!(p.merge_distance >= 0.0)) throw std::invalid_argument("box3d: merge_distance must be >= 0");
  if (!(p.centre_weight >= 0.0 && p.centre_weight <= 1.0)) throw std::invalid_argument("box3d: centre_weight must lie in [0, 1]");
  if (!(p.depth_noise_a >= 0.0 && p.depth_noise_b >= 0.0)) throw std::invalid_argument("box3d: depth noise must be >= 0");
  if (!(p.floor_min_fraction >= 0.0 && p.floor_min_fraction <= 1.0 && p.floor_max_below >= 0.0 && p.floor_distance > 0.0 && p.floor_min_depth_span >= 0.0 && p.floor_max_gap > 0.0 &&
        p.floor_max_tilt >= 0.0 && p.floor_search_fraction > 0.0 && p.floor_search_fraction <= 1.0))
    throw std::invalid_argument("box3d: floor_min_fraction in [0, 1], floor_search_fraction in (0, 1], floor_max_below >= 0, floor_distance > 0 required");
  if (!(p.prior_depth >= 0.0 && std::isfinite(p.prior_depth)))
    throw std::invalid_argument("box3d: prior_depth must be a finite number >= 0 (metres; 0: no completion)");
  if (std::isnan(p.prior_depth_error))
    throw std::invalid_argument("box3d: prior_depth_error is NaN (negative: the whole prior counts)");
  if (!(p.visible_quantile > 0.0 && p.visible_quantile < 0.5))
    throw std::invalid_argument("box3d: visible_quantile must lie in (0, 0.5)");
  const double up = std::hypot(p.up[0], p.up[1], p.up[2]);
  if (!(up > 1e-9 && std::isfinite(up))) throw std::invalid_argument("box3d: `up` must be a finite non-zero vector");
}

double depth_at(const DepthView& d, int u, int v) {
  const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(d.width) + static_cast<std::size_t>(u);
  if (d.u16 != nullptr) return d.u16[i] == 0 ? std::numeric_limits<double>::quiet_NaN() : d.u16[i] / d.scale;
  return static_cast<double>(d.f32[i]);
}

bool valid(const pcl::PointXYZ& p) { return std::isfinite(p.x); }

// The depth sensor's noise (one standard deviation, metres) at range z: a + b z^2.
double depth_noise(const BoxParams& p, double z) { return p.depth_noise_a + p.depth_noise_b * z * z; }

// Two points at range z belong to one cluster within this distance: the configured tolerance, widened to
// 2.5 pixel steps at that range (neighbouring pixels of one surface are that far apart) and by the noise.
double cluster_tolerance(const BoxParams& p, double step_over_f, double z) {
  return std::max(p.cluster_tolerance, 2.5 * step_over_f * z) + p.noise_factor * depth_noise(p, z);
}

void invalidate(pcl::PointXYZ& p) { p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN(); }

// Removes the floor (see box3d.hpp, step 2) from `cloud`; `live` lists its valid points and is updated.
void remove_floor(Cloud& cloud, std::vector<int>& live, const BoxParams& p, double noise) {
  if (p.floor_min_fraction <= 0.0 || live.size() < 30) return;
  const double un = std::hypot(p.up[0], p.up[1], p.up[2]);
  const Eigen::Vector3f up(static_cast<float>(p.up[0] / un), static_cast<float>(p.up[1] / un), static_cast<float>(p.up[2] / un));
  // The floor lies under everything else: RANSAC looks among the lowest points only, where the floor is
  // a large share even when it is a small share of the box.
  std::vector<std::pair<float, int>> heights;
  heights.reserve(live.size());
  for (int i : live) heights.emplace_back(up.dot(cloud[static_cast<std::size_t>(i)].getVector3fMap()), i);
  const auto low = static_cast<std::size_t>(std::max(30.0, p.floor_search_fraction * static_cast<double>(live.size())));
  if (low < heights.size()) {
    std::nth_element(heights.begin(), heights.begin() + static_cast<long>(low), heights.end());
    heights.resize(low);
  }
  auto indices = std::make_shared<pcl::Indices>();
  for (const auto& h : heights) indices->push_back(h.second);
  auto shared = Cloud::ConstPtr(&cloud, [](const Cloud*) {});  // PCL wants a shared pointer; the cloud is ours
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setOptimizeCoefficients(false);
  seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setAxis(up);
  seg.setEpsAngle(p.floor_max_tilt);
  const double dist = p.floor_distance + noise;
  seg.setDistanceThreshold(dist);
  seg.setMaxIterations(p.floor_iterations);
  seg.setInputCloud(shared);
  seg.setIndices(indices);
  pcl::PointIndices sample_inliers;
  pcl::ModelCoefficients plane;
  seg.segment(sample_inliers, plane);
  if (plane.values.size() != 4) return;
  Eigen::Vector3f n(plane.values[0], plane.values[1], plane.values[2]);
  float d = plane.values[3];
  if (n.dot(up) < 0.f) {
    n = -n;
    d = -d;
  }
  std::size_t below = 0;
  std::vector<float> on_ranges;  // forward distance of the points on the plane
  for (int i : live) {
    const auto& q = cloud[static_cast<std::size_t>(i)];
    const float s = n.dot(q.getVector3fMap()) + d;
    if (s < -dist)
      ++below;
    else if (s < dist)
      on_ranges.push_back(q.x);
  }
  const std::size_t on = on_ranges.size();
  const std::size_t others = live.size() - on;
  if (static_cast<double>(on) < p.floor_min_fraction * static_cast<double>(live.size()) || others == 0 ||
      static_cast<double>(below) > p.floor_max_below * static_cast<double>(others))
    return;
  // A floor recedes from the camera without a break; the bottom rows of upright faces (a box's front and the
  // wall behind it) fit a level plane as well, but at one range each.
  std::sort(on_ranges.begin(), on_ranges.end());
  const std::size_t first = on / 20, last = on - 1 - on / 20;
  if (on_ranges[last] - on_ranges[first] < p.floor_min_depth_span) return;
  for (std::size_t i = first; i < last; ++i)
    if (on_ranges[i + 1] - on_ranges[i] > p.floor_max_gap) return;
  std::vector<int> kept;
  kept.reserve(live.size());
  for (int i : live) {
    auto& q = cloud[static_cast<std::size_t>(i)];
    if (n.dot(q.getVector3fMap()) + d < dist)
      invalidate(q);
    else
      kept.push_back(i);
  }
  live.swap(kept);
}

// Organised Euclidean clustering (step 3 and 4 of box3d.hpp): label per point, -1 for none/outlier.
std::vector<std::vector<int>> organized_clusters(const Cloud& cloud, const BoxParams& p, double step_over_f) {
  const int cols = static_cast<int>(cloud.width), rows = static_cast<int>(cloud.height);
  const auto tol2 = [&](const pcl::PointXYZ& a, const pcl::PointXYZ& b) {
    const double z = std::min(a.x, b.x);
    const double t = cluster_tolerance(p, step_over_f, z);
    return t * t;
  };
  const auto near = [&](int i, int j) {
    const auto& a = cloud[static_cast<std::size_t>(i)];
    const auto& b = cloud[static_cast<std::size_t>(j)];
    return valid(b) && static_cast<double>((a.getVector3fMap() - b.getVector3fMap()).squaredNorm()) < tol2(a, b);
  };
  std::vector<char> keep(cloud.size(), 0);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const int i = r * cols + c;
      if (!valid(cloud[static_cast<std::size_t>(i)])) continue;
      int n = 0;
      for (int dr = -kWindow; dr <= kWindow && n < p.outlier_min_neighbours; ++dr)
        for (int dc = -kWindow; dc <= kWindow; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if ((dr || dc) && rr >= 0 && rr < rows && cc >= 0 && cc < cols && near(i, rr * cols + cc)) ++n;
        }
      keep[static_cast<std::size_t>(i)] = n >= p.outlier_min_neighbours;
    }
  std::vector<int> label(cloud.size(), -1);
  std::vector<std::vector<int>> clusters;
  std::vector<int> stack;
  for (int seed = 0; seed < static_cast<int>(cloud.size()); ++seed) {
    if (!keep[static_cast<std::size_t>(seed)] || label[static_cast<std::size_t>(seed)] >= 0) continue;
    const int id = static_cast<int>(clusters.size());
    clusters.emplace_back();
    stack.assign(1, seed);
    label[static_cast<std::size_t>(seed)] = id;
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      clusters.back().push_back(i);
      const int r = i / cols, c = i % cols;
      for (int dr = -kWindow; dr <= kWindow; ++dr)
        for (int dc = -kWindow; dc <= kWindow; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if (rr < 0 || rr >= rows || cc < 0 || cc >= cols) continue;
          const int j = rr * cols + cc;
          if (keep[static_cast<std::size_t>(j)] && label[static_cast<std::size_t>(j)] < 0 && near(i, j)) {
            label[static_cast<std::size_t>(j)] = id;
            stack.push_back(j);
          }
        }
    }
    if (static_cast<int>(clusters.back().size()) < p.min_cluster_points) clusters.pop_back();
  }
  return clusters;
}

// PCL's EuclideanClusterExtraction over a kd-tree of the valid points.
std::vector<std::vector<int>> kdtree_clusters(const Cloud& cloud, const std::vector<int>& live, const BoxParams& p,
                                              double step_over_f, double median) {
  auto shared = Cloud::ConstPtr(&cloud, [](const Cloud*) {});
  auto indices = std::make_shared<pcl::Indices>(live.begin(), live.end());
  auto tree = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>();
  tree->setInputCloud(shared, indices);
  pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
  ec.setClusterTolerance(cluster_tolerance(p, step_over_f, median));
  ec.setMinClusterSize(p.min_cluster_points);
  ec.setMaxClusterSize(std::numeric_limits<int>::max());
  ec.setSearchMethod(tree);
  ec.setInputCloud(shared);
  ec.setIndices(indices);
  std::vector<pcl::PointIndices> found;
  ec.extract(found);
  std::vector<std::vector<int>> clusters;
  for (const auto& c : found) clusters.emplace_back(c.indices.begin(), c.indices.end());
  return clusters;
}

// z with P(N(0, 1) > z) = q, for q in (0, 0.5): bisection on erfc (no inverse in the standard library).
double normal_upper_quantile(double q) {
  double lo = 0.0, hi = 10.0;
  for (int i = 0; i < 80; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(mid / std::sqrt(2.0)) > q ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// Step 8 of box3d.hpp: completes `box` (the visible points' box) along the viewing ray with the depth prior.
// `known_extent` gets, per axis, the part of the completed extent the prior fixes (see prior_depth_error).
void complete_along_ray(Box3D& box, std::array<double, 3>& known_extent, const Cloud& cloud,
                        const std::vector<int>& chosen, const BoxParams& p, double noise) {
  if (chosen.size() < 4) return;
  // the viewing ray through the middle of the points' image footprint (their pixel box): the silhouette of
  // a round body is symmetric about the ray through its axis, where the metric box's centre is not (its
  // lateral middle lies at the near surface's range, at a wider angle)
  double ay0 = std::numeric_limits<double>::max(), ay1 = -ay0, az0 = ay0, az1 = -ay0;
  for (int i : chosen) {
    const auto& q = cloud[static_cast<std::size_t>(i)];
    const double ay = q.y / q.x, az = q.z / q.x;
    ay0 = std::min(ay0, ay);
    ay1 = std::max(ay1, ay);
    az0 = std::min(az0, az);
    az1 = std::max(az1, az);
  }
  const Eigen::Vector3d ray = Eigen::Vector3d(1.0, 0.5 * (ay0 + ay1), 0.5 * (az0 + az1)).normalized();
  if (!ray.allFinite()) return;
  // ... taken horizontally (perpendicular to `up`): objects stand upright, what the camera misses lies
  // behind them, and an upright body's height must not count as depth along a ray that looks down at it
  const Eigen::Vector3d up = Eigen::Vector3d(p.up[0], p.up[1], p.up[2]).normalized();
  Eigen::Vector3d r = ray - ray.dot(up) * up;
  if (r.norm() < 0.2) return;  // looking (nearly) straight down: no horizontal viewing direction
  r.normalize();
  // the points' ranges along the ray
  const std::size_t n = chosen.size();
  std::vector<double> res(n);
  for (std::size_t k = 0; k < n; ++k)
    res[k] = cloud[static_cast<std::size_t>(chosen[k])].getVector3fMap().cast<double>().dot(r);
  const auto quantile = [&](double f) {
    const auto at = static_cast<std::size_t>(std::lround(f * static_cast<double>(n - 1)));
    std::nth_element(res.begin(), res.begin() + static_cast<long>(at), res.end());
    return res[at];
  };
  const double lo = quantile(p.visible_quantile), hi = quantile(1.0 - p.visible_quantile);
  const double span = hi - lo;
  const double noise_span = 2.0 * normal_upper_quantile(p.visible_quantile) * noise;
  const double visible = std::sqrt(std::max(0.0, span * span - noise_span * noise_span));
  box.visible_depth = visible;
  if (visible >= p.prior_depth) return;
  // the near surface on the ray, noise-free: the ranges' middle minus half the visible extent
  const double front = 0.5 * (lo + hi) - 0.5 * visible;
  const double missing = p.prior_depth - visible;
  // on the (horizontal) ray, at the visible box's height
  const Eigen::Vector3d c(box.center[0], box.center[1], box.center[2]);
  const Eigen::Vector3d centre = r * (front + 0.5 * p.prior_depth) + c.dot(up) * up;
  for (std::size_t a = 0; a < 3; ++a) {
    box.center[a] = centre[static_cast<long>(a)];
    box.extent[a] += missing * std::abs(r[static_cast<long>(a)]);
  }
  box.completed_depth = missing;
  // the part of the completed extent that the prior fixes, and that the error therefore leaves out
  const double known = p.prior_depth_error >= 0.0 ? std::max(0.0, p.prior_depth - p.prior_depth_error) : 0.0;
  for (std::size_t a = 0; a < 3; ++a) known_extent[a] = known * std::abs(r[static_cast<long>(a)]);
}

}  // namespace

std::optional<Box3D> extract_box(const DepthView& depth, const Intrinsics& intr, double x_min, double y_min,
                                 double x_max, double y_max, const BoxParams& p) {
  validate(depth, intr, p, x_min, y_min, x_max, y_max);
  // PCL prints to stderr when RANSAC finds no plane; for us that only means "no floor here"
  static const bool quiet = [] {
    pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
    return true;
  }();
  (void)quiet;
  const double sw = (x_max - x_min) * p.shrink;
  const double sh = (y_max - y_min) * p.shrink;
  // clamped to the image before the conversion: a box far outside it must not overflow an int
  const double width = depth.width, height = depth.height;
  const int u0 = static_cast<int>(std::clamp(std::floor(x_min + sw), 0.0, width));
  const int v0 = static_cast<int>(std::clamp(std::floor(y_min + sh), 0.0, height));
  const int u1 = static_cast<int>(std::clamp(std::ceil(x_max - sw), 0.0, width));
  const int v1 = static_cast<int>(std::clamp(std::ceil(y_max - sh), 0.0, height));
  if (u1 <= u0 || v1 <= v0) return std::nullopt;

  // 1. sample on a grid into an organised cloud
  int stride = 1;
  if (p.max_samples > 0) {
    while (static_cast<long>((u1 - u0 + stride - 1) / stride) * ((v1 - v0 + stride - 1) / stride) > p.max_samples) ++stride;
  }
  const int cols = (u1 - u0 + stride - 1) / stride, rows = (v1 - v0 + stride - 1) / stride;
  Cloud cloud(static_cast<std::uint32_t>(cols), static_cast<std::uint32_t>(rows));
  cloud.is_dense = false;
  std::vector<int> live;
  std::vector<float> ranges;
  for (int r = 0; r < rows; ++r) {
    const int v = v0 + r * stride;
    for (int c = 0; c < cols; ++c) {
      const int u = u0 + c * stride;
      auto& pt = cloud[static_cast<std::size_t>(r * cols + c)];
      const double z = depth_at(depth, u, v);
      if (!(z >= p.min_depth && z <= p.max_depth)) {  // also NaN
        invalidate(pt);
        continue;
      }
      pt.x = static_cast<float>(z);
      pt.y = static_cast<float>(-(u - intr.cx) * z / intr.fx);
      pt.z = static_cast<float>(-(v - intr.cy) * z / intr.fy);
      live.push_back(r * cols + c);
      ranges.push_back(pt.x);
    }
  }
  if (static_cast<int>(live.size()) < p.min_cluster_points) return std::nullopt;
  std::nth_element(ranges.begin(), ranges.begin() + static_cast<long>(ranges.size() / 2), ranges.end());
  const double median = ranges[ranges.size() / 2];

  // 2. floor
  remove_floor(cloud, live, p, depth_noise(p, median));
  if (static_cast<int>(live.size()) < p.min_cluster_points) return std::nullopt;

  // 3-4. outliers and clusters
  const double step_over_f = stride / std::min(intr.fx, intr.fy);
  const auto clusters = p.clustering == "kdtree" ? kdtree_clusters(cloud, live, p, step_over_f, median)
                                                 : organized_clusters(cloud, p, step_over_f);
  if (clusters.empty()) return std::nullopt;

  // 5. the dominant cluster
  const double uc = 0.5 * (x_min + x_max);
  const double half_w = std::max(0.5, 0.5 * (x_max - x_min));
  const std::vector<int>* best = nullptr;
  double best_score = -1.0;
  for (const auto& cl : clusters) {
    double score = 0.0;
    for (int i : cl) {
      const int u = u0 + (i % cols) * stride;
      score += 1.0 - p.centre_weight * std::min(1.0, std::abs(u - uc) / half_w);
    }
    if (score > best_score) {
      best_score = score;
      best = &cl;
    }
  }

  // 6. parts of the same object that holes in the depth split off (a chair's seat, back and base): clusters
  // nearer than merge_distance to the chosen ones join them
  std::vector<int> chosen(*best);
  struct Aabb {
    Eigen::Array3f lo, hi;
  };
  const auto aabb_of = [&](const std::vector<int>& cl) {
    Aabb b{Eigen::Array3f::Constant(std::numeric_limits<float>::max()), Eigen::Array3f::Constant(-std::numeric_limits<float>::max())};
    for (int i : cl) {
      const Eigen::Array3f q = cloud[static_cast<std::size_t>(i)].getArray3fMap();
      b.lo = b.lo.min(q);
      b.hi = b.hi.max(q);
    }
    return b;
  };
  if (p.merge_distance > 0.0) {
    const auto m = static_cast<float>(p.merge_distance);
    std::vector<char> used(clusters.size(), 0);
    used[static_cast<std::size_t>(best - clusters.data())] = 1;
    std::vector<Aabb> boxes;
    for (const auto& cl : clusters) boxes.push_back(aabb_of(cl));
    for (bool grown = true; grown;) {
      grown = false;
      const Aabb sel = aabb_of(chosen);
      for (std::size_t k = 0; k < clusters.size(); ++k) {
        if (used[k]) continue;
        const Eigen::Array3f gap = (boxes[k].lo - sel.hi).max(sel.lo - boxes[k].hi).max(0.f);
        if (gap.matrix().norm() >= m) continue;
        bool close = false;
        for (std::size_t a = 0; a < clusters[k].size() && !close; ++a) {
          const Eigen::Vector3f q = cloud[static_cast<std::size_t>(clusters[k][a])].getVector3fMap();
          for (int i : chosen)
            if ((cloud[static_cast<std::size_t>(i)].getVector3fMap() - q).squaredNorm() < m * m) {
              close = true;
              break;
            }
        }
        if (close) {
          used[k] = 1;
          chosen.insert(chosen.end(), clusters[k].begin(), clusters[k].end());
          grown = true;
        }
      }
    }
  }

  // 7. its box
  const Aabb bb = aabb_of(chosen);
  std::array<double, 3> lo{bb.lo[0], bb.lo[1], bb.lo[2]};
  std::array<double, 3> hi{bb.hi[0], bb.hi[1], bb.hi[2]};
  Box3D box;
  for (std::size_t a = 0; a < 3; ++a) {
    box.center[a] = 0.5 * (lo[a] + hi[a]);
    box.extent[a] = hi[a] - lo[a];
  }
  box.measured_extent = box.extent;
  // 8. completion along the viewing ray with the type's depth prior
  std::array<double, 3> known{};
  if (p.prior_depth > 0.0) complete_along_ray(box, known, cloud, chosen, p, depth_noise(p, box.center[0]));
  const double noise = depth_noise(p, box.center[0]);
  for (std::size_t a = 0; a < 3; ++a) box.error[a] = 0.5 * std::max(0.0, box.extent[a] - known[a]) + noise;
  box.median_depth = median;
  box.points = static_cast<int>(chosen.size());
  return box;
}

}  // namespace vision
