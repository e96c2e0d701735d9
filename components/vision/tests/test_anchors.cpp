#include <gtest/gtest.h>

#include <cmath>

#include "vision/anchors.hpp"

using namespace vision;

TEST(Anchors, MediaPipeOidV4LayoutGives1917) {
  const auto a = generate_anchors(AnchorOptions{});
  // 19x19x3 + 10x10x6 + 5x5x6 + 3x3x6 + 2x2x6 + 1x1x6
  ASSERT_EQ(a.size(), 1917u);
  // first cell of the lowest layer: scale 0.1 at ratio 1, then scale 0.2 at ratios 2 and 0.5
  EXPECT_FLOAT_EQ(a[0].x_center, 0.5f / 19.f);
  EXPECT_FLOAT_EQ(a[0].y_center, 0.5f / 19.f);
  EXPECT_FLOAT_EQ(a[0].width, 0.1f);
  EXPECT_NEAR(a[1].width, 0.2 * std::sqrt(2.0), 1e-6);
  EXPECT_NEAR(a[1].height, 0.2 / std::sqrt(2.0), 1e-6);
  EXPECT_NEAR(a[2].width, 0.2 * std::sqrt(0.5), 1e-6);
  // the single cell of the last layer: centre of the image; its interpolated anchor at sqrt(0.95 * 1)
  EXPECT_FLOAT_EQ(a.back().x_center, 0.5f);
  EXPECT_NEAR(a.back().width, std::sqrt(0.95), 1e-6);
  // the second layer starts after 1083 anchors, on a 10x10 grid at scale 0.2 + 0.75 / 5
  EXPECT_FLOAT_EQ(a[1083].x_center, 0.05f);
  EXPECT_NEAR(a[1083].width, 0.35, 1e-6);
}

TEST(Anchors, RejectsUnusableOptions) {
  AnchorOptions o;
  o.strides.clear();
  EXPECT_THROW(generate_anchors(o), std::invalid_argument);
  o = AnchorOptions{};
  o.strides[2] = 0;
  EXPECT_THROW(generate_anchors(o), std::invalid_argument);
  o = AnchorOptions{};
  o.max_scale = 1.5;
  EXPECT_THROW(generate_anchors(o), std::invalid_argument);
}

TEST(Anchors, DecodeAppliesTheBoxCoder) {
  const Anchor anchor{0.5f, 0.4f, 0.2f, 0.1f};
  const float zero[4] = {0.f, 0.f, 0.f, 0.f};
  const NormBox same = decode_box(zero, anchor, BoxCoder{});
  EXPECT_NEAR(same.x_min, 0.4, 1e-6);
  EXPECT_NEAR(same.x_max, 0.6, 1e-6);
  EXPECT_NEAR(same.y_min, 0.35, 1e-6);
  EXPECT_NEAR(same.y_max, 0.45, 1e-6);
  // yc moves by 1 anchor height for e0 = 10; h doubles for e2 = 5 ln 2
  const float e[4] = {10.f, -10.f, static_cast<float>(5.0 * std::log(2.0)), 0.f};
  const NormBox moved = decode_box(e, anchor, BoxCoder{});
  EXPECT_NEAR(0.5 * (moved.y_min + moved.y_max), 0.5, 1e-6);
  EXPECT_NEAR(moved.y_max - moved.y_min, 0.2, 1e-6);
  EXPECT_NEAR(0.5 * (moved.x_min + moved.x_max), 0.3, 1e-6);
}
