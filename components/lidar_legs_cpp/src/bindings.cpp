// pybind11 module `components.lidar_legs_cpp._lidar_legs`: a thin layer over the C++ core.
// Arrays cross as numpy arrays; nothing is computed here.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <limits>

#include "lidar_legs/classifier.hpp"
#include "lidar_legs/detector.hpp"
#include "lidar_legs/features.hpp"
#include "lidar_legs/segmentation.hpp"

namespace py = pybind11;
using namespace lidar_legs;

namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

Scan make_scan(const FloatArray& ranges, double angle_min, double angle_increment, double range_min,
               double range_max) {
  if (ranges.ndim() != 1) throw std::invalid_argument("scan: ranges must be a 1-D array");
  Scan scan;
  scan.ranges.assign(ranges.data(), ranges.data() + ranges.shape(0));
  scan.angle_min = angle_min;
  scan.angle_increment = angle_increment;
  scan.range_min = range_min;
  scan.range_max = range_max;
  return scan;
}

SegmentationParams seg_params(double jump_distance, std::size_t min_points) {
  SegmentationParams p;
  p.jump_distance = jump_distance;
  p.min_points = min_points;
  return p;
}

// Segments as a list of (n, 2) float64 arrays of x, y, and a list of beam-index arrays.
py::tuple segments_to_numpy(const std::vector<Segment>& segments) {
  py::list xy;
  py::list beams;
  for (const Segment& s : segments) {
    const auto n = static_cast<py::ssize_t>(s.points.size());
    py::array_t<double> pts({n, py::ssize_t{2}});
    py::array_t<std::int64_t> idx(std::vector<py::ssize_t>{n});  // shape as a container: pybind11 2.10 read idx(n) as a 0-stride array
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

std::vector<FeatureVector> features_from_numpy(const FloatArray& x) {
  if (x.ndim() != 2 || x.shape(1) != static_cast<py::ssize_t>(kFeatureCount)) {
    throw std::invalid_argument("features must be an (n, " + std::to_string(kFeatureCount) + ") array");
  }
  std::vector<FeatureVector> out(static_cast<std::size_t>(x.shape(0)));
  auto r = x.unchecked<2>();
  for (py::ssize_t i = 0; i < x.shape(0); ++i) {
    for (py::ssize_t k = 0; k < x.shape(1); ++k) {
      out[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)] = r(i, k);
    }
  }
  return out;
}

}  // namespace

