// SSD anchors, generated the way MediaPipe's SsdAnchorsCalculator does, and the decoding of raw SSD box
// encodings against them (TensorsToDetections' box coder).
//
// An SSD predicts, for every anchor (a prior box on a grid of one feature map), an offset of the box centre
// and the log of its size relative to the anchor. Which anchors the network was trained with is part of the
// model, not of the image: they are generated once from the options below and must match the model exactly
// (their count must equal the model's number of box encodings).
#pragma once

#include <vector>

namespace vision {

// Options of the anchor generator. Defaults: MediaPipe's ObjectDetectionOidV4 graph for the
// SSD-MobileNetV2 OIDv4 model (1917 anchors on a 300x300 input).
struct AnchorOptions {
  int input_width = 300;   // network input, pixels
  int input_height = 300;
  double min_scale = 0.2;   // anchor scale (fraction of the input) of the first layer ...
  double max_scale = 0.95;  // ... and of the last; layers in between are linear in the layer index
  // One stride (input pixels per feature-map cell) per layer; consecutive layers with the same stride share
  // one grid. The feature map of a layer is ceil(input / stride) cells on each side.
  std::vector<int> strides{16, 32, 64, 128, 256, 512};
  std::vector<double> aspect_ratios{1.0, 2.0, 0.5, 3.0, 0.3333};  // width / height of the anchors per cell
  // Adds one anchor per cell at the geometric mean of this layer's and the next layer's scale with this
  // aspect ratio (<= 0: none).
  double interpolated_scale_aspect_ratio = 1.0;
  // The lowest layer has only 3 anchors per cell: scale 0.1 at ratio 1, then ratios 2 and 0.5 at its scale.
  bool reduce_boxes_in_lowest_layer = true;
  double anchor_offset_x = 0.5;  // anchor centre within its cell, fraction of a cell
  double anchor_offset_y = 0.5;
  bool fixed_anchor_size = false;  // true: every anchor is 1 x 1 (the encodings carry absolute sizes)
};

// One anchor in normalised input coordinates [0, 1].
struct Anchor {
  float x_center = 0.f;
  float y_center = 0.f;
  float width = 0.f;
  float height = 0.f;
};

// The anchors of `options`, in the order the network emits its box encodings (layer by layer, then row,
// column, anchor within the cell). Throws std::invalid_argument for unusable options (no strides, a
// non-positive stride, input size or aspect ratio, or scales outside (0, 1]).
std::vector<Anchor> generate_anchors(const AnchorOptions& options);

// How a raw box encoding maps to a box: with (a, b, c, d) the four numbers of one encoding in the model's
// order, the centre offset is a / y_scale (in anchor heights) etc. Defaults: the TF Object Detection API's
// Faster-RCNN box coder used by MediaPipe's SSDs, encodings ordered (yc, xc, h, w).
struct BoxCoder {
  double y_scale = 10.0;
  double x_scale = 10.0;
  double h_scale = 5.0;
  double w_scale = 5.0;
  bool yx_order = true;  // true: (yc, xc, h, w); false: (xc, yc, w, h)
};

// A decoded box in normalised coordinates (may reach outside [0, 1]).
struct NormBox {
  float x_min = 0.f;
  float y_min = 0.f;
  float x_max = 0.f;
  float y_max = 0.f;
};

// Decodes one encoding `e` (4 floats) against its anchor:
//   yc = e0 / y_scale * ah + ay, xc = e1 / x_scale * aw + ax, h = exp(e2 / h_scale) * ah, w = exp(e3 / w_scale) * aw.
NormBox decode_box(const float* e, const Anchor& anchor, const BoxCoder& coder);

}  // namespace vision
