// A synthetic depth image: a box at a known pose in front of a wall, seen by a 640x480 camera, ray cast.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "vision/box3d.hpp"

using namespace vision;

namespace {

constexpr int kW = 640;
constexpr int kH = 480;
const Intrinsics kK{525.0, 525.0, 319.5, 239.5};

struct Scene {
  std::array<double, 3> lo;  // the box's corners, camera frame (REP-103), metres
  std::array<double, 3> hi;
  double wall = 3.0;         // a wall facing the camera at this range
  double floor = -10.0;      // a level floor at this height (z), metres
};

// Ray through pixel (u, v) with direction (1, -(u-cx)/fx, -(v-cy)/fy): the depth (x) where it enters the box.
double cast(const Scene& s, int u, int v) {
  const std::array<double, 3> d{1.0, -(u - kK.cx) / kK.fx, -(v - kK.cy) / kK.fy};
  double t0 = 0.0, t1 = std::numeric_limits<double>::max();
  for (std::size_t a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12) {
      if (0.0 < s.lo[a] || 0.0 > s.hi[a]) return s.wall;
      continue;
    }
    double ta = s.lo[a] / d[a], tb = s.hi[a] / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  const double background = d[2] < 0.0 ? std::min(s.wall, s.floor / d[2]) : s.wall;
  return t0 <= t1 && t0 < background ? t0 : background;
}

std::vector<std::uint16_t> render(const Scene& s, double hole_fraction, unsigned seed) {
  std::vector<std::uint16_t> img(static_cast<std::size_t>(kW * kH));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const double z = cast(s, u, v);
      img[static_cast<std::size_t>(v * kW + u)] = uni(rng) < hole_fraction ? 0 : static_cast<std::uint16_t>(std::lround(z * 1000.0));
    }
  return img;
}

// The pixel box of the box's front face, grown by `margin` of its size on each side (a loose detector box).
std::array<double, 4> pixel_box(const Scene& s, double margin) {
  const double x = s.lo[0];
  const double u0 = kK.cx - s.hi[1] * kK.fx / x, u1 = kK.cx - s.lo[1] * kK.fx / x;
  const double v0 = kK.cy - s.hi[2] * kK.fy / x, v1 = kK.cy - s.lo[2] * kK.fy / x;
  const double mu = (u1 - u0) * margin, mv = (v1 - v0) * margin;
  return {u0 - mu, v0 - mv, u1 + mu, v1 + mv};
}

DepthView view(const std::vector<std::uint16_t>& img) {
  DepthView d;
  d.u16 = img.data();
  d.width = kW;
  d.height = kH;
  d.scale = 1000.0;
  return d;
}

}  // namespace

TEST(Box3D, RecoversABoxInFrontOfAWallWithHoles) {
  // 0.5 m wide (y), 0.6 m tall (z), front face at 1.8 m, a little left of and below the optical axis
  const Scene s{{1.8, -0.15, -0.5}, {2.2, 0.35, 0.1}, 3.0, -10.0};
  auto img = render(s, 0.2, 7);
  // and a big hole: a 30x30 pixel patch with no depth in the middle of the face
  for (int v = 250; v < 280; ++v)
    for (int u = 260; u < 290; ++u) img[static_cast<std::size_t>(v * kW + u)] = 0;
  const auto b = pixel_box(s, 0.15);
  BoxParams p;
  p.shrink = 0.0;
  const auto box = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(box.has_value());
  // The front face is what the camera sees: its lateral and vertical extent and its range within 2 cm.
  EXPECT_NEAR(box->center[1], 0.5 * (s.lo[1] + s.hi[1]), 0.02);
  EXPECT_NEAR(box->center[2], 0.5 * (s.lo[2] + s.hi[2]), 0.02);
  EXPECT_NEAR(box->extent[1], s.hi[1] - s.lo[1], 0.02);
  EXPECT_NEAR(box->extent[2], s.hi[2] - s.lo[2], 0.02);
  EXPECT_NEAR(box->center[0] - 0.5 * box->extent[0], s.lo[0], 0.02);
  // not the wall behind it: the visible sides reach at most the back face
  EXPECT_LE(box->center[0] + 0.5 * box->extent[0], s.hi[0] + 0.02);
  // error = half extent + depth noise at range
  const double noise = p.depth_noise_a + p.depth_noise_b * box->center[0] * box->center[0];
  EXPECT_NEAR(box->error[1], 0.5 * box->extent[1] + noise, 1e-9);
  EXPECT_GT(box->points, 100);
}

