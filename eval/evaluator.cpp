#include "eval/evaluator.h"

#include <nlohmann/json.hpp>

#include <algorithm>

#include "eval/metrics.h"
#include "eval/t2m_weights.h"
#include "src/data/packed.h"
#include "src/motion/eigen_torch.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"
#include "src/util/stopwatch.h"
#include "src/runtime/checkpoint.h"

namespace ms::eval {

namespace fs = std::filesystem;

namespace {

// Motions or texts embedded at once. Each recurrent step multiplies that many rows at most,
// and OpenBLAS's float32 product runs faster at 256 rows than at 64. No embedding depends
// on its batch.
constexpr int64_t kEmbedBatch = 256;
constexpr int64_t kT2mMaxMotionLength = 196;  // HumanML3D's max_motion_length

// `embed` (a batch of items -> its embeddings) over consecutive batches of kEmbedBatch
// items, in eval mode without autograd; the seconds it took are added to `seconds`.
template <typename Item, typename EmbedBatch>
Eigen::MatrixXd embed_in_batches(Evaluator& model, const std::vector<Item>& items, double& seconds,
                                 const EmbedBatch& embed) {
  const auto start = std::chrono::steady_clock::now();
  torch::InferenceMode inference;
  model->eval();
  std::vector<torch::Tensor> parts;
  for (size_t first = 0; first < items.size(); first += kEmbedBatch)
    parts.push_back(embed(std::vector<Item>(items.begin() + first, items.begin() + std::min(items.size(), first + kEmbedBatch))));
  Eigen::MatrixXd embeddings = to_embeddings(torch::cat(parts));
  seconds += seconds_since(start);
  return embeddings;
}

void write_words(const fs::path& path, const std::vector<std::string>& words) {
  write_file_atomic(path, [&](std::ostream& out) { out << nlohmann::json(words).dump() << "\n"; });
}

// The network sizes, kept beside the weights so any run can load the evaluator.
void write_sizes(const fs::path& path, const EvaluatorOptions& o) {
  const nlohmann::json j = {{"movement_width", o.movement_width()}, {"text_hidden", o.text_hidden()},
                            {"motion_hidden", o.motion_hidden()}, {"embedding_dim", o.embedding_dim()}};
  write_file_atomic(path, [&](std::ostream& out) { out << j.dump(1) << "\n"; });
}

EvaluatorOptions read_sizes(const fs::path& path) {
  try {
    const auto j = nlohmann::json::parse(read_file(path));
    return EvaluatorOptions()
        .movement_width(j.at("movement_width").get<int64_t>())
        .text_hidden(j.at("text_hidden").get<int64_t>())
        .motion_hidden(j.at("motion_hidden").get<int64_t>())
        .embedding_dim(j.at("embedding_dim").get<int64_t>());
  } catch (const nlohmann::json::exception& e) {
    throw DataError(path.string() + ": not the evaluator's sizes (" + e.what() + ")");
  }
}

std::vector<std::string> read_words(const fs::path& path) {
  try {
    return nlohmann::json::parse(read_file(path)).get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw DataError(path.string() + ": not a JSON list of words (" + e.what() + ")");
  }
}

// GloVe rows into the word embedding, frozen as in T2M.
void set_word_vectors(Evaluator& model, const WordVectors& glove, const std::string& source) {
  torch::NoGradGuard no_grad;
  auto& weight = model->word_embedding->weight;
  if (glove.vectors.cols() != weight.size(1))
    throw DataError(source + ": word vectors of " + std::to_string(glove.vectors.cols()) + " dims, expected " +
                    std::to_string(weight.size(1)));
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rows = glove.vectors;
  weight.copy_(torch::from_blob(const_cast<float*>(rows.data()), {rows.rows(), rows.cols()}, torch::kFloat32));
  weight.set_requires_grad(false);
}

}  // namespace

Eigen::MatrixXd to_embeddings(const torch::Tensor& tensor) {
  const torch::Tensor cpu = tensor.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      cpu.data_ptr<double>(), cpu.size(0), cpu.size(1));
}

TextMotionEvaluator::TextMotionEvaluator(const EvaluatorOptions& options, std::vector<std::string> words,
                                         data::Normalizer normalizer, int64_t max_frames)
    : model(EvaluatorOptions(options).vocabulary(static_cast<int64_t>(words.size()))),
      vectorizer_(std::move(words)),
      normalizer_(std::move(normalizer)),
      padded_frames_(max_frames / kUnitLength * kUnitLength) {}

TextMotionEvaluator TextMotionEvaluator::create(const TextMotionEvaluatorOptions& options, int64_t max_frames,
                                                const data::FeatureStatistics& statistics,
                                                const std::vector<std::vector<std::string>>& train_tokens,
                                                const fs::path& dir) {
  const data::Normalizer normalizer = data::Normalizer(statistics).with_feat_bias(options.feat_bias);
  fs::create_directories(dir);
  write_sizes(dir / "sizes.json", options.network);
  write_npy<float>(dir / "mean.npy", {motion::kFeatureDim}, normalizer.mean().data());
  write_npy<float>(dir / "std.npy", {motion::kFeatureDim}, normalizer.std().data());
  if (options.glove.empty()) {
    std::vector<std::string> words = glove_free_vocabulary(train_tokens);
    write_words(dir / "words.json", words);
    return TextMotionEvaluator(options.network, std::move(words), normalizer, max_frames);
  }
  const WordVectors glove = load_glove(options.glove);
  write_words(dir / "words.json", glove.words);
  TextMotionEvaluator evaluator(options.network, glove.words, normalizer, max_frames);
  set_word_vectors(evaluator.model, glove, options.glove);
  return evaluator;
}

