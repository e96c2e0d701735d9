#include <cmath>

#include "vision/box3d.hpp"

namespace vision {
namespace {

using Mat3 = std::array<std::array<double, 3>, 3>;

// R = Rz(yaw) Ry(pitch) Rx(roll)
Mat3 rotation(double yaw, double pitch, double roll) {
  const double cy = std::cos(yaw), sy = std::sin(yaw), cp = std::cos(pitch), sp = std::sin(pitch);
  const double cr = std::cos(roll), sr = std::sin(roll);
  return Mat3{{{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
               {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
               {-sp, cp * sr, cp * cr}}};
}

Mat3 mul(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (std::size_t i = 0; i < 3; ++i)
    for (std::size_t j = 0; j < 3; ++j)
      for (std::size_t k = 0; k < 3; ++k) c[i][j] += a[i][k] * b[k][j];
  return c;
}

}  // namespace

WorldBox to_world(const Box3D& box, const Pose6& ext, double robot_x, double robot_y, double robot_yaw) {
  const Mat3 r_ext = rotation(ext.yaw, ext.pitch, ext.roll);
  const Mat3 r_robot = rotation(robot_yaw, 0.0, 0.0);
  const Mat3 r = mul(r_robot, r_ext);
  // camera -> base: p_b = R_ext p + t_ext; base -> world: p_w = R_robot p_b + (robot_x, robot_y, 0)
  std::array<double, 3> pb{ext.x, ext.y, ext.z};
  for (std::size_t i = 0; i < 3; ++i)
    for (std::size_t k = 0; k < 3; ++k) pb[i] += r_ext[i][k] * box.center[k];
  WorldBox out;
  const std::array<double, 3> t{robot_x, robot_y, 0.0};
  for (std::size_t i = 0; i < 3; ++i) {
    out.center[i] = t[i];
    for (std::size_t k = 0; k < 3; ++k) {
      out.center[i] += r_robot[i][k] * pb[k];
      out.error[i] += std::abs(r[i][k]) * box.error[k];
    }
  }
  out.yaw = std::atan2(r[1][0], r[0][0]);
  return out;
}

}  // namespace vision