TEST(Box3D, RemovesTheFloorItStandsOn) {
  // the box stands on a floor 0.5 m below the camera, which the 2D box (grown downwards) sees receding to the wall
  const Scene s{{1.8, -0.15, -0.5}, {2.2, 0.35, 0.1}, 4.0, -0.5};
  const auto img = render(s, 0.1, 11);
  auto b = pixel_box(s, 0.1);
  b[3] = kH;  // down to the image's bottom: floor in front of the box
  BoxParams p;
  p.shrink = 0.0;
  const auto box = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(box.has_value());
  EXPECT_NEAR(box->center[1], 0.5 * (s.lo[1] + s.hi[1]), 0.02);
  EXPECT_NEAR(box->extent[1], s.hi[1] - s.lo[1], 0.02);
  EXPECT_NEAR(box->center[2] + 0.5 * box->extent[2], s.hi[2], 0.02);  // the top
  // the bottom: points within the floor's inlier distance of the floor are floor
  const double floor_band = p.floor_distance + p.depth_noise_a + p.depth_noise_b * 4.0 * 4.0;
  EXPECT_NEAR(box->center[2] - 0.5 * box->extent[2], s.lo[2], floor_band + 0.01);
  EXPECT_NEAR(box->center[0] - 0.5 * box->extent[0], s.lo[0], 0.02);
  // without floor removal the floor (touching the box) joins it: the box reaches far beyond its 0.4 m depth
  p.floor_min_fraction = 0.0;
  const auto merged = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(merged.has_value());
  EXPECT_GT(merged->extent[0], s.hi[0] - s.lo[0] + 0.2);
}

TEST(Box3D, FloatDepthInMetresGivesTheSameBox) {
  const Scene s{{2.0, -0.3, -0.3}, {2.3, 0.3, 0.3}, 3.5, -10.0};
  const auto img = render(s, 0.0, 1);
  std::vector<float> metres(img.size());
  std::transform(img.begin(), img.end(), metres.begin(), [](std::uint16_t d) { return d / 1000.f; });
  DepthView f;
  f.f32 = metres.data();
  f.width = kW;
  f.height = kH;
  const auto b = pixel_box(s, 0.1);
  const auto a = extract_box(view(img), kK, b[0], b[1], b[2], b[3], BoxParams{});
  const auto c = extract_box(f, kK, b[0], b[1], b[2], b[3], BoxParams{});
  ASSERT_TRUE(a && c);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(a->center[i], c->center[i], 1e-4);
  EXPECT_NEAR(a->center[1], 0.0, 0.02);
}

