// 3D boxes of detected objects from a depth image (PCL), and their transformation into the fused frame.
//
// A 2D detection box covers the object and whatever lies behind and below it (a wall, the floor, a desk).
// The steps, each one configured in BoxParams:
//  1. sample: the depth pixels inside the (slightly shrunk) box are read on a regular pixel grid (stride
//     grows until at most max_samples are read; a voxel grid would instead favour far surfaces, which cover
//     more square metres per pixel) and back-projected into an organised PCL cloud; invalid depth (0, NaN,
//     outside [min_depth, max_depth]) becomes a NaN point;
//  2. floor: RANSAC (PCL SACSegmentation) looks, among the lowest points, for a plane perpendicular to `up`;
//     it is the floor, and its
//     points and everything under it are removed, when it holds at least floor_min_fraction of the points,
//     recedes from the camera without a break in range (the bottom rows of upright faces fit a level plane
//     too, each at one range) and
//     almost nothing lies below it (a desk top, which has legs and floor below it, stays);
//  3. outliers: a point with fewer than outlier_min_neighbours grid neighbours (within 2 cells) closer than
//     the cluster tolerance is a flying pixel at a depth edge, and is removed;
//  4. clusters: Euclidean clustering (points closer than the tolerance are one surface) on the organised
//     grid, "organized" (neighbours within 2 cells: linear time) or "kdtree" (PCL EuclideanClusterExtraction
//     over all pairs: slower, for clouds that are not organised);
//  5. the object is the dominant cluster: most points, each weighted by how near the box's centre column it
//     projects (an object fills the middle of its box; the wall behind it shows at the sides and top);
//  6. clusters nearer than merge_distance to the chosen one join it: holes in the depth (thin posts, black
//     or shiny parts) split one object into parts, a chair into seat, back and base;
//  7. its axis-aligned box in the camera frame gives the pose (the box centre) and the error per axis (half
//     extent plus the depth sensor's noise at that range);
//  8. completion (only with a depth prior, prior_depth > 0): a depth camera sees the object's near surface
//     only, so the box of step 7 is too shallow along the viewing ray and its centre lies in front of the
//     object's (a person's by 8-9 cm). Along the ray r from the camera through the box's centre (the middle
//     of the points' image footprint, which for a round body is the ray through its axis), taken
//     horizontally (perpendicular to `up`: objects stand upright, what is hidden lies behind them, and a
//     person's height seen from above must not count as depth), the span of the
//     points' ranges s = p.r between the visible_quantile and 1 - visible_quantile quantiles, with the
//     depth noise taken out in quadrature (span^2 - (2 z_q sigma)^2, z_q the normal quantile), is the
//     visible extent along the ray. When it is smaller than the prior, the object's near surface (the
//     middle of that span less half the visible extent) is taken as its front, and the centre is put
//     on the ray prior/2 behind it (at the visible box's height); the box is completed by the missing depth m = prior - visible, swept
//     back along r (extent[a] += m |r[a]|), and the error stays half the completed extent plus the noise;
//     with prior_depth_error u in [0, prior), only u of the prior counts as unknown: the error is half of
//     (extent[a] - (prior - u) |r[a]|) plus the noise.
//
// Frames: the camera frame here is REP-103 (x forward along the optical axis, y left, z up), metres.
// Pixel (u, v) with depth d maps to x = d, y = -(u - cx) d / fx, z = -(v - cy) d / fy.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

