#include "lidar_legs/classifier.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <utility>

namespace lidar_legs {

namespace {

constexpr int kModelFormat = 1;

int boost_type_of(const std::string& name) {
  if (name == "real") return cv::ml::Boost::REAL;
  if (name == "gentle") return cv::ml::Boost::GENTLE;
  if (name == "discrete") return cv::ml::Boost::DISCRETE;
  throw std::invalid_argument("classifier: boost type '" + name + "' is not one of real, gentle, discrete");
}

cv::Mat to_mat(const std::vector<FeatureVector>& features) {
  cv::Mat m(static_cast<int>(features.size()), static_cast<int>(kFeatureCount), CV_32F);
  for (std::size_t i = 0; i < features.size(); ++i) {
    std::copy(features[i].begin(), features[i].end(), m.ptr<float>(static_cast<int>(i)));
  }
  return m;
}

std::array<bool, kFeatureCount> used_mask(const std::vector<std::string>& ignored) {
  std::array<bool, kFeatureCount> used{};
  used.fill(true);
  for (const std::string& name : ignored) {
    const auto it = std::find(kFeatureNames.begin(), kFeatureNames.end(), name);
    if (it == kFeatureNames.end()) {
      throw std::invalid_argument("classifier: ignored feature '" + name + "' is not a feature name");
    }
    used[static_cast<std::size_t>(it - kFeatureNames.begin())] = false;
  }
  return used;
}

}  // namespace

LegClassifier::LegClassifier(cv::Ptr<cv::ml::Boost> boost, BoostParams params)
    : boost_(std::move(boost)), params_(std::move(params)), used_(used_mask(params_.ignored_features)) {
  flatten();
}

void LegClassifier::flatten() {
  const std::vector<cv::ml::DTrees::Node>& nodes = boost_->getNodes();
  const std::vector<cv::ml::DTrees::Split>& splits = boost_->getSplits();
  nodes_.assign(nodes.size(), FlatNode{});
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    FlatNode& f = nodes_[i];
    f.value = nodes[i].value;
    f.left = nodes[i].left;
    f.right = nodes[i].right;
    if (nodes[i].split < 0) continue;
    const cv::ml::DTrees::Split& sp = splits.at(static_cast<std::size_t>(nodes[i].split));
    // every feature is trained as VAR_ORDERED (train()), so every split is a threshold on one feature
    if (sp.varIdx < 0 || sp.varIdx >= static_cast<int>(kFeatureCount)) {
      throw ModelError("leg model: a tree splits on variable " + std::to_string(sp.varIdx) + ", not a feature");
    }
    f.var = sp.varIdx;
    f.c = sp.c;
    f.inversed = sp.inversed;
  }
  roots_ = boost_->getRoots();
}