TEST(Box3D, NoObjectWithoutDepthOrOutsideTheImage) {
  const Scene s{{1.8, -0.15, -0.5}, {2.2, 0.35, 0.1}, 3.0, -10.0};
  const auto img = render(s, 0.0, 3);
  const BoxParams p;
  // empty and inverted boxes
  EXPECT_FALSE(extract_box(view(img), kK, 100, 100, 100, 200, p));
  EXPECT_FALSE(extract_box(view(img), kK, 200, 200, 100, 100, p));
  // entirely outside the image, on every side
  EXPECT_FALSE(extract_box(view(img), kK, -300, 10, -10, 100, p));
  EXPECT_FALSE(extract_box(view(img), kK, 700, 10, 900, 100, p));
  EXPECT_FALSE(extract_box(view(img), kK, 10, 500, 100, 900, p));
  // all-invalid depth
  const std::vector<std::uint16_t> none(img.size(), 0);
  EXPECT_FALSE(extract_box(view(none), kK, 100, 100, 300, 300, p));
  // depth beyond max_depth is invalid too
  const std::vector<std::uint16_t> far(img.size(), 20000);
  EXPECT_FALSE(extract_box(view(far), kK, 100, 100, 300, 300, p));
  // NaN depth in a float image
  const std::vector<float> nan(img.size(), std::numeric_limits<float>::quiet_NaN());
  DepthView f;
  f.f32 = nan.data();
  f.width = kW;
  f.height = kH;
  EXPECT_FALSE(extract_box(f, kK, 100, 100, 300, 300, p));
  // a box half outside the image is clipped, and still finds what is inside
  EXPECT_TRUE(extract_box(view(img), kK, -200, -200, 400, 400, p));
  // so is one whose corners lie far beyond any int (a detector's garbage must not overflow the pixel grid)
  EXPECT_TRUE(extract_box(view(img), kK, -1e20, -1e20, 1e20, 1e20, p));
  EXPECT_FALSE(extract_box(view(img), kK, 1e20, 1e20, 3e20, 3e20, p));
}

TEST(Box3D, RejectsUnusableInput) {
  const std::vector<std::uint16_t> img(static_cast<std::size_t>(kW * kH), 1000);
  const BoxParams p;
  EXPECT_THROW(extract_box(view(img), kK, std::nan(""), 0, 10, 10, p), std::invalid_argument);
  // finite corners whose distance is not: the shrink margins could not be computed
  EXPECT_THROW(extract_box(view(img), kK, -1e308, 0, 1e308, 10, p), std::invalid_argument);
  EXPECT_THROW(extract_box(view(img), Intrinsics{0, 525, 319.5, 239.5}, 0, 0, 10, 10, p), std::invalid_argument);
  DepthView bad = view(img);
  bad.scale = 0;
  EXPECT_THROW(extract_box(bad, kK, 0, 0, 10, 10, p), std::invalid_argument);
  DepthView null;
  null.width = kW;
  null.height = kH;
  EXPECT_THROW(extract_box(null, kK, 0, 0, 10, 10, p), std::invalid_argument);
  BoxParams q;
  q.shrink = 0.6;
  EXPECT_THROW(extract_box(view(img), kK, 0, 0, 10, 10, q), std::invalid_argument);
}

TEST(Frames, ExtrinsicsAndRobotPose) {
  Box3D box;
  box.center = {2.0, 0.0, 0.0};
  box.error = {0.1, 0.3, 0.2};
  // camera 0.2 m ahead of the base, 1.0 m up, looking forward; robot at (1, 2) facing +y
  const Pose6 ext{0.2, 0.0, 1.0, 0.0, 0.0, 0.0};
  const WorldBox w = to_world(box, ext, 1.0, 2.0, M_PI / 2);
  EXPECT_NEAR(w.center[0], 1.0, 1e-9);
  EXPECT_NEAR(w.center[1], 4.2, 1e-9);
  EXPECT_NEAR(w.center[2], 1.0, 1e-9);
  // rotated by 90 degrees: x and y errors swap
  EXPECT_NEAR(w.error[0], 0.3, 1e-9);
  EXPECT_NEAR(w.error[1], 0.1, 1e-9);
  EXPECT_NEAR(w.error[2], 0.2, 1e-9);
  EXPECT_NEAR(w.yaw, M_PI / 2, 1e-9);
  // a camera yawed left by 90 degrees on a robot at the origin facing +x sees the object on +y
  const WorldBox l = to_world(box, Pose6{0, 0, 0, M_PI / 2, 0, 0}, 0, 0, 0);
  EXPECT_NEAR(l.center[1], 2.0, 1e-9);
}

// --- step 8: completion along the viewing ray with a depth prior ---------------------------------------

