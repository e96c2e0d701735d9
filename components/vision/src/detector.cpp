#include "vision/detector.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <utility>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

namespace vision {
namespace {

float iou(const Detection& a, const Detection& b) {
  const float ix = std::max(0.f, std::min(a.x_max, b.x_max) - std::max(a.x_min, b.x_min));
  const float iy = std::max(0.f, std::min(a.y_max, b.y_max) - std::max(a.y_min, b.y_min));
  const float inter = ix * iy;
  const float area_a = (a.x_max - a.x_min) * (a.y_max - a.y_min);
  const float area_b = (b.x_max - b.x_min) * (b.y_max - b.y_min);
  const float uni = area_a + area_b - inter;
  return uni > 0.f ? inter / uni : 0.f;
}

void validate(const DetectorConfig& c) {
  if (c.class_names.size() < 2)
    throw std::invalid_argument("detector: class_names needs the background class and at least one class");
  if (!c.thresholds.empty() && c.thresholds.size() != c.class_names.size())
    throw std::invalid_argument("detector: " + std::to_string(c.thresholds.size()) + " thresholds for " +
                                std::to_string(c.class_names.size()) + " classes");
  for (float t : c.thresholds)
    if (!(t >= 0.f && t <= 1.f)) throw std::invalid_argument("detector: threshold " + std::to_string(t) + " outside [0, 1]");
  if (!(c.default_threshold >= 0.f && c.default_threshold <= 1.f))
    throw std::invalid_argument("detector: default_threshold outside [0, 1]");
  if (!(c.nms_iou > 0.f && c.nms_iou <= 1.f)) throw std::invalid_argument("detector: nms_iou outside (0, 1]");
  if (!c.nms_groups.empty() && c.nms_groups.size() != c.class_names.size())
    throw std::invalid_argument("detector: " + std::to_string(c.nms_groups.size()) + " nms_groups for " +
                                std::to_string(c.class_names.size()) + " classes");
  if (c.input_width <= 0 || c.input_height <= 0) throw std::invalid_argument("detector: input size must be positive");
  if (c.output_format != "raw_anchors" && c.output_format != "detection_output")
    throw std::invalid_argument("detector: output_format '" + c.output_format +
                                "' is neither 'raw_anchors' nor 'detection_output'");
  if (c.score_activation != "sigmoid" && c.score_activation != "softmax" && c.score_activation != "none")
    throw std::invalid_argument("detector: score_activation '" + c.score_activation +
                                "' is not 'sigmoid', 'softmax' or 'none'");
  if (c.max_detections <= 0) throw std::invalid_argument("detector: max_detections must be positive");
}

// (rows, cols) view of an output blob [1, N, K] or [N, K] or [1, 1, N, K] as a 2D CV_32F matrix.
cv::Mat as_rows(const cv::Mat& blob, const std::string& what) {
  if (blob.type() != CV_32F) throw std::runtime_error("detector: " + what + " output is not float32");
  int n = 1;
  for (int d = 0; d < blob.dims - 1; ++d) n *= blob.size[d];
  const int k = blob.size[blob.dims - 1];
  return cv::Mat(n, k, CV_32F, const_cast<float*>(blob.ptr<float>()));
}

}  // namespace

SsdDetector::SsdDetector(DetectorConfig config) : config_(std::move(config)) {
  validate(config_);
  if (!std::filesystem::exists(config_.model_path))
    throw std::runtime_error("detector: model file '" + config_.model_path + "' does not exist");
  if (!config_.config_path.empty() && !std::filesystem::exists(config_.config_path))
    throw std::runtime_error("detector: model config file '" + config_.config_path + "' does not exist");
  try {
    net_ = cv::dnn::readNet(config_.model_path, config_.config_path);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("detector: OpenCV dnn cannot read '" + config_.model_path + "': " + e.what());
  }
  if (net_.empty()) throw std::runtime_error("detector: OpenCV dnn read an empty network from '" + config_.model_path + "'");
  net_.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net_.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  if (config_.output_format == "raw_anchors") {
    anchors_ = generate_anchors(config_.anchors);
    if (!config_.box_output.empty() && !config_.score_output.empty()) {
      output_names_ = {config_.box_output, config_.score_output};
    } else {
      output_names_ = net_.getUnconnectedOutLayersNames();
      if (output_names_.size() != 2)
        throw std::invalid_argument("detector: raw_anchors needs a model with 2 outputs (boxes, scores); '" +
                                    config_.model_path + "' has " + std::to_string(output_names_.size()) +
                                    " (name them with box_output and score_output)");
    }
  } else {
    output_names_ = net_.getUnconnectedOutLayersNames();
    if (output_names_.empty()) throw std::runtime_error("detector: the model has no output");
    output_names_.resize(1);
  }
}

float SsdDetector::threshold(int class_id) const {
  return config_.thresholds.empty() ? config_.default_threshold : config_.thresholds[static_cast<std::size_t>(class_id)];
}

std::vector<Detection> SsdDetector::detect(const cv::Mat& rgb) {
  if (rgb.empty()) throw std::invalid_argument("detector: empty image");
  if (rgb.type() != CV_8UC3) throw std::invalid_argument("detector: the image must be 8-bit with 3 channels (RGB)");
  if (config_.num_threads >= 0) cv::setNumThreads(config_.num_threads);
  const cv::Mat blob = cv::dnn::blobFromImage(rgb, config_.scale, cv::Size(config_.input_width, config_.input_height),
                                              cv::Scalar::all(config_.mean), config_.model_wants_bgr, false, CV_32F);
  net_.setInput(blob);
  std::vector<cv::Mat> outs;
  net_.forward(outs, output_names_);
  if (config_.output_format == "detection_output") return decode_detection_output(outs.at(0), rgb.cols, rgb.rows);
  cv::Mat boxes = as_rows(outs.at(0), "box");
  cv::Mat scores = as_rows(outs.at(1), "score");
  if (config_.box_output.empty() && boxes.cols != 4) std::swap(boxes, scores);
  return decode_raw(boxes, scores, rgb.cols, rgb.rows);
}

std::vector<Detection> SsdDetector::decode_raw(const cv::Mat& boxes, const cv::Mat& scores, int width,
                                               int height) const {
  const auto n = static_cast<std::size_t>(boxes.rows);
  if (boxes.cols != 4) throw std::runtime_error("detector: box output has " + std::to_string(boxes.cols) + " values per anchor, not 4");
  if (n != anchors_.size() || scores.rows != boxes.rows)
    throw std::runtime_error("detector: the model gives " + std::to_string(boxes.rows) + " boxes and " +
                             std::to_string(scores.rows) + " score rows for " + std::to_string(anchors_.size()) +
                             " anchors (check the anchor options)");
  const int classes = scores.cols;
  if (static_cast<std::size_t>(classes) != config_.class_names.size())
    throw std::runtime_error("detector: the model scores " + std::to_string(classes) + " classes, the config names " +
                             std::to_string(config_.class_names.size()));
  std::vector<Detection> candidates;
  std::vector<float> prob(static_cast<std::size_t>(classes));
  for (std::size_t i = 0; i < n; ++i) {
    const float* logit = scores.ptr<float>(static_cast<int>(i));
    if (config_.score_activation == "sigmoid") {
      for (int c = 0; c < classes; ++c) prob[static_cast<std::size_t>(c)] = 1.f / (1.f + std::exp(-logit[c]));
    } else if (config_.score_activation == "softmax") {
      const float mx = *std::max_element(logit, logit + classes);
      float sum = 0.f;
      for (int c = 0; c < classes; ++c) sum += prob[static_cast<std::size_t>(c)] = std::exp(logit[c] - mx);
      for (float& p : prob) p /= sum;
    } else {
      std::copy(logit, logit + classes, prob.begin());
    }
    // The anchor's class: the best-scoring class that passes its own threshold (background never).
    int best = -1;
    for (int c = 1; c < classes; ++c) {
      const float p = prob[static_cast<std::size_t>(c)];
      if (p >= threshold(c) && (best < 0 || p > prob[static_cast<std::size_t>(best)])) best = c;
    }
    if (best < 0) continue;
    const NormBox b = decode_box(boxes.ptr<float>(static_cast<int>(i)), anchors_[i], config_.coder);
    if (!std::isfinite(b.x_min) || !std::isfinite(b.y_min) || !std::isfinite(b.x_max) || !std::isfinite(b.y_max)) continue;
    Detection d;
    d.class_id = best;
    d.label = config_.class_names[static_cast<std::size_t>(best)];
    d.score = prob[static_cast<std::size_t>(best)];
    d.x_min = std::clamp(b.x_min * static_cast<float>(width), 0.f, static_cast<float>(width));
    d.y_min = std::clamp(b.y_min * static_cast<float>(height), 0.f, static_cast<float>(height));
    d.x_max = std::clamp(b.x_max * static_cast<float>(width), 0.f, static_cast<float>(width));
    d.y_max = std::clamp(b.y_max * static_cast<float>(height), 0.f, static_cast<float>(height));
    if (d.x_max > d.x_min && d.y_max > d.y_min) candidates.push_back(std::move(d));
  }
  return suppress(std::move(candidates));
}

std::vector<Detection> SsdDetector::decode_detection_output(const cv::Mat& out, int width, int height) const {
  const cv::Mat rows = as_rows(out, "detection");
  if (rows.cols != 7) throw std::runtime_error("detector: detection_output rows have " + std::to_string(rows.cols) + " values, not 7");
  std::vector<Detection> candidates;
  for (int r = 0; r < rows.rows; ++r) {
    const float* v = rows.ptr<float>(r);
    const int c = static_cast<int>(std::lround(v[1]));
    if (c <= 0 || static_cast<std::size_t>(c) >= config_.class_names.size() || !(v[2] >= threshold(c))) continue;
    Detection d;
    d.class_id = c;
    d.label = config_.class_names[static_cast<std::size_t>(c)];
    d.score = v[2];
    d.x_min = std::clamp(v[3] * static_cast<float>(width), 0.f, static_cast<float>(width));
    d.y_min = std::clamp(v[4] * static_cast<float>(height), 0.f, static_cast<float>(height));
    d.x_max = std::clamp(v[5] * static_cast<float>(width), 0.f, static_cast<float>(width));
    d.y_max = std::clamp(v[6] * static_cast<float>(height), 0.f, static_cast<float>(height));
    if (d.x_max > d.x_min && d.y_max > d.y_min) candidates.push_back(std::move(d));
  }
  return suppress(std::move(candidates));
}

bool SsdDetector::compete(int class_a, int class_b) const {
  if (config_.nms_across_classes || class_a == class_b) return true;
  const auto& groups = config_.nms_groups;
  const auto in_range = [&](int c) { return c >= 0 && static_cast<std::size_t>(c) < groups.size(); };
  return in_range(class_a) && in_range(class_b) && groups[class_a] == groups[class_b];
}

std::vector<Detection> SsdDetector::suppress(std::vector<Detection> candidates) const {
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Detection& a, const Detection& b) { return a.score > b.score; });
  std::vector<Detection> kept;
  for (Detection& d : candidates) {
    bool overlaps = false;
    for (const Detection& k : kept) {
      if (compete(k.class_id, d.class_id) && iou(k, d) > config_.nms_iou) {
        overlaps = true;
        break;
      }
    }
    if (!overlaps) {
      kept.push_back(std::move(d));
      if (static_cast<int>(kept.size()) >= config_.max_detections) break;
    }
  }
  return kept;
}

}  // namespace vision
