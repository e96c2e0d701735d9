#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include "lidar_legs/classifier.hpp"
#include "lidar_legs/detector.hpp"
#include "lidar_legs/persons.hpp"

using namespace lidar_legs;

namespace {

std::string tmp_path(const std::string& name) { return std::string(LIDAR_LEGS_TEST_TMP) + "/" + name; }

// A scan of 720 half-degree beams over 360 degrees minus one beam... kept simple: a 270-degree scanner
// with 768 beams (the leg_tracker data's geometry) looking at a room wall 4 m away.
Scan room_scan() {
  Scan s;
  s.ranges.assign(768, 4.0f);
  s.angle_min = -2.3562;
  s.angle_increment = 0.006136;
  s.range_min = 0.05;
  s.range_max = 11.0;
  return s;
}

// Ray-casts a circle of radius r at (cx, cy) into the scan.
void add_circle(Scan& s, double cx, double cy, double r) {
  for (std::size_t i = 0; i < s.ranges.size(); ++i) {
    const double a = s.angle_min + static_cast<double>(i) * s.angle_increment;
    const double dx = std::cos(a), dy = std::sin(a);
    const double b = dx * cx + dy * cy;
    const double disc = b * b - (cx * cx + cy * cy - r * r);
    if (disc < 0.0) continue;
    const double t = b - std::sqrt(disc);
    if (t > 0.0 && t < s.ranges[i]) s.ranges[i] = static_cast<float>(t);
  }
}

// A toy training set: features of ray-cast circles of leg size (positives) and of wall pieces and thin
// poles (negatives), at assorted distances, with range noise.
void toy_set(std::vector<FeatureVector>& x, std::vector<int>& y) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> dist(0.8, 3.5), bearing(-1.2, 1.2), leg_r(0.05, 0.09);
  std::normal_distribution<double> noise(0.0, 0.005);
  for (int k = 0; k < 150; ++k) {
    Scan s = room_scan();
    const double d = dist(rng), b = bearing(rng);
    add_circle(s, d * std::cos(b), d * std::sin(b), leg_r(rng));
    add_circle(s, (d + 0.3) * std::cos(b + 0.6), (d + 0.3) * std::sin(b + 0.6), 0.015);  // a thin pole
    for (float& r : s.ranges) r += static_cast<float>(noise(rng));
    const auto segs = segment_scan(s);
    for (const Segment& seg : segs) {
      const SegmentGeometry g = segment_geometry(seg);
      const bool is_leg = std::hypot(g.cx - d * std::cos(b), g.cy - d * std::sin(b)) < 0.15;
      x.push_back(compute_features(seg));
      y.push_back(is_leg ? 1 : 0);
    }
  }
}

}  // namespace

TEST(Classifier, TrainsSavesLoadsAndSeparatesToyLegs) {
  std::vector<FeatureVector> x;
  std::vector<int> y;
  toy_set(x, y);
  BoostParams p;
  p.weak_count = 20;
  const LegClassifier c = LegClassifier::train(x, y, p);
  std::size_t correct = 0;
  for (std::size_t i = 0; i < x.size(); ++i) correct += (c.margin(x[i]) > 0.0) == (y[i] == 1);
  EXPECT_GT(static_cast<double>(correct) / static_cast<double>(x.size()), 0.97);

  const std::string path = tmp_path("toy_model.yml.gz");
  c.save(path);
  const LegClassifier back = LegClassifier::load(path);
  EXPECT_EQ(back.params().type, "gentle");
  EXPECT_EQ(back.params().weak_count, 20);
  for (std::size_t i = 0; i < x.size(); i += 17) EXPECT_DOUBLE_EQ(back.margin(x[i]), c.margin(x[i]));
  EXPECT_NEAR(LegClassifier::score_of_margin(0.0), 0.5, 1e-12);
  EXPECT_GT(LegClassifier::score_of_margin(1.0), 0.85);

  // and the detector finds one leg in a fresh scan, with its person
  const Detector det(back, DetectorParams{});
  Scan s = room_scan();
  add_circle(s, 2.0, 0.5, 0.07);
  const Detection d = det.detect(s);
  ASSERT_EQ(d.legs.size(), 1u);
  EXPECT_NEAR(d.legs[0].x, 2.0 - 0.07 * 2.0 / M_PI, 0.03);  // the centroid of the near half
  EXPECT_NEAR(d.legs[0].y, 0.5, 0.05);
  ASSERT_EQ(d.persons.size(), 1u);
  EXPECT_EQ(d.persons[0].leg_b, -1);

  // the score is relative to the threshold: a threshold just below the leg's margin gives it a score
  // just above 0.5, however negative that threshold is
  DetectorParams low;
  low.margin_threshold = d.legs[0].margin - 0.01;
  const Detection dl = Detector(back, low).detect(s);
  ASSERT_EQ(dl.legs.size(), 1u);
  EXPECT_NEAR(dl.legs[0].score, LegClassifier::score_of_margin(0.01), 1e-12);
  EXPECT_GT(dl.legs[0].score, 0.5);
}