namespace {

// An upright cylinder (a person's torso): axis at (x, y), radius r, from z0 to z1, in front of a wall, with
// Gaussian depth noise of a + b z^2 metres (1 sigma), depth in millimetres.
std::vector<std::uint16_t> render_cylinder(double x, double y, double r, double z0, double z1, double wall,
                                           double a, double b, unsigned seed) {
  std::vector<std::uint16_t> img(static_cast<std::size_t>(kW * kH));
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const double dy = -(u - kK.cx) / kK.fx, dz = -(v - kK.cy) / kK.fy;
      // (t - x)^2 + (t dy - y)^2 = r^2 for the depth t along the ray (1, dy, dz)
      const double qa = 1.0 + dy * dy, qb = -2.0 * (x + dy * y), qc = x * x + y * y - r * r;
      const double disc = qb * qb - 4.0 * qa * qc;
      double z = wall;
      if (disc >= 0.0) {
        const double t = (-qb - std::sqrt(disc)) / (2.0 * qa);
        if (t * dz >= z0 && t * dz <= z1 && t < wall) z = t;
      }
      z += gauss(rng) * (a + b * z * z);
      img[static_cast<std::size_t>(v * kW + u)] = static_cast<std::uint16_t>(std::lround(z * 1000.0));
    }
  return img;
}

// The cylinder's pixel box (its silhouette at the axis' range, which is a little loose).
std::array<double, 4> cylinder_box(double x, double y, double r, double z0, double z1) {
  const double near = x - r;
  return {kK.cx - (y + r) * kK.fx / near, kK.cy - z1 * kK.fy / near, kK.cx - (y - r) * kK.fx / near,
          kK.cy - z0 * kK.fy / near};
}

}  // namespace

TEST(Box3DPrior, ABoxSeenFromTheFrontIsCompletedToItsTrueCentre) {
  // 0.4 m deep, facing the camera: it sees the front face only, so without a prior the centre is the face's
  const Scene s{{1.8, -0.27, -0.32}, {2.2, 0.23, 0.28}, 3.0, -10.0};
  const auto img = render(s, 0.2, 7);
  const auto b = pixel_box(s, 0.15);
  BoxParams p;
  p.shrink = 0.0;
  const auto plain = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(plain.has_value());
  EXPECT_NEAR(plain->center[0], s.lo[0], 0.02);  // the visible surface's bias: half the depth
  EXPECT_EQ(plain->completed_depth, 0.0);
  EXPECT_EQ(plain->visible_depth, -1.0);
  p.prior_depth = s.hi[0] - s.lo[0];
  const auto box = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(box.has_value());
  for (std::size_t a = 0; a < 3; ++a) EXPECT_NEAR(box->center[a], 0.5 * (s.lo[a] + s.hi[a]), 0.02) << "axis " << a;
  // a flat face facing the camera has no depth (seen obliquely it would show some: see box3d.hpp)
  EXPECT_LT(box->visible_depth, 0.02);
  EXPECT_NEAR(box->extent[0], s.hi[0] - s.lo[0], 0.02);
  // lateral extents barely change (the sweep along the ray adds m |r_y|, m |r_z|)
  EXPECT_NEAR(box->extent[1], plain->extent[1], 0.03);
  EXPECT_NEAR(box->extent[2], plain->extent[2], 0.05);
  // honest error: half the completed extent plus the noise at the new range
  const double noise = p.depth_noise_a + p.depth_noise_b * box->center[0] * box->center[0];
  for (std::size_t a = 0; a < 3; ++a) EXPECT_NEAR(box->error[a], 0.5 * box->extent[a] + noise, 1e-9);
  EXPECT_GT(box->error[0], plain->error[0] + 0.15);
  EXPECT_EQ(box->points, plain->points);
  // with the prior's spread given (depths of 0.3-0.5 m), only that part counts in the error along the ray
  p.prior_depth_error = 0.2;
  const auto spread = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(spread.has_value());
  EXPECT_EQ(spread->center, box->center);
  EXPECT_EQ(spread->extent, box->extent);
  EXPECT_NEAR(spread->error[0], 0.5 * 0.2 + noise, 0.02);
  EXPECT_GT(spread->error[0], std::abs(spread->center[0] - 0.5 * (s.lo[0] + s.hi[0])));  // still holds the truth
  EXPECT_NEAR(spread->error[1], box->error[1], 0.01);  // the sideways errors barely change
}

