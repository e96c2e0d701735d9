#include "vision/anchors.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace vision {
namespace {

double layer_scale(double min_scale, double max_scale, std::size_t index, std::size_t count) {
  if (count == 1) return 0.5 * (min_scale + max_scale);
  return min_scale + (max_scale - min_scale) * static_cast<double>(index) / static_cast<double>(count - 1);
}

void check(const AnchorOptions& o) {
  if (o.strides.empty()) throw std::invalid_argument("anchors: no strides");
  for (int s : o.strides)
    if (s <= 0) throw std::invalid_argument("anchors: stride " + std::to_string(s) + " is not positive");
  if (o.input_width <= 0 || o.input_height <= 0) throw std::invalid_argument("anchors: input size must be positive");
  if (!(o.min_scale > 0.0 && o.min_scale <= 1.0 && o.max_scale > 0.0 && o.max_scale <= 1.0))
    throw std::invalid_argument("anchors: min_scale and max_scale must lie in (0, 1]");
  for (double r : o.aspect_ratios)
    if (!(r > 0.0)) throw std::invalid_argument("anchors: aspect ratio " + std::to_string(r) + " is not positive");
}

}  // namespace

std::vector<Anchor> generate_anchors(const AnchorOptions& o) {
  check(o);
  std::vector<Anchor> anchors;
  const std::size_t num_layers = o.strides.size();
  std::size_t layer = 0;
  while (layer < num_layers) {
    std::vector<double> ratios;
    std::vector<double> scales;
    std::size_t last = layer;
    while (last < num_layers && o.strides[last] == o.strides[layer]) {
      const double scale = layer_scale(o.min_scale, o.max_scale, last, num_layers);
      if (last == 0 && o.reduce_boxes_in_lowest_layer) {
        ratios.insert(ratios.end(), {1.0, 2.0, 0.5});
        scales.insert(scales.end(), {0.1, scale, scale});
      } else {
        for (double r : o.aspect_ratios) {
          ratios.push_back(r);
          scales.push_back(scale);
        }
        if (o.interpolated_scale_aspect_ratio > 0.0) {
          const double next = last == num_layers - 1 ? 1.0 : layer_scale(o.min_scale, o.max_scale, last + 1, num_layers);
          scales.push_back(std::sqrt(scale * next));
          ratios.push_back(o.interpolated_scale_aspect_ratio);
        }
      }
      ++last;
    }
    std::vector<double> widths;
    std::vector<double> heights;
    for (std::size_t i = 0; i < ratios.size(); ++i) {
      const double root = std::sqrt(ratios[i]);
      heights.push_back(scales[i] / root);
      widths.push_back(scales[i] * root);
    }
    const int stride = o.strides[layer];
    const int rows = (o.input_height + stride - 1) / stride;
    const int cols = (o.input_width + stride - 1) / stride;
    for (int y = 0; y < rows; ++y) {
      for (int x = 0; x < cols; ++x) {
        for (std::size_t k = 0; k < widths.size(); ++k) {
          Anchor a;
          a.x_center = static_cast<float>((x + o.anchor_offset_x) / cols);
          a.y_center = static_cast<float>((y + o.anchor_offset_y) / rows);
          a.width = o.fixed_anchor_size ? 1.f : static_cast<float>(widths[k]);
          a.height = o.fixed_anchor_size ? 1.f : static_cast<float>(heights[k]);
          anchors.push_back(a);
        }
      }
    }
    layer = last;
  }
  return anchors;
}

NormBox decode_box(const float* e, const Anchor& a, const BoxCoder& c) {
  const double dy = c.yx_order ? e[0] : e[1];
  const double dx = c.yx_order ? e[1] : e[0];
  const double dh = c.yx_order ? e[2] : e[3];
  const double dw = c.yx_order ? e[3] : e[2];
  const double yc = dy / c.y_scale * a.height + a.y_center;
  const double xc = dx / c.x_scale * a.width + a.x_center;
  const double h = std::exp(dh / c.h_scale) * a.height;
  const double w = std::exp(dw / c.w_scale) * a.width;
  return NormBox{static_cast<float>(xc - 0.5 * w), static_cast<float>(yc - 0.5 * h), static_cast<float>(xc + 0.5 * w),
                 static_cast<float>(yc + 0.5 * h)};
}

}  // namespace vision