TEST(Classifier, TrainingRejectsBadInput) {
  std::vector<FeatureVector> x(4, FeatureVector{});
  EXPECT_THROW(LegClassifier::train(x, {0, 1, 0}), std::invalid_argument);      // sizes
  EXPECT_THROW(LegClassifier::train(x, {0, 0, 0, 0}), std::invalid_argument);   // one class
  EXPECT_THROW(LegClassifier::train(x, {0, 2, 0, 1}), std::invalid_argument);   // label
  x[1][kWidth] = std::nanf("");
  EXPECT_THROW(LegClassifier::train(x, {0, 1, 0, 1}), std::invalid_argument);   // NaN
  BoostParams p;
  p.type = "adaptive";
  EXPECT_THROW(LegClassifier::train(std::vector<FeatureVector>(4, FeatureVector{}), {0, 1, 0, 1}, p),
               std::invalid_argument);
}

namespace {

std::string load_error(const std::string& path) {
  try {
    LegClassifier::load(path);
  } catch (const ModelError& e) {
    return e.what();
  }
  return "";
}

void write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

}  // namespace

TEST(Classifier, BadModelFilesGiveClearErrors) {
  EXPECT_NE(load_error(tmp_path("no_such_model.yml")).find("not found"), std::string::npos);

  const std::string corrupt = tmp_path("corrupt.yml");
  write(corrupt, "%YAML:1.0\nlidar_legs_model: { format: 1, features: [ \"num_po\n");
  EXPECT_NE(load_error(corrupt).find("corrupt"), std::string::npos) << load_error(corrupt);

  const std::string other = tmp_path("other.yml");
  write(other, "%YAML:1.0\n---\nsomething: 3\n");
  EXPECT_NE(load_error(other).find("not a leg model"), std::string::npos) << load_error(other);

  const std::string wrong_features = tmp_path("wrong_features.yml");
  write(wrong_features, "%YAML:1.0\n---\nlidar_legs_model:\n  format: 1\n  features: [ a, b ]\n");
  EXPECT_NE(load_error(wrong_features).find("retrain"), std::string::npos) << load_error(wrong_features);

  std::string names;
  for (const char* n : kFeatureNames) names += std::string(names.empty() ? "" : ", ") + n;
  const std::string untrained = tmp_path("untrained.yml");
  write(untrained, "%YAML:1.0\n---\nlidar_legs_model:\n  format: 1\n  features: [ " + names +
                       " ]\n  type: gentle\nboost:\n  format: 3\n");
  const std::string err = load_error(untrained);
  EXPECT_TRUE(err.find("no trained model") != std::string::npos || err.find("corrupt") != std::string::npos)
      << err;

  const std::string future = tmp_path("future.yml");
  write(future, "%YAML:1.0\n---\nlidar_legs_model:\n  format: 9\n");
  EXPECT_NE(load_error(future).find("format 9"), std::string::npos) << load_error(future);
}

TEST(Persons, PairsCloseLegsAndKeepsLoneOnes) {
  std::vector<Leg> legs(3);
  legs[0].x = 1.0, legs[0].y = 0.0, legs[0].score = 0.9;
  legs[1].x = 1.0, legs[1].y = 0.3, legs[1].score = 0.7;
  legs[2].x = 3.0, legs[2].y = 0.0, legs[2].score = 0.6;
  const auto persons = pair_legs(legs);
  ASSERT_EQ(persons.size(), 2u);
  EXPECT_NEAR(persons[0].x, 1.0, 1e-12);
  EXPECT_NEAR(persons[0].y, 0.15, 1e-12);
  EXPECT_NEAR(persons[0].score, 0.8, 1e-12);
  EXPECT_NEAR(persons[0].ey, 0.15, 1e-12);
  EXPECT_NEAR(persons[0].ex, 0.05, 1e-12);  // the floor
  EXPECT_EQ(persons[1].leg_a, 2);
  EXPECT_EQ(persons[1].leg_b, -1);
  EXPECT_GT(persons[1].ex, persons[0].ex);  // a lone leg's person is less certain
  EXPECT_NEAR(persons[1].ex, 0.25, 1e-12);
}