TEST(Box3DPrior, ANoisyCylinderIsCompletedWithTheNoiseTakenOut) {
  // a 0.3 m deep torso at 2.5 m, to the right of the axis, with the simulator's depth noise (0.01 z^2: 6 cm)
  const double x = 2.5, y = -0.3, r = 0.15, z0 = -0.6, z1 = 0.1;
  const auto img = render_cylinder(x, y, r, z0, z1, 4.5, 0.0, 0.01, 5);
  const auto b = cylinder_box(x, y, r, z0, z1);
  BoxParams p;
  p.depth_noise_a = 0.0;
  p.depth_noise_b = 0.01;
  p.floor_min_fraction = 0.0;
  p.cluster_tolerance = 0.15;  // the noise would otherwise crumble the surface
  const auto plain = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(plain.has_value());
  const double range = std::hypot(x, y);
  const double plain_range = std::hypot(plain->center[0], plain->center[1]);
  EXPECT_GT(range - plain_range, 0.04);  // the bias the prior removes
  p.prior_depth = 2 * r;
  const auto box = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(box.has_value());
  EXPECT_NEAR(box->center[0], x, 0.02);
  EXPECT_NEAR(box->center[1], y, 0.02);
  // the visible part of a cylinder's front half, without the noise's 0.2 m spread
  EXPECT_LT(box->visible_depth, 0.12);
  EXPECT_GT(box->completed_depth, 0.15);
}

TEST(Box3DPrior, NoCompletionWhenTheVisibleDepthExceedsThePrior) {
  // a wide cylinder (0.5 m radius) shows 0.3+ m of depth; a 0.1 m prior changes nothing
  const double x = 2.5, y = 0.0, r = 0.5, z0 = -0.5, z1 = 0.3;
  const auto img = render_cylinder(x, y, r, z0, z1, 4.5, 0.002, 0.0, 9);
  const auto b = cylinder_box(x, y, r, z0, z1);
  BoxParams p;
  p.floor_min_fraction = 0.0;
  const auto plain = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  p.prior_depth = 0.1;
  const auto box = extract_box(view(img), kK, b[0], b[1], b[2], b[3], p);
  ASSERT_TRUE(plain && box);
  EXPECT_GT(box->visible_depth, 0.1);
  EXPECT_EQ(box->completed_depth, 0.0);
  for (std::size_t a = 0; a < 3; ++a) {
    EXPECT_EQ(box->center[a], plain->center[a]);
    EXPECT_EQ(box->extent[a], plain->extent[a]);
    EXPECT_EQ(box->error[a], plain->error[a]);
  }
}

TEST(Box3DPrior, RejectsBadPriors) {
  const std::vector<std::uint16_t> img(static_cast<std::size_t>(kW * kH), 1000);
  BoxParams p;
  p.prior_depth = -0.1;
  EXPECT_THROW(extract_box(view(img), kK, 0, 0, 10, 10, p), std::invalid_argument);
  p.prior_depth = std::numeric_limits<double>::infinity();
  EXPECT_THROW(extract_box(view(img), kK, 0, 0, 10, 10, p), std::invalid_argument);
  p.prior_depth = 0.3;
  p.prior_depth_error = std::nan("");
  EXPECT_THROW(extract_box(view(img), kK, 0, 0, 10, 10, p), std::invalid_argument);
  p.prior_depth_error = -1.0;
  p.visible_quantile = 0.5;
  EXPECT_THROW(extract_box(view(img), kK, 0, 0, 10, 10, p), std::invalid_argument);
}