LegClassifier LegClassifier::train(const std::vector<FeatureVector>& features, const std::vector<int>& labels,
                                   const BoostParams& params) {
  if (features.size() != labels.size()) {
    throw std::invalid_argument("classifier: " + std::to_string(features.size()) + " feature rows but " +
                                std::to_string(labels.size()) + " labels");
  }
  std::size_t positives = 0;
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] != 0 && labels[i] != 1) {
      throw std::invalid_argument("classifier: label " + std::to_string(labels[i]) + " at row " +
                                  std::to_string(i) + " is not 0 or 1");
    }
    positives += static_cast<std::size_t>(labels[i]);
    for (std::size_t k = 0; k < kFeatureCount; ++k) {
      if (!std::isfinite(features[i][k])) {
        throw std::invalid_argument("classifier: feature " + std::string(kFeatureNames[k]) + " of row " +
                                    std::to_string(i) + " is not finite");
      }
    }
  }
  if (positives == 0 || positives == labels.size()) {
    throw std::invalid_argument("classifier: training needs both legs (1) and non-legs (0)");
  }
  if (params.weak_count < 1 || params.max_depth < 1 || params.weight_trim_rate < 0.0 ||
      params.weight_trim_rate > 1.0 || !(params.positive_weight > 0.0)) {
    throw std::invalid_argument(
        "classifier: need weak_count >= 1, max_depth >= 1, 0 <= weight_trim_rate <= 1, positive_weight > 0");
  }
  cv::Ptr<cv::ml::Boost> boost = cv::ml::Boost::create();
  boost->setBoostType(boost_type_of(params.type));
  boost->setWeakCount(params.weak_count);
  boost->setMaxDepth(params.max_depth);
  boost->setWeightTrimRate(params.weight_trim_rate);
  boost->setUseSurrogates(false);
  boost->setMinSampleCount(2);
  boost->setCVFolds(0);  // no pruning of the weak trees: they are shallow already

  const std::array<bool, kFeatureCount> used = used_mask(params.ignored_features);
  cv::Mat samples = to_mat(features);
  for (std::size_t k = 0; k < kFeatureCount; ++k) {
    if (!used[k]) samples.col(static_cast<int>(k)).setTo(0.0f);
  }
  cv::Mat responses(static_cast<int>(labels.size()), 1, CV_32S);
  cv::Mat weights(static_cast<int>(labels.size()), 1, CV_32F);
  for (std::size_t i = 0; i < labels.size(); ++i) {
    responses.at<int>(static_cast<int>(i)) = labels[i];
    weights.at<float>(static_cast<int>(i)) = labels[i] == 1 ? static_cast<float>(params.positive_weight) : 1.0f;
  }
  cv::Mat var_type(static_cast<int>(kFeatureCount) + 1, 1, CV_8U, cv::Scalar(cv::ml::VAR_ORDERED));
  var_type.at<uchar>(static_cast<int>(kFeatureCount)) = cv::ml::VAR_CATEGORICAL;
  cv::Ptr<cv::ml::TrainData> data =
      cv::ml::TrainData::create(samples, cv::ml::ROW_SAMPLE, responses, cv::noArray(), cv::noArray(), weights,
                                var_type);
  if (!boost->train(data)) throw std::runtime_error("classifier: cv::ml::Boost training failed");
  return LegClassifier(boost, params);
}

LegClassifier LegClassifier::load(const std::string& path) {
  if (!std::ifstream(path).good()) throw ModelError("leg model '" + path + "': file not found or unreadable");
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) throw ModelError("leg model '" + path + "': cannot open");
  } catch (const cv::Exception& e) {
    throw ModelError("leg model '" + path + "': corrupt file (" + e.msg + ")");
  }
  const cv::FileNode meta = fs["lidar_legs_model"];
  if (meta.empty() || !meta.isMap()) {
    throw ModelError("leg model '" + path + "': no 'lidar_legs_model' section (not a leg model file)");
  }
  if (static_cast<int>(meta["format"]) != kModelFormat) {
    throw ModelError("leg model '" + path + "': format " + std::to_string(static_cast<int>(meta["format"])) +
                     ", this build reads format " + std::to_string(kModelFormat));
  }
  std::vector<std::string> names;
  meta["features"] >> names;
  std::vector<std::string> expected(kFeatureNames.begin(), kFeatureNames.end());
  if (names != expected) {
    throw ModelError("leg model '" + path + "': trained on " + std::to_string(names.size()) +
                     " features that are not this build's " + std::to_string(expected.size()) +
                     " (retrain with `mmr lidar train`)");
  }
  BoostParams params;
  meta["type"] >> params.type;
  params.weak_count = static_cast<int>(meta["weak_count"]);
  params.max_depth = static_cast<int>(meta["max_depth"]);
  params.weight_trim_rate = static_cast<double>(meta["weight_trim_rate"]);
  params.positive_weight = static_cast<double>(meta["positive_weight"]);
  meta["ignored_features"] >> params.ignored_features;
  cv::Ptr<cv::ml::Boost> boost = cv::ml::Boost::create();
  try {
    const cv::FileNode node = fs["boost"];
    if (node.empty()) throw ModelError("leg model '" + path + "': no 'boost' section");
    boost->read(node);
  } catch (const cv::Exception& e) {
    throw ModelError("leg model '" + path + "': corrupt boost section (" + e.msg + ")");
  }
  if (!boost->isTrained() || boost->getVarCount() != static_cast<int>(kFeatureCount)) {
    throw ModelError("leg model '" + path + "': the boost section holds no trained model for " +
                     std::to_string(kFeatureCount) + " features");
  }
  const double threshold = meta["threshold"].empty() ? 0.0 : static_cast<double>(meta["threshold"]);
  if (!std::isfinite(threshold)) throw ModelError("leg model '" + path + "': threshold is not finite");
  try {
    LegClassifier c(boost, params);
    c.threshold_ = threshold;
    return c;
  } catch (const std::invalid_argument& e) {
    throw ModelError("leg model '" + path + "': " + e.what());
  }
}