TEST(Persons, ClosestPairsFirst) {
  // a - b 0.5 m, b - c 0.2 m: b goes with c, a stays alone
  std::vector<Leg> legs(3);
  legs[0].y = 0.0, legs[1].y = 0.5, legs[2].y = 0.7;
  const auto persons = pair_legs(legs);
  ASSERT_EQ(persons.size(), 2u);
  EXPECT_EQ(persons[0].leg_a, 1);
  EXPECT_EQ(persons[0].leg_b, 2);
  EXPECT_EQ(persons[1].leg_a, 0);
  PersonParams p;
  p.max_pair_distance = -1.0;
  EXPECT_THROW(pair_legs(legs, p), std::invalid_argument);
}

TEST(Classifier, MarginIsTheBoostedSumNotTheClass) {
  std::vector<FeatureVector> x;
  std::vector<int> y;
  toy_set(x, y);
  // some wrong labels, so that no single split separates the set (one feature can separate the clean
  // toy set, and then every tree is the same split and the sum takes two values only)
  for (std::size_t i = 0; i < y.size(); i += 9) y[i] = 1 - y[i];
  BoostParams p;
  p.weak_count = 10;
  const LegClassifier c = LegClassifier::train(x, y, p);
  std::vector<double> m = c.margins(x);
  std::sort(m.begin(), m.end());
  const auto distinct = std::unique(m.begin(), m.end()) - m.begin();
  EXPECT_GT(distinct, 5);  // a sum of 10 trees takes many values; a class index only 0 and 1
  EXPECT_LT(m.front(), 0.0);
  EXPECT_GT(m.back(), 0.0);
}

TEST(Classifier, CalibratedThresholdIsSavedAndUsedByDefault) {
  std::vector<FeatureVector> x;
  std::vector<int> y;
  toy_set(x, y);
  BoostParams p;
  p.weak_count = 10;
  LegClassifier c = LegClassifier::train(x, y, p);
  EXPECT_DOUBLE_EQ(c.threshold(), 0.0);
  EXPECT_THROW(c.set_threshold(std::nan("")), std::invalid_argument);
  c.set_threshold(1e6);  // nothing is a leg above this
  const std::string path = tmp_path("threshold_model.yml");
  c.save(path);
  const LegClassifier back = LegClassifier::load(path);
  EXPECT_DOUBLE_EQ(back.threshold(), 1e6);
  Scan s = room_scan();
  add_circle(s, 2.0, 0.5, 0.07);
  EXPECT_TRUE(Detector(back, DetectorParams{}).detect(s).legs.empty());
  DetectorParams explicit_threshold;
  explicit_threshold.margin_threshold = 0.0;
  EXPECT_EQ(Detector(back, explicit_threshold).detect(s).legs.size(), 1u);
}

TEST(Classifier, BatchMarginsEqualOneByOne) {
  std::vector<FeatureVector> x;
  std::vector<int> y;
  toy_set(x, y);
  BoostParams p;
  p.weak_count = 10;
  p.ignored_features = {"width"};
  const LegClassifier c = LegClassifier::train(x, y, p);
  const std::vector<double> batch = c.margins(x);
  ASSERT_EQ(batch.size(), x.size());
  for (std::size_t i = 0; i < x.size(); i += 7) EXPECT_DOUBLE_EQ(batch[i], c.margin(x[i]));
  EXPECT_TRUE(c.margins({}).empty());
}

TEST(Classifier, TreeWalkGivesOpenCVsSumExactly) {
  std::vector<FeatureVector> x;
  std::vector<int> y;
  toy_set(x, y);
  for (const std::string type : {"gentle", "real", "discrete"}) {
    BoostParams p;
    p.type = type;
    p.weak_count = 30;
    p.max_depth = 4;
    const LegClassifier c = LegClassifier::train(x, y, p);
    for (std::size_t i = 0; i < x.size(); ++i) {
      ASSERT_NEAR(c.margin(x[i]), c.opencv_margin(x[i]), 1e-4 * (1.0 + std::fabs(c.opencv_margin(x[i]))))
          << type << " row " << i;
    }
    const std::string path = tmp_path("walk_" + type + ".yml.gz");
    c.save(path);
    const LegClassifier back = LegClassifier::load(path);
    for (std::size_t i = 0; i < x.size(); i += 5) ASSERT_NEAR(back.margin(x[i]), c.margin(x[i]), 1e-5);
  }
}
