// pybind11 module `components.vision._vision`: a thin layer over the C++ core (detector, 3D boxes, frames)
// and the OpenCV image I/O the command line needs. Arrays cross as numpy arrays; the GIL is released while
// C++ computes.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vision/anchors.hpp"
#include "vision/box3d.hpp"
#include "vision/detector.hpp"

namespace py = pybind11;
using namespace vision;

namespace {

using U8Array = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;
using Box4 = std::tuple<double, double, double, double>;

cv::Mat rgb_view(const U8Array& image) {
  if (image.ndim() != 3 || image.shape(2) != 3)
    throw std::invalid_argument("image: expected an (h, w, 3) uint8 RGB array");
  return cv::Mat(static_cast<int>(image.shape(0)), static_cast<int>(image.shape(1)), CV_8UC3,
                 const_cast<std::uint8_t*>(image.data()));
}

py::array_t<std::uint8_t> mat_to_numpy_rgb(const cv::Mat& bgr) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  py::array_t<std::uint8_t> out({rgb.rows, rgb.cols, 3});
  std::memcpy(out.mutable_data(), rgb.data, static_cast<std::size_t>(rgb.total() * rgb.elemSize()));
  return out;
}

// A numpy depth image (uint16 or float32, 2-D) viewed without copy; `keep` holds the array alive.
DepthView depth_view(const py::array& depth, double scale, py::array& keep) {
  if (depth.ndim() != 2) throw std::invalid_argument("depth: expected a 2-D array");
  DepthView view;
  view.height = static_cast<int>(depth.shape(0));
  view.width = static_cast<int>(depth.shape(1));
  view.scale = scale;
  if (py::isinstance<py::array_t<std::uint16_t>>(depth)) {
    auto a = py::array_t<std::uint16_t, py::array::c_style | py::array::forcecast>::ensure(depth);
    view.u16 = a.data();
    keep = a;
  } else if (py::isinstance<py::array_t<float>>(depth) || py::isinstance<py::array_t<double>>(depth)) {
    auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(depth);
    view.f32 = a.data();
    keep = a;
  } else {
    throw std::invalid_argument("depth: dtype must be uint16 (scaled) or float32 (metres), got " +
                                std::string(py::str(depth.dtype())));
  }
  return view;
}

}  // namespace