void LegClassifier::save(const std::string& path) const {
  try {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) throw ModelError("leg model '" + path + "': cannot write");
    fs << "lidar_legs_model" << "{";
    fs << "format" << kModelFormat;
    fs << "features" << "[";
    for (const char* name : kFeatureNames) fs << name;
    fs << "]";
    fs << "type" << params_.type << "weak_count" << params_.weak_count << "max_depth" << params_.max_depth
       << "weight_trim_rate" << params_.weight_trim_rate << "positive_weight" << params_.positive_weight;
    fs << "threshold" << threshold_;
    fs << "ignored_features" << "[";
    for (const std::string& name : params_.ignored_features) fs << name;
    fs << "]";
    fs << "}";
    fs << "boost" << "{";
    boost_->write(fs);
    fs << "}";
    fs.release();
  } catch (const cv::Exception& e) {
    throw ModelError("leg model '" + path + "': cannot write (" + e.msg + ")");
  }
}

FeatureVector LegClassifier::masked(const FeatureVector& features) const {
  FeatureVector x = features;
  for (std::size_t k = 0; k < kFeatureCount; ++k) {
    if (!used_[k]) x[k] = 0.0f;
  }
  return x;
}

double LegClassifier::margin(const FeatureVector& features) const {
  const FeatureVector x = masked(features);
  double sum = 0.0;
  for (int root : roots_) {
    int n = root;
    while (nodes_[static_cast<std::size_t>(n)].var >= 0) {
      const FlatNode& node = nodes_[static_cast<std::size_t>(n)];
      const bool left = (x[static_cast<std::size_t>(node.var)] <= node.c) != node.inversed;
      n = left ? node.left : node.right;
    }
    sum += nodes_[static_cast<std::size_t>(n)].value;
  }
  return sum;
}

double LegClassifier::opencv_margin(const FeatureVector& features) const {
  FeatureVector x = masked(features);
  const cv::Mat row(1, static_cast<int>(kFeatureCount), CV_32F, x.data());
  // PREDICT_SUM as well as RAW_OUTPUT: with RAW_OUTPUT alone OpenCV returns the class index, not the sum.
  return static_cast<double>(
      boost_->predict(row, cv::noArray(), cv::ml::StatModel::RAW_OUTPUT | cv::ml::DTrees::PREDICT_SUM));
}

std::vector<double> LegClassifier::margins(const std::vector<FeatureVector>& features) const {
  std::vector<double> out(features.size());
  for (std::size_t i = 0; i < features.size(); ++i) out[i] = margin(features[i]);
  return out;
}

double LegClassifier::score_of_margin(double margin) { return 1.0 / (1.0 + std::exp(-2.0 * margin)); }

void LegClassifier::set_threshold(double threshold) {
  if (!std::isfinite(threshold)) throw std::invalid_argument("classifier: threshold must be finite");
  threshold_ = threshold;
}

}  // namespace lidar_legs
