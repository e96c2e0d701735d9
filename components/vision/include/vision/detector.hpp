// A 2D object detector of the SSD family through OpenCV's dnn module.
//
// Two kinds of SSD output are understood, chosen by DetectorConfig::output_format:
//  - "raw_anchors": the network emits raw box encodings [1, N, 4] and class logits/scores [1, N, C]
//    (TFLite/ONNX exports such as MediaPipe's SSD-MobileNetV2 OIDv4); boxes are decoded against generated
//    anchors (anchors.hpp), scores go through the configured activation, then per-class thresholds and
//    per-class (or per-group: `nms_groups`) non-maximum suppression;
//  - "detection_output": the network ends in Caffe's DetectionOutput layer [1, 1, K, 7] rows of
//    (image, class, score, x_min, y_min, x_max, y_max) in normalised coordinates (the classic Caffe
//    MobileNet-SSD on VOC that the paper used); only the thresholds and NMS are applied here.
// Everything that belongs to the model (file, input size, scaling, class names, thresholds, anchors) is in
// DetectorConfig, so another SSD is a matter of configuration.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>

#include "vision/anchors.hpp"

namespace vision {

struct DetectorConfig {
  std::string model_path;       // .onnx, .pb, .caffemodel (+ config_path), ... anything cv::dnn::readNet reads
  std::string config_path;      // the text graph for formats that need one (Caffe .prototxt); empty otherwise
  std::string output_format = "raw_anchors";  // "raw_anchors" or "detection_output" (see above)
  int input_width = 300;        // network input, pixels; the image is stretched to it (no letterbox)
  int input_height = 300;
  // Input pixel value = (value - mean) * scale, on channels in the model's order. Defaults map [0, 255] to
  // [-1, 1], as MediaPipe's SSDs expect.
  double scale = 1.0 / 127.5;
  double mean = 127.5;
  bool model_wants_bgr = false;  // images are handed in as RGB; true swaps them to BGR for the network
  // Class names by the model's class index; index 0 is the background class and never reported.
  std::vector<std::string> class_names;
  // Score threshold per class index (same length as class_names), or empty: default_threshold for all.
  std::vector<float> thresholds;
  float default_threshold = 0.5f;
  float nms_iou = 0.5f;            // boxes of one class overlapping more than this (IoU) are suppressed
  bool nms_across_classes = false; // true: one NMS over all classes (a box suppresses others of any class)
  // NMS group per class index (same length as class_names), or empty: every class its own group. Classes
  // of one group suppress each other's boxes as one class would: a model that has both "Desk" and "Table"
  // boxes one desk twice, and a user who maps both to one type wants one box.
  std::vector<int> nms_groups;
  int max_detections = 100;        // most detections kept per image, best first
  std::string score_activation = "sigmoid";  // raw_anchors: "sigmoid", "softmax" or "none"
  std::string box_output;          // raw_anchors: output layer names; empty = the first two outputs, the one
  std::string score_output;        //   with 4 values per anchor being the boxes
  AnchorOptions anchors;           // raw_anchors: must give as many anchors as the model has encodings
  BoxCoder coder;
  int num_threads = -1;            // cv::setNumThreads for inference (-1: OpenCV's default)
};

// One detection in the pixel coordinates of the image handed to detect().
struct Detection {
  int class_id = 0;
  std::string label;
  float score = 0.f;
  float x_min = 0.f;  // pixels, clipped to the image
  float y_min = 0.f;
  float x_max = 0.f;
  float y_max = 0.f;
};

class SsdDetector {
 public:
  // Loads the network. Throws std::runtime_error naming the file when it is missing or unreadable, and
  // std::invalid_argument for an inconsistent config (no class names, thresholds of the wrong length or
  // outside [0, 1], an unknown output format or activation, anchors that do not match the model).
  explicit SsdDetector(DetectorConfig config);

  // Detects objects in an 8-bit RGB image (CV_8UC3). Throws std::invalid_argument for an empty image or
  // another pixel type. Detections are sorted by decreasing score.
  std::vector<Detection> detect(const cv::Mat& rgb);

  const DetectorConfig& config() const { return config_; }
  std::size_t num_anchors() const { return anchors_.size(); }

 private:
  std::vector<Detection> decode_raw(const cv::Mat& boxes, const cv::Mat& scores, int width, int height) const;
  std::vector<Detection> decode_detection_output(const cv::Mat& out, int width, int height) const;
  std::vector<Detection> suppress(std::vector<Detection> candidates) const;
  bool compete(int class_a, int class_b) const;  // whether boxes of these classes suppress each other
  float threshold(int class_id) const;

  DetectorConfig config_;
  cv::dnn::Net net_;
  std::vector<Anchor> anchors_;
  std::vector<std::string> output_names_;
};

}  // namespace vision
