// pybind11 module `components.lidar_legs_cpp._lidar_legs`: a thin layer over the C++ core.
// Arrays cross as numpy arrays; nothing is computed here.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "lidar_legs/segmentation.hpp"

namespace py = pybind11;
using namespace lidar_legs;

namespace {

Scan make_scan(py::array_t<float, py::array::c_style | py::array::forcecast> ranges, double angle_min,
               double angle_increment, double range_min, double range_max) {
  if (ranges.ndim() != 1) throw std::invalid_argument("scan: ranges must be a 1-D array");
  Scan scan;
  scan.ranges.assign(ranges.data(), ranges.data() + ranges.shape(0));
  scan.angle_min = angle_min;
  scan.angle_increment = angle_increment;
  scan.range_min = range_min;
  scan.range_max = range_max;
  return scan;
}

// Segments as a list of (n, 2) float64 arrays of x, y, and a list of beam-index arrays.
py::tuple segments_to_numpy(const std::vector<Segment>& segments) {
  py::list xy;
  py::list beams;
  for (const Segment& s : segments) {
    const auto n = static_cast<py::ssize_t>(s.points.size());
    py::array_t<double> pts({n, py::ssize_t{2}});
    py::array_t<std::int64_t> idx(n);
    auto p = pts.mutable_unchecked<2>();
    auto b = idx.mutable_unchecked<1>();
    for (py::ssize_t i = 0; i < n; ++i) {
      p(i, 0) = s.points[static_cast<std::size_t>(i)].x;
      p(i, 1) = s.points[static_cast<std::size_t>(i)].y;
      b(i) = static_cast<std::int64_t>(s.points[static_cast<std::size_t>(i)].beam);
    }
    xy.append(pts);
    beams.append(idx);
  }
  return py::make_tuple(xy, beams);
}

}  // namespace

PYBIND11_MODULE(_lidar_legs, m) {
  m.doc() = "LIDAR leg detector core (C++): scan to points and jump-distance segmentation.";

  m.def(
      "segment_scan",
      [](py::array_t<float, py::array::c_style | py::array::forcecast> ranges, double angle_min,
         double angle_increment, double range_min, double range_max, double jump_distance,
         std::size_t min_points) {
        const Scan scan = make_scan(ranges, angle_min, angle_increment, range_min, range_max);
        SegmentationParams params;
        params.jump_distance = jump_distance;
        params.min_points = min_points;
        return segments_to_numpy(jump_distance_segments(scan_to_points(scan), params));
      },
      py::arg("ranges"), py::arg("angle_min"), py::arg("angle_increment"), py::arg("range_min"),
      py::arg("range_max"), py::arg("jump_distance") = 0.13, py::arg("min_points") = 3,
      "Segments a scan. Returns (points, beams): per segment an (n, 2) array of x, y in the laser frame "
      "and the beam index of each point.");
}
