#include "eval/reconstruction.h"

#include "eval/metrics.h"
#include "src/motion/eigen_torch.h"
#include "src/motion/features.h"
#include "src/util/error.h"

namespace ms::eval {

namespace {

// Sums of reconstruction errors over a range of frames.
struct ErrorSums {
  double joint = 0, root_relative = 0, feature = 0;
  int64_t joints = 0, features = 0;

  // Frames [first, last) of normalised features and of the joints recovered from them.
  void add(const torch::Tensor& output, const torch::Tensor& input, const motion::JointMatrix& recovered,
           const motion::JointMatrix& expected, int64_t first, int64_t last) {
    feature += (output.narrow(0, first, last - first) - input.narrow(0, first, last - first)).abs().sum().item<double>();
    features += (last - first) * input.size(1);
    for (int64_t f = first; f < last; ++f) {
      const Eigen::Vector3f root_error = recovered.row(f).segment<3>(0) - expected.row(f).segment<3>(0);
      for (int j = 0; j < motion::kJoints; ++j) {
        const Eigen::Vector3f error = recovered.row(f).segment<3>(3 * j) - expected.row(f).segment<3>(3 * j);
        joint += error.norm();
        root_relative += (error - root_error).norm();
        ++joints;
      }
    }
  }
};

}  // namespace

std::map<std::string, double> reconstruction_metrics(model::Tokenizer& tokenizer, const data::MotionDataset& dataset,
                                                     const data::Normalizer& normalizer,
                                                     const std::vector<data::TrainingItem>& items,
                                                     const c10::Device& device) {
  torch::NoGradGuard no_grad;
  const bool was_training = tokenizer->is_training();
  tokenizer->eval();
  const int64_t per_token = tokenizer->options.frames_per_token();
  const int64_t join_radius = kJoinRadiusTokens * per_token;
  ErrorSums whole, join;
  for (const auto& item : items) {
    const motion::FeatureMatrix raw = data::item_features(dataset, item);
    const int64_t frames = raw.rows() / per_token * per_token;
    if (frames == 0) continue;
    const motion::FeatureMatrix truth = raw.topRows(frames);
    const motion::JointMatrix expected = motion::recover_joints(truth);
    const torch::Tensor input = to_tensor(normalizer.normalize(truth)).unsqueeze(0).to(device);
    const auto decode = [&](const torch::Tensor& tokens) {
      torch::Tensor output = tokenizer->detokenize(tokens).squeeze(0);
      return std::make_pair(output, motion::recover_joints(normalizer.denormalize(to_feature_matrix(output))));
    };
    const auto [output, recovered] = decode(tokenizer->tokenize(input));
    whole.add(output, input.squeeze(0), recovered, expected, 0, frames);
    // A segment join as streaming makes it: head and tail tokenised independently (each
    // with a fresh encoder state), decoded as one continuous stream.
    const int64_t tokens = frames / per_token;
    if (tokens < 2 * kJoinRadiusTokens) continue;
    const int64_t split = tokens / 2 * per_token;
    const torch::Tensor halves = torch::cat({tokenizer->tokenize(input.narrow(1, 0, split)),
                                             tokenizer->tokenize(input.narrow(1, split, frames - split))}, 2);
    const auto [joined, joined_joints] = decode(halves);
    join.add(joined, input.squeeze(0), joined_joints, expected, split - join_radius, split + join_radius);
  }
  if (was_training) tokenizer->train();
  if (whole.joints == 0) throw DataError("no clip long enough to evaluate reconstruction");
  std::map<std::string, double> metrics = {
      {"mpjpe_mm", 1000.0 * whole.joint / static_cast<double>(whole.joints)},
      {"root_relative_mpjpe_mm", 1000.0 * whole.root_relative / static_cast<double>(whole.joints)},
      {"feature_l1", whole.feature / static_cast<double>(whole.features)},
      {"clips", static_cast<double>(items.size())}};
  if (join.joints > 0) {
    metrics["join_root_relative_mpjpe_mm"] = 1000.0 * join.root_relative / static_cast<double>(join.joints);
    metrics["join_feature_l1"] = join.feature / static_cast<double>(join.features);
  }
  return metrics;
}

double round_trip_fid(model::Tokenizer& tokenizer, TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                      const data::Normalizer& normalizer, const std::vector<data::TrainingItem>& items,
                      int64_t max_frames, const c10::Device& device) {
  torch::InferenceMode inference;
  const int64_t per_token = tokenizer->options.frames_per_token();
  std::vector<motion::FeatureMatrix> real, reconstructed;
  for (const auto& item : items) {
    const motion::FeatureMatrix features = data::item_features(dataset, item);
    real.push_back(features.topRows(std::min<int64_t>(features.rows(), max_frames) / per_token * per_token));
    const torch::Tensor x = to_tensor(normalizer.normalize(real.back())).unsqueeze(0).to(device);
    reconstructed.push_back(normalizer.denormalize(to_feature_matrix(tokenizer->forward(x).reconstruction[0])));
  }
  return frechet_distance(evaluator.embed_motions(reconstructed), evaluator.embed_motions(real));
}

}  // namespace ms::eval
