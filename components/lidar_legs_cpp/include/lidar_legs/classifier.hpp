// The leg classifier: AdaBoost over segment features, with OpenCV's cv::ml::Boost.
//
// Boosting suits this problem (Arras et al. 2007): each feature alone separates legs from background
// poorly, a weighted vote of shallow trees over all of them does well, and evaluation is a few hundred
// comparisons per segment. The classifier's output is the boosted sum F(x) (its margin): F > 0 votes
// "leg". For Real and Gentle AdaBoost F estimates half the log-odds (Friedman, Hastie, Tibshirani 2000),
// so score = 1 / (1 + exp(-2 F)) is a probability-like confidence in [0, 1].
//
// A model file (OpenCV FileStorage: .yml, .yml.gz, .xml, .json) holds the trained cv::ml::Boost under
// `boost`, and beside it `lidar_legs_model` with the format version, the feature names it was trained
// on and the training parameters; load() refuses a file whose features are not this build's.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/ml.hpp>

#include <array>
#include <stdexcept>
#include <string>
#include <vector>

#include "lidar_legs/features.hpp"

namespace lidar_legs {

// A model that cannot be used: missing, unreadable, corrupt, untrained, or for other features.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct BoostParams {
  // "real", "gentle" or "discrete" (cv::ml::Boost::REAL / GENTLE / DISCRETE). Gentle AdaBoost is the
  // default: it is less sensitive to mislabelled samples than Real, and automatic labels have some.
  std::string type = "gentle";
  // Number of boosting rounds (weak trees). 100 is Arras et al.'s order of magnitude; more gains little.
  int weak_count = 100;
  // Depth of each weak tree: 1 gives stumps, 2 lets a tree combine two features (e.g. width with
  // distance).
  int max_depth = 2;
  // Samples whose summed weight falls below this fraction are skipped in a round (OpenCV's speed-up);
  // 0 disables trimming.
  double weight_trim_rate = 0.95;
  // Weight of each positive (leg) sample relative to a negative one, to balance the classes: background
  // segments outnumber legs many times over. 1 = no reweighting.
  double positive_weight = 1.0;
  // Names of features the classifier must not use (held at 0 in training and prediction). Empty =
  // all; for experiments such as "are the jump distances worth it" (see the training report).
  std::vector<std::string> ignored_features;
};

class LegClassifier {
 public:
  // Trains on `features` (one row per segment) and labels (1 = leg, 0 = not a leg). Throws
  // std::invalid_argument when the sizes disagree, a label is not 0/1, a class is missing, or a feature
  // is not finite.
  static LegClassifier train(const std::vector<FeatureVector>& features, const std::vector<int>& labels,
                             const BoostParams& params = {});

  // Loads a model written by save(). Throws ModelError naming the file and what is wrong.
  static LegClassifier load(const std::string& path);

  // Writes the model (format chosen by the extension, ".gz" compresses). Throws ModelError on failure.
  void save(const std::string& path) const;

  // The boosted sum F(x) for one segment / for each segment (F > 0: leg). Evaluated by walking the
  // trained cv::ml::Boost's own trees (getRoots/getNodes/getSplits), which gives OpenCV's sum exactly
  // (tested) at a fraction of StatModel::predict's per-call cost; opencv_margin() is that call.
  double margin(const FeatureVector& features) const;
  std::vector<double> margins(const std::vector<FeatureVector>& features) const;
  double opencv_margin(const FeatureVector& features) const;

  // score = 1 / (1 + exp(-2 F)); the Detector passes F - threshold, so a detected leg scores in (0.5, 1].
  static double score_of_margin(double margin);

  // The decision threshold on the margin that training calibrated (a leg: F > threshold), saved with
  // the model. 0 (the boosted vote's own boundary) until set; the class imbalance of leg data makes a
  // calibrated one better (see `mmr lidar train`). Throws std::invalid_argument if not finite.
  double threshold() const { return threshold_; }
  void set_threshold(double threshold);

  const BoostParams& params() const { return params_; }

 private:
  LegClassifier(cv::Ptr<cv::ml::Boost> boost, BoostParams params);
  // the features with the ignored ones zeroed, as training saw them
  FeatureVector masked(const FeatureVector& features) const;
  cv::Ptr<cv::ml::Boost> boost_;
  BoostParams params_;
  std::array<bool, kFeatureCount> used_{};  // false for ignored features
  double threshold_ = 0.0;
  // The trees flattened for evaluation: node i splits on `var` at `c` (x <= c goes left, unless
  // `inversed`), or is a leaf (var < 0) worth `value`.
  struct FlatNode {
    int var = -1;
    float c = 0.0f;
    bool inversed = false;
    int left = -1, right = -1;
    double value = 0.0;
  };
  std::vector<FlatNode> nodes_;
  std::vector<int> roots_;
  void flatten();
};

}  // namespace lidar_legs