PYBIND11_MODULE(_lidar_legs, m) {
  m.doc() = "LIDAR leg detector core (C++): segmentation, segment features, cv::ml::Boost, persons.";
  py::register_exception<ModelError>(m, "ModelError", PyExc_RuntimeError);

  m.def(
      "segment_scan",
      [](const FloatArray& ranges, double angle_min, double angle_increment, double range_min, double range_max,
         double jump_distance, std::size_t min_points) {
        const Scan scan = make_scan(ranges, angle_min, angle_increment, range_min, range_max);
        return segments_to_numpy(segment_scan(scan, seg_params(jump_distance, min_points)));
      },
      py::arg("ranges"), py::arg("angle_min"), py::arg("angle_increment"), py::arg("range_min"),
      py::arg("range_max"), py::arg("jump_distance") = 0.13, py::arg("min_points") = 3,
      "Segments a scan. Returns (points, beams): per segment an (n, 2) array of x, y in the laser frame "
      "and the beam index of each point.");

  m.def("feature_names", []() { return std::vector<std::string>(kFeatureNames.begin(), kFeatureNames.end()); },
        "Names of the segment features, in the columns' order.");

  m.def(
      "scan_features",
      [](const FloatArray& ranges, double angle_min, double angle_increment, double range_min, double range_max,
         double jump_distance, std::size_t min_points) {
        const Scan scan = make_scan(ranges, angle_min, angle_increment, range_min, range_max);
        const std::vector<Segment> segs = segment_scan(scan, seg_params(jump_distance, min_points));
        const auto n = static_cast<py::ssize_t>(segs.size());
        py::array_t<float> feats({n, static_cast<py::ssize_t>(kFeatureCount)});
        py::array_t<double> centroids({n, py::ssize_t{2}});
        py::array_t<std::int64_t> beams({n, py::ssize_t{2}});
        auto f = feats.mutable_unchecked<2>();
        auto c = centroids.mutable_unchecked<2>();
        auto b = beams.mutable_unchecked<2>();
        const std::vector<FeatureVector> all = compute_features(segs);
        for (py::ssize_t i = 0; i < n; ++i) {
          const Segment& s = segs[static_cast<std::size_t>(i)];
          const FeatureVector& v = all[static_cast<std::size_t>(i)];
          for (std::size_t k = 0; k < kFeatureCount; ++k) f(i, static_cast<py::ssize_t>(k)) = v[k];
          const SegmentGeometry g = segment_geometry(s);
          c(i, 0) = g.cx;
          c(i, 1) = g.cy;
          b(i, 0) = static_cast<std::int64_t>(s.points.front().beam);
          b(i, 1) = static_cast<std::int64_t>(s.points.back().beam);
        }
        return py::make_tuple(feats, centroids, beams);
      },
      py::arg("ranges"), py::arg("angle_min"), py::arg("angle_increment"), py::arg("range_min"),
      py::arg("range_max"), py::arg("jump_distance") = 0.13, py::arg("min_points") = 3,
      "Segments a scan and computes each segment's features. Returns (features (m, F) float32, "
      "centroids (m, 2), beams (m, 2): first and last beam of each segment).");

  py::class_<LegClassifier>(m, "LegClassifier",
                            "AdaBoost leg classifier (cv::ml::Boost) over segment features.")
      .def_static(
          "train",
          [](const FloatArray& features, py::array_t<int, py::array::c_style | py::array::forcecast> labels,
             const std::string& boost_type, int weak_count, int max_depth, double weight_trim_rate,
             double positive_weight, const std::vector<std::string>& ignored_features) {
            if (labels.ndim() != 1) throw std::invalid_argument("labels must be a 1-D array");
            std::vector<FeatureVector> x = features_from_numpy(features);
            std::vector<int> y(labels.data(), labels.data() + labels.shape(0));
            BoostParams p;
            p.type = boost_type;
            p.weak_count = weak_count;
            p.max_depth = max_depth;
            p.weight_trim_rate = weight_trim_rate;
            p.positive_weight = positive_weight;
            p.ignored_features = ignored_features;
            py::gil_scoped_release release;
            return LegClassifier::train(x, y, p);
          },
          py::arg("features"), py::arg("labels"), py::arg("boost_type") = "gentle", py::arg("weak_count") = 100,
          py::arg("max_depth") = 2, py::arg("weight_trim_rate") = 0.95, py::arg("positive_weight") = 1.0,
          py::arg("ignored_features") = std::vector<std::string>{},
          "Trains cv::ml::Boost on (n, F) features and 0/1 labels (1 = leg).")
      .def_static("load", &LegClassifier::load, py::arg("path"),
                  "Loads a model file; raises ModelError naming the file and what is wrong.")
      .def("save", &LegClassifier::save, py::arg("path"))
      .def(
          "margins",
          [](const LegClassifier& c, const FloatArray& features) {
            const std::vector<double> out = c.margins(features_from_numpy(features));
            return py::array_t<double>(static_cast<py::ssize_t>(out.size()), out.data());
          },
          py::arg("features"), "The boosted sum F(x) of each row (F > 0: leg).")
      .def(
          "opencv_margins",
          [](const LegClassifier& c, const FloatArray& features) {
            const std::vector<FeatureVector> x = features_from_numpy(features);
            py::array_t<double> out(static_cast<py::ssize_t>(x.size()));
            auto o = out.mutable_unchecked<1>();
            for (std::size_t i = 0; i < x.size(); ++i) o(static_cast<py::ssize_t>(i)) = c.opencv_margin(x[i]);
            return out;
          },
          py::arg("features"), "The same sums through cv::ml::StatModel::predict (for checks and benchmarks).")
      .def_static("score_of_margin", &LegClassifier::score_of_margin, py::arg("margin"))
      .def_property("threshold", &LegClassifier::threshold, &LegClassifier::set_threshold,
                    "The calibrated margin threshold saved with the model (a leg: margin > threshold).")
      .def_property_readonly("params", [](const LegClassifier& c) {
        const BoostParams& p = c.params();
        py::dict d;
        d["boost_type"] = p.type;
        d["weak_count"] = p.weak_count;
        d["max_depth"] = p.max_depth;
        d["weight_trim_rate"] = p.weight_trim_rate;
        d["positive_weight"] = p.positive_weight;
        d["ignored_features"] = p.ignored_features;
        return d;
      });

  py::class_<Detector>(m, "Detector", "Segmentation, features, classification and persons, per scan.")
      .def(py::init([](const LegClassifier& classifier, double jump_distance, std::size_t min_points,
                       double margin_threshold, double max_leg_distance, bool use_median,
                       double max_pair_distance, double lone_leg_error, double min_error) {
             DetectorParams p;
             p.segmentation = seg_params(jump_distance, min_points);
             p.margin_threshold = margin_threshold;
             p.max_leg_distance = max_leg_distance;
             p.use_median = use_median;
             p.persons.max_pair_distance = max_pair_distance;
             p.persons.lone_leg_error = lone_leg_error;
             p.persons.min_error = min_error;
             return Detector(classifier, p);
           }),
           py::arg("classifier"), py::arg("jump_distance") = 0.13, py::arg("min_points") = 3,
           py::arg("margin_threshold") = std::numeric_limits<double>::quiet_NaN(), py::arg("max_leg_distance") = 0.0, py::arg("use_median") = false,
           py::arg("max_pair_distance") = 0.8, py::arg("lone_leg_error") = 0.25, py::arg("min_error") = 0.05)
      .def(
          "detect",
          [](const Detector& d, const FloatArray& ranges, double angle_min, double angle_increment,
             double range_min, double range_max) {
            const Scan scan = make_scan(ranges, angle_min, angle_increment, range_min, range_max);
            Detection det;
            {
              py::gil_scoped_release release;
              det = d.detect(scan);
            }
            py::array_t<double> legs({static_cast<py::ssize_t>(det.legs.size()), py::ssize_t{6}});
            auto l = legs.mutable_unchecked<2>();
            for (std::size_t i = 0; i < det.legs.size(); ++i) {
              const Leg& g = det.legs[i];
              const auto r = static_cast<py::ssize_t>(i);
              l(r, 0) = g.x, l(r, 1) = g.y, l(r, 2) = g.score, l(r, 3) = g.margin, l(r, 4) = g.sx, l(r, 5) = g.sy;
            }
            py::array_t<double> persons({static_cast<py::ssize_t>(det.persons.size()), py::ssize_t{5}});
            auto q = persons.mutable_unchecked<2>();
            for (std::size_t i = 0; i < det.persons.size(); ++i) {
              const Person& p = det.persons[i];
              const auto r = static_cast<py::ssize_t>(i);
              q(r, 0) = p.x, q(r, 1) = p.y, q(r, 2) = p.score, q(r, 3) = p.ex, q(r, 4) = p.ey;
            }
            return py::make_tuple(legs, persons, det.segments);
          },
          py::arg("ranges"), py::arg("angle_min"), py::arg("angle_increment"), py::arg("range_min"),
          py::arg("range_max"),
          "Detects legs and persons in one scan. Returns (legs (k, 6): x, y, score, margin, sx, sy; "
          "persons (p, 5): x, y, score, ex, ey; number of segments), laser frame.");
}