namespace vision {

struct Intrinsics {
  double fx = 525.0;  // focal lengths, pixels
  double fy = 525.0;
  double cx = 319.5;  // principal point, pixels
  double cy = 239.5;
};

// A depth image: row-major, `width` x `height`, either 16-bit units (metres = value / scale; 0 = none) or
// 32-bit float metres (NaN or <= 0 = none). Not owned.
struct DepthView {
  const std::uint16_t* u16 = nullptr;
  const float* f32 = nullptr;
  int width = 0;
  int height = 0;
  double scale = 1000.0;  // units per metre for u16 depth (1000: millimetres; TUM: 5000)
};

struct BoxParams {
  double min_depth = 0.3;   // metres; nearer readings are invalid (below every RGB-D sensor's minimum range)
  double max_depth = 8.0;   // metres; farther readings are invalid (structured light and ToF are noise beyond)
  // Fraction of the 2D box cut away on each side before sampling: detector boxes are loose, and their rim is
  // mostly background.
  double shrink = 0.05;
  // Pixels sampled from the box at most; the sampling stride grows until the box fits (the boxes of a
  // 640x480 frame would otherwise give up to 300k points). 0: every pixel.
  int max_samples = 4000;
  // Floor removal (0 disables it): a plane within floor_max_tilt (radians) of perpendicular to `up`, with
  // inliers within floor_distance (metres), holding at least floor_min_fraction of the valid points, with at
  // most floor_max_below of the other points under it. `up` is the camera frame's up direction (REP-103
  // camera level: (0, 0, 1); a pitched camera: rotate it by the pitch, see to_world's extrinsics).
  double floor_min_fraction = 0.05;
  double floor_max_tilt = 0.5;
  double floor_distance = 0.03;
  double floor_max_below = 0.05;
  int floor_iterations = 200;
  double floor_min_depth_span = 0.3;  // metres; the plane's points must recede this far (5-95 % of range) ...
  double floor_max_gap = 0.25;        // ... with no gap in range wider than this
  double floor_search_fraction = 0.4;  // RANSAC samples the lowest (along `up`) this share of the points
  std::array<double, 3> up{0.0, 0.0, 1.0};
  int outlier_min_neighbours = 2;  // grid neighbours within tolerance a point needs (0: keep every point)
  // Metres; points closer than this are one surface. Raised, per pair of points, to 2.5 x the sample spacing
  // at their range (stride * range / f) when the sampling is coarser, and then widened by noise_factor x the
  // depth noise at that range (a noisy far surface would otherwise crumble into single points).
  double cluster_tolerance = 0.06;
  double noise_factor = 0.0;
  std::string clustering = "organized";  // "organized" or "kdtree" (see step 4)
  int min_cluster_points = 10;         // smaller clusters are noise; no cluster this large: no object
  // Weight of a point in the choice of the dominant cluster: 1 at the box's centre column, falling linearly
  // to (1 - centre_weight) at its left and right edges (0: plain point count).
  double centre_weight = 0.5;
  // Metres (step 6); 0: the dominant cluster alone. 0.15 joins a chair's seat, back and base, but also two
  // people standing close together: set it per type.
  double merge_distance = 0.0;
  // Depth noise (1 sigma) at range z: depth_noise_a + depth_noise_b * z^2 metres. Defaults: Kinect v1
  // (Khoshelham and Elberink 2012: 1.4 mm * z^2 plus quantisation).
  double depth_noise_a = 0.005;
  double depth_noise_b = 0.0015;
  // Metres (step 8): the object's typical extent along the viewing ray (a person's torso 0.3, a chair 0.5,
  // a table 0.8); set per type. 0: no completion, the visible box as it is.
  double prior_depth = 0.0;
  // Metres (step 8): how much the type's depth varies (full width: a torso 0.2-0.4 m deep gives 0.2). The
  // error along the ray counts this part of the completed depth only; the rest of the prior is taken as
  // known. Negative: the whole prior (error = half the completed extent plus the noise).
  double prior_depth_error = -1.0;
  // Step 8: the visible extent along the ray is the span between this quantile of the points' residual
  // ranges and 1 - this (extreme points are noise and flying pixels). In (0, 0.5).
  double visible_quantile = 0.05;
};

// A 3D box in the camera frame (REP-103).
struct Box3D {
  std::array<double, 3> center{};   // metres
  std::array<double, 3> extent{};   // full size along x, y, z, metres
  std::array<double, 3> error{};    // per axis: half extent + depth noise at the centre's range, metres
  double median_depth = 0.0;        // median range (x) of the valid points in the box before clustering
  int points = 0;                   // sampled points of the chosen cluster
  std::array<double, 3> measured_extent{};  // the visible points' extent, before step 8 (size checks: the
                                            // prior's depth is assumed, not seen), metres
  double visible_depth = -1.0;      // step 8: visible extent along the ray, metres (-1: not measured)
  double completed_depth = 0.0;     // step 8: depth added behind the visible surface, metres (0: none)
};

// The 3D box of the object inside the pixel box [x_min, x_max) x [y_min, y_max) (pixels, may reach outside
// the image: it is clipped). Returns nothing when no object can be found there: an empty or outside box, no
// valid depth, or no cluster of min_cluster_points. Throws std::invalid_argument for unusable input (a null
// or zero-sized image, non-finite box or intrinsics, non-positive focal lengths or scale, bad params).
std::optional<Box3D> extract_box(const DepthView& depth, const Intrinsics& intr, double x_min, double y_min,
                                 double x_max, double y_max, const BoxParams& params);

// The sensor's mounting on the robot and the robot's pose in the fixed frame.
struct Pose6 {
  double x = 0, y = 0, z = 0;            // metres
  double yaw = 0, pitch = 0, roll = 0;   // radians, rotation R = Rz(yaw) Ry(pitch) Rx(roll)
};

// A box in the fixed frame: centre, and per-axis error as the half extents of the axis-aligned box that
// contains the camera-frame error box once rotated (|R| * error).
struct WorldBox {
  std::array<double, 3> center{};
  std::array<double, 3> error{};
  double yaw = 0.0;  // the camera's heading in the fixed frame, radians (the box's orientation)
};

// camera frame -> robot base (extrinsics) -> fixed frame (robot at x, y with heading yaw, on the ground).
WorldBox to_world(const Box3D& box, const Pose6& extrinsics, double robot_x, double robot_y, double robot_yaw);

}  // namespace vision