PYBIND11_MODULE(_vision, m) {
  m.doc() = "Vision core (C++): SSD detection through OpenCV dnn, 3D boxes from depth with PCL, frames.";

  py::class_<AnchorOptions>(m, "AnchorOptions")
      .def(py::init<>())
      .def_readwrite("input_width", &AnchorOptions::input_width)
      .def_readwrite("input_height", &AnchorOptions::input_height)
      .def_readwrite("min_scale", &AnchorOptions::min_scale)
      .def_readwrite("max_scale", &AnchorOptions::max_scale)
      .def_readwrite("strides", &AnchorOptions::strides)
      .def_readwrite("aspect_ratios", &AnchorOptions::aspect_ratios)
      .def_readwrite("interpolated_scale_aspect_ratio", &AnchorOptions::interpolated_scale_aspect_ratio)
      .def_readwrite("reduce_boxes_in_lowest_layer", &AnchorOptions::reduce_boxes_in_lowest_layer)
      .def_readwrite("anchor_offset_x", &AnchorOptions::anchor_offset_x)
      .def_readwrite("anchor_offset_y", &AnchorOptions::anchor_offset_y)
      .def_readwrite("fixed_anchor_size", &AnchorOptions::fixed_anchor_size);

  py::class_<BoxCoder>(m, "BoxCoder")
      .def(py::init<>())
      .def_readwrite("y_scale", &BoxCoder::y_scale)
      .def_readwrite("x_scale", &BoxCoder::x_scale)
      .def_readwrite("h_scale", &BoxCoder::h_scale)
      .def_readwrite("w_scale", &BoxCoder::w_scale)
      .def_readwrite("yx_order", &BoxCoder::yx_order);

  m.def(
      "generate_anchors",
      [](const AnchorOptions& o) {
        const auto anchors = generate_anchors(o);
        py::array_t<float> out({static_cast<py::ssize_t>(anchors.size()), py::ssize_t{4}});
        auto a = out.mutable_unchecked<2>();
        for (std::size_t i = 0; i < anchors.size(); ++i) {
          const auto r = static_cast<py::ssize_t>(i);
          a(r, 0) = anchors[i].x_center;
          a(r, 1) = anchors[i].y_center;
          a(r, 2) = anchors[i].width;
          a(r, 3) = anchors[i].height;
        }
        return out;
      },
      py::arg("options"), "The SSD anchors as an (n, 4) array of x_center, y_center, width, height (normalised).");

  py::class_<DetectorConfig>(m, "DetectorConfig")
      .def(py::init<>())
      .def_readwrite("model_path", &DetectorConfig::model_path)
      .def_readwrite("config_path", &DetectorConfig::config_path)
      .def_readwrite("output_format", &DetectorConfig::output_format)
      .def_readwrite("input_width", &DetectorConfig::input_width)
      .def_readwrite("input_height", &DetectorConfig::input_height)
      .def_readwrite("scale", &DetectorConfig::scale)
      .def_readwrite("mean", &DetectorConfig::mean)
      .def_readwrite("model_wants_bgr", &DetectorConfig::model_wants_bgr)
      .def_readwrite("class_names", &DetectorConfig::class_names)
      .def_readwrite("thresholds", &DetectorConfig::thresholds)
      .def_readwrite("default_threshold", &DetectorConfig::default_threshold)
      .def_readwrite("nms_iou", &DetectorConfig::nms_iou)
      .def_readwrite("nms_across_classes", &DetectorConfig::nms_across_classes)
      .def_readwrite("nms_groups", &DetectorConfig::nms_groups)
      .def_readwrite("max_detections", &DetectorConfig::max_detections)
      .def_readwrite("score_activation", &DetectorConfig::score_activation)
      .def_readwrite("box_output", &DetectorConfig::box_output)
      .def_readwrite("score_output", &DetectorConfig::score_output)
      .def_readwrite("anchors", &DetectorConfig::anchors)
      .def_readwrite("coder", &DetectorConfig::coder)
      .def_readwrite("num_threads", &DetectorConfig::num_threads);

  py::class_<Detection>(m, "Detection")
      .def_readonly("class_id", &Detection::class_id)
      .def_readonly("label", &Detection::label)
      .def_readonly("score", &Detection::score)
      .def_property_readonly("box", [](const Detection& d) { return Box4{d.x_min, d.y_min, d.x_max, d.y_max}; })
      .def("__repr__", [](const Detection& d) {
        return "Detection(" + d.label + ", " + std::to_string(d.score) + ", [" + std::to_string(d.x_min) + ", " +
               std::to_string(d.y_min) + ", " + std::to_string(d.x_max) + ", " + std::to_string(d.y_max) + "])";
      });

  py::class_<SsdDetector>(m, "SsdDetector")
      .def(py::init<DetectorConfig>(), py::arg("config"))
      .def(
          "detect",
          [](SsdDetector& self, const U8Array& rgb) {
            const cv::Mat image = rgb_view(rgb);
            py::gil_scoped_release release;
            return self.detect(image);
          },
          py::arg("rgb"), "Detections in an (h, w, 3) uint8 RGB image, best first.")
      .def_property_readonly("num_anchors", &SsdDetector::num_anchors);

  py::class_<BoxParams>(m, "BoxParams")
      .def(py::init<>())
      .def_readwrite("min_depth", &BoxParams::min_depth)
      .def_readwrite("max_depth", &BoxParams::max_depth)
      .def_readwrite("shrink", &BoxParams::shrink)
      .def_readwrite("max_samples", &BoxParams::max_samples)
      .def_readwrite("floor_min_fraction", &BoxParams::floor_min_fraction)
      .def_readwrite("floor_max_tilt", &BoxParams::floor_max_tilt)
      .def_readwrite("floor_distance", &BoxParams::floor_distance)
      .def_readwrite("floor_max_below", &BoxParams::floor_max_below)
      .def_readwrite("floor_iterations", &BoxParams::floor_iterations)
      .def_readwrite("floor_min_depth_span", &BoxParams::floor_min_depth_span)
      .def_readwrite("floor_max_gap", &BoxParams::floor_max_gap)
      .def_readwrite("floor_search_fraction", &BoxParams::floor_search_fraction)
      .def_readwrite("up", &BoxParams::up)
      .def_readwrite("outlier_min_neighbours", &BoxParams::outlier_min_neighbours)
      .def_readwrite("clustering", &BoxParams::clustering)
      .def_readwrite("cluster_tolerance", &BoxParams::cluster_tolerance)
      .def_readwrite("noise_factor", &BoxParams::noise_factor)
      .def_readwrite("min_cluster_points", &BoxParams::min_cluster_points)
      .def_readwrite("centre_weight", &BoxParams::centre_weight)
      .def_readwrite("merge_distance", &BoxParams::merge_distance)
      .def_readwrite("depth_noise_a", &BoxParams::depth_noise_a)
      .def_readwrite("depth_noise_b", &BoxParams::depth_noise_b)
      .def_readwrite("prior_depth", &BoxParams::prior_depth)
      .def_readwrite("prior_depth_error", &BoxParams::prior_depth_error)
      .def_readwrite("visible_quantile", &BoxParams::visible_quantile);

  py::class_<Box3D>(m, "Box3D")
      .def(py::init([](std::array<double, 3> center, std::array<double, 3> extent, std::array<double, 3> error,
                       double median_depth, int points) {
             Box3D b;
             b.center = center;
             b.extent = extent;
             b.measured_extent = extent;
             b.error = error;
             b.median_depth = median_depth;
             b.points = points;
             return b;
           }),
           py::arg("center"), py::arg("extent"), py::arg("error"), py::arg("median_depth") = 0.0,
           py::arg("points") = 0, "A box made elsewhere (e.g. from a face's size), for to_world.")
      .def_readonly("center", &Box3D::center)
      .def_readonly("extent", &Box3D::extent)
      .def_readonly("error", &Box3D::error)
      .def_readonly("median_depth", &Box3D::median_depth)
      .def_readonly("points", &Box3D::points)
      .def_readonly("measured_extent", &Box3D::measured_extent)
      .def_readonly("visible_depth", &Box3D::visible_depth)
      .def_readonly("completed_depth", &Box3D::completed_depth);

  m.def(
      "extract_box",
      [](const py::array& depth, double depth_scale, std::tuple<double, double, double, double> intrinsics,
         Box4 box, const BoxParams& params) -> std::optional<Box3D> {
        py::array keep;
        const DepthView view = depth_view(depth, depth_scale, keep);
        const Intrinsics k{std::get<0>(intrinsics), std::get<1>(intrinsics), std::get<2>(intrinsics), std::get<3>(intrinsics)};
        py::gil_scoped_release release;
        return extract_box(view, k, std::get<0>(box), std::get<1>(box), std::get<2>(box), std::get<3>(box), params);
      },
      py::arg("depth"), py::arg("depth_scale"), py::arg("intrinsics"), py::arg("box"), py::arg("params"),
      "The 3D box (camera frame, REP-103) of the object in pixel box (x_min, y_min, x_max, y_max) of a uint16 "
      "(units per metre = depth_scale) or float32 (metres) depth image; None when there is none. intrinsics = "
      "(fx, fy, cx, cy).");

  py::class_<Pose6>(m, "Pose6")
      .def(py::init([](double x, double y, double z, double yaw, double pitch, double roll) {
             return Pose6{x, y, z, yaw, pitch, roll};
           }),
           py::arg("x") = 0.0, py::arg("y") = 0.0, py::arg("z") = 0.0, py::arg("yaw") = 0.0, py::arg("pitch") = 0.0,
           py::arg("roll") = 0.0)
      .def_readwrite("x", &Pose6::x)
      .def_readwrite("y", &Pose6::y)
      .def_readwrite("z", &Pose6::z)
      .def_readwrite("yaw", &Pose6::yaw)
      .def_readwrite("pitch", &Pose6::pitch)
      .def_readwrite("roll", &Pose6::roll);

  py::class_<WorldBox>(m, "WorldBox")
      .def_readonly("center", &WorldBox::center)
      .def_readonly("error", &WorldBox::error)
      .def_readonly("yaw", &WorldBox::yaw);

  m.def("to_world", &to_world, py::arg("box"), py::arg("extrinsics"), py::arg("robot_x"), py::arg("robot_y"),
        py::arg("robot_yaw"), "Camera-frame box -> fixed frame via the camera's extrinsics and the robot's pose.");

  m.def(
      "read_image",
      [](const std::string& path) {
        const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
        if (bgr.empty()) throw std::runtime_error("cannot read image '" + path + "' (missing or not an image)");
        return mat_to_numpy_rgb(bgr);
      },
      py::arg("path"), "An image file as an (h, w, 3) uint8 RGB array.");

  m.def(
      "read_depth",
      [](const std::string& path) {
        const cv::Mat d = cv::imread(path, cv::IMREAD_ANYDEPTH);
        if (d.empty()) throw std::runtime_error("cannot read depth image '" + path + "' (missing or not an image)");
        if (d.type() != CV_16UC1) throw std::runtime_error("depth image '" + path + "' is not a 16-bit single-channel image");
        py::array_t<std::uint16_t> out({d.rows, d.cols});
        for (int r = 0; r < d.rows; ++r)
          std::memcpy(out.mutable_data(r, 0), d.ptr<std::uint16_t>(r), static_cast<std::size_t>(d.cols) * 2);
        return out;
      },
      py::arg("path"), "A 16-bit depth PNG as an (h, w) uint16 array.");

  m.def(
      "write_annotated",
      [](const std::string& path, const U8Array& rgb, const std::vector<std::tuple<Box4, std::string>>& boxes) {
        cv::Mat bgr;
        cv::cvtColor(rgb_view(rgb), bgr, cv::COLOR_RGB2BGR);
        for (const auto& [b, text] : boxes) {
          const cv::Point p0(static_cast<int>(std::get<0>(b)), static_cast<int>(std::get<1>(b)));
          const cv::Point p1(static_cast<int>(std::get<2>(b)), static_cast<int>(std::get<3>(b)));
          cv::rectangle(bgr, p0, p1, cv::Scalar(0, 255, 0), 2);
          cv::putText(bgr, text, p0 + cv::Point(3, 16), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 255, 0), 1);
        }
        if (!cv::imwrite(path, bgr)) throw std::runtime_error("cannot write image '" + path + "'");
      },
      py::arg("path"), py::arg("rgb"), py::arg("boxes"), "Writes the image with labelled boxes ((x0, y0, x1, y1), text).");

  m.def("set_num_threads", &cv::setNumThreads, py::arg("n"), "OpenCV's worker threads (1: one core).");
}