void TextMotionEvaluator::import_official(const fs::path& finest, const fs::path& glove_dir, const fs::path& mean,
                                          const fs::path& std, const fs::path& dir) {
  const WordVectors glove = load_glove(glove_dir);
  TextMotionEvaluator evaluator(EvaluatorOptions(), glove.words, data::load_normalizer(mean, std), kT2mMaxMotionLength);
  set_word_vectors(evaluator.model, glove, glove_dir.string());
  load_t2m_weights(finest, evaluator.model);
  fs::create_directories(dir / "checkpoints");
  write_words(dir / "words.json", glove.words);
  write_sizes(dir / "sizes.json", EvaluatorOptions());
  write_npy<float>(dir / "mean.npy", {motion::kFeatureDim}, evaluator.normalizer_.mean().data());
  write_npy<float>(dir / "std.npy", {motion::kFeatureDim}, evaluator.normalizer_.std().data());
  torch::serialize::OutputArchive archive;
  runtime::write_module_tensors(archive, {{"evaluator", evaluator.model.ptr()}});
  runtime::write_archive(dir / "checkpoints" / "best.pt", archive);
}

TextMotionEvaluator TextMotionEvaluator::load(const fs::path& location, int64_t max_frames, const c10::Device& device) {
  fs::path dir = location;
  fs::path checkpoint;
  if (dir.extension() == ".pt") {
    checkpoint = dir;
    dir = dir.parent_path().parent_path();  // <evaluator run>/checkpoints/x.pt
  } else {
    checkpoint = runtime::trained_checkpoint(dir, "evaluator");
  }
  TextMotionEvaluator evaluator(read_sizes(dir / "sizes.json"), read_words(dir / "words.json"),
                                data::load_normalizer(dir / "mean.npy", dir / "std.npy"), max_frames);
  runtime::load_module_weights(checkpoint, {{"evaluator", evaluator.model.ptr()}}, device);
  evaluator.model->to(device);
  evaluator.model->eval();
  return evaluator;
}

TextMotionEvaluator::TextBatch TextMotionEvaluator::text_batch(const std::vector<std::vector<std::string>>& tokens) const {
  const int64_t b = static_cast<int64_t>(tokens.size());
  std::vector<int64_t> words, pos, lengths;
  int64_t width = 0;
  for (const auto& t : tokens) {
    const WordVectorizer::Sentence s = vectorizer_.prepare(t);
    width = static_cast<int64_t>(s.word_ids.size());
    words.insert(words.end(), s.word_ids.begin(), s.word_ids.end());
    pos.insert(pos.end(), s.pos_ids.begin(), s.pos_ids.end());
    lengths.push_back(s.length);
  }
  const torch::Device device = model->word_embedding->weight.device();
  return {torch::tensor(words).view({b, width}).to(device), torch::tensor(pos).view({b, width}).to(device),
          torch::tensor(lengths)};
}

TextMotionEvaluator::MotionBatch TextMotionEvaluator::motion_batch(const std::vector<motion::FeatureMatrix>& motions) const {
  std::vector<int64_t> lengths;
  for (const auto& m : motions) {
    if (m.rows() < kUnitLength) throw DataError("a motion of " + std::to_string(m.rows()) + " frames is too short to evaluate");
    lengths.push_back(m.rows() / kUnitLength * kUnitLength);
  }
  // Padded to at least max_motion_length, as T2M pads: the movement encoder's convs see
  // the zeros after a motion, and its packed GRU nothing further, so a batch's longest
  // motion does not change anyone's embedding. Longer motions (FlowMDM's references run
  // to 200 frames) are embedded whole, as FlowMDM pads them to 200.
  const int64_t padded =
      lengths.empty() ? padded_frames_ : std::max(padded_frames_, *std::max_element(lengths.begin(), lengths.end()));
  torch::Tensor features = torch::zeros({static_cast<int64_t>(motions.size()), padded, motion::kFeatureDim});
  for (size_t i = 0; i < motions.size(); ++i)
    features[static_cast<int64_t>(i)].narrow(0, 0, lengths[i]).copy_(
        to_tensor(normalizer_.normalize(motions[i].topRows(lengths[i]))));
  return {features.to(model->word_embedding->weight.device()), torch::tensor(lengths)};
}

Eigen::MatrixXd TextMotionEvaluator::embed_texts(const std::vector<std::vector<std::string>>& tokens) {
  return embed_in_batches(model, tokens, embedding_s_, [&](const auto& chunk) {
    const TextBatch b = text_batch(chunk);
    return model->text_embedding(b.word_ids, b.pos_ids, b.lengths);
  });
}

Eigen::MatrixXd TextMotionEvaluator::embed_motions(const std::vector<motion::FeatureMatrix>& motions) {
  return embed_in_batches(model, motions, embedding_s_, [&](const auto& chunk) {
    const MotionBatch b = motion_batch(chunk);
    return model->motion_embedding(b.features, b.lengths);
  });
}

}  // namespace ms::eval
