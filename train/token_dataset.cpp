#include "train/token_dataset.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "src/data/babel.h"
#include "src/data/hdf5_io.h"
#include "src/data/normalization.h"
#include "src/data/packed.h"
#include "src/motion/eigen_torch.h"
#include "src/model/transformer/token_layout.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/hash.h"
#include "src/util/npy.h"
#include "src/runtime/trained_run.h"

namespace ms::train {

namespace fs = std::filesystem;

namespace {

constexpr const char* kFormat = "motionstream-token-dataset";
constexpr int64_t kFormatVersion = 1;

// Everything the items depend on besides the split: a cache made under other settings is rebuilt.
std::string identity_of(const RunConfig& c, const fs::path& checkpoint) {
  const std::string weights = read_file(checkpoint);
  return "tokenizer-" + hex64(fnv1a64(weights.data(), weights.size())) + " data=" + c.data.root +
         " sequences=" + c.data.sequences + " frames=" + std::to_string(c.data.min_frames) + ".." +
         std::to_string(c.data.max_frames) + " fps=" + std::to_string(c.data.fps) +
         " feat_bias=" + std::to_string(c.data.feat_bias) + " memory=" + std::to_string(c.generate.memory_tokens);
}

TokenDataset read_cache(const fs::path& path) {
  data::hdf5::Reader in(path);
  if (in.string_attribute("format") != kFormat || in.int64_attribute("format_version") != kFormatVersion)
    in.fail("not a motionstream token dataset of version " + std::to_string(kFormatVersion));
  TokenDataset d;
  d.tokenizer_identity = in.string_attribute("identity");
  d.num_quantizers = in.int64_attribute("num_quantizers");
  const auto codes = in.int64s("/codes"), lengths = in.int64s("/lengths"), context = in.int64s("/context");
  const auto caption_item = in.int64s("/caption_item");
  const auto caption_text = in.strings("/caption_text");
  if (lengths.size() != context.size() || caption_item.size() != caption_text.size() || d.num_quantizers < 1)
    in.fail("tables disagree in size");
  int64_t offset = 0;
  for (size_t i = 0; i < lengths.size(); ++i) {
    const int64_t n = d.num_quantizers * lengths[i];
    if (offset + n > static_cast<int64_t>(codes.size()) || context[i] < 0 || context[i] >= lengths[i])
      in.fail("item " + std::to_string(i) + " is out of range");
    d.items.push_back({torch::tensor(std::vector<int64_t>(codes.begin() + offset, codes.begin() + offset + n))
                           .view({d.num_quantizers, lengths[i]}),
                       context[i], {}});
    offset += n;
  }
  for (size_t j = 0; j < caption_item.size(); ++j) {
    if (caption_item[j] < 0 || caption_item[j] >= static_cast<int64_t>(d.items.size()))
      in.fail("caption " + std::to_string(j) + " names no item");
    d.items[caption_item[j]].captions.push_back(caption_text[j]);
  }
  return d;
}

void write_cache(const TokenDataset& d, const fs::path& path) {
  std::vector<int64_t> codes, lengths, context, caption_item;
  std::vector<std::string> caption_text;
  for (size_t i = 0; i < d.items.size(); ++i) {
    const torch::Tensor c = d.items[i].codes.contiguous();
    codes.insert(codes.end(), c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
    lengths.push_back(c.size(1));
    context.push_back(d.items[i].context);
    for (const auto& caption : d.items[i].captions) {
      caption_item.push_back(static_cast<int64_t>(i));
      caption_text.push_back(caption);
    }
  }
  data::hdf5::write_atomic(path, [&](data::hdf5::Writer& out) {
    out.attribute("format", std::string(kFormat));
    out.attribute("format_version", kFormatVersion);
    out.attribute("identity", d.tokenizer_identity);
    out.attribute("num_quantizers", d.num_quantizers);
    out.int64s("/codes", codes);
    out.int64s("/lengths", lengths);
    out.int64s("/context", context);
    out.int64s("/caption_item", caption_item);
    out.strings("/caption_text", caption_text);
  });
}

}  // namespace

std::vector<std::string> TokenDataset::captions() const {
  std::vector<std::string> all;
  for (const auto& item : items) all.insert(all.end(), item.captions.begin(), item.captions.end());
  return all;
}

TokenDataset load_token_dataset(const RunConfig& c, const std::string& split, const c10::Device& device) {
  fs::path checkpoint;
  model::Tokenizer tokenizer = runtime::load_trained_tokenizer(run_models(c), device, &checkpoint);
  const std::string identity = identity_of(c, checkpoint);
  const fs::path path = fs::path(c.run_dir) / "tokens" / (split + ".h5");
  if (fs::exists(path)) {
    try {
      TokenDataset cached = read_cache(path);
      if (cached.tokenizer_identity == identity) return cached;
      spdlog::info("{}: made by another tokenizer or data settings, tokenising again", path.string());
    } catch (const DataError& e) {
      spdlog::warn("token cache unreadable, tokenising again: {}", e.what());
    }
  }

  const data::DataOptions& options = c.data;
  const data::MotionDataset dataset = data::load_dataset(c.data.root, options);
  const data::Normalizer normalizer = data::Normalizer(dataset.statistics).with_feat_bias(c.data.feat_bias);
  // Generation de-normalises with exactly these statistics, without the dataset.
  const fs::path folder = runtime::run_statistics_dir(run_models(c));
  fs::create_directories(folder);
  write_npy<float>((folder / "mean.npy").string(), {motion::kFeatureDim}, normalizer.mean().data());
  write_npy<float>((folder / "std.npy").string(), {motion::kFeatureDim}, normalizer.std().data());
  const int64_t per_token = tokenizer->options.frames_per_token();
  TokenDataset d;
  d.tokenizer_identity = identity;
  d.num_quantizers = tokenizer->options.quantizer().num_quantizers();
  torch::NoGradGuard no_grad;
  const auto tokenize = [&](const motion::FeatureMatrix& features) {
    return tokenizer->tokenize(to_tensor(normalizer.normalize(features)).unsqueeze(0).to(device))[0].to(torch::kCPU);
  };
  for (const auto& item : data::training_items(dataset, split, options)) {
    const motion::FeatureMatrix features = data::item_features(dataset, item);
    std::vector<std::string> captions;
    for (const auto& caption : item.captions) captions.push_back(caption.text);
    for (int64_t offset = 0; offset < per_token; ++offset) {
      const int64_t frames = std::min<int64_t>(features.rows() - offset, c.data.max_frames) / per_token * per_token;
      if (frames < 2 * per_token) continue;
      d.items.push_back({tokenize(features.middleRows(offset, frames)), 0, captions});
    }
  }
  const fs::path sequences = fs::path(c.data.sequences) / (split + ".json");
  if (!c.data.sequences.empty() && fs::exists(sequences)) {
    data::BabelOptions babel;
    babel.features_dir = fs::path(c.data.sequences) / "features";
    babel.fps = c.data.fps;
    const int64_t max_target = c.data.max_frames / per_token;
    for (const auto& sequence : data::load_babel(sequences, babel).sequences) {
      const torch::Tensor codes = tokenize(sequence.features);
      for (size_t i = 1; i < sequence.segments.size(); ++i) {
        const auto& segment = sequence.segments[i];
        const int64_t start = segment.start_frame / per_token;
        const int64_t end = std::min<int64_t>({segment.end_frame / per_token, codes.size(1), start + max_target});
        const int64_t context = std::min(c.generate.memory_tokens, start);
        if (end - start < 2 || context < 1 || segment.text.empty()) continue;
        d.items.push_back({codes.narrow(1, start - context, end - start + context).clone(), context, {segment.text}});
      }
    }
  }
  if (d.items.empty()) throw DataError(c.data.root + ": split '" + split + "' gives no items to tokenise");
  write_cache(d, path);
  spdlog::info("{}: {} token items", path.string(), d.items.size());
  return d;
}

TokenBatch make_batch(const TokenDataset& data, const std::vector<int64_t>& indices, const BatchOptions& o) {
  const int64_t b = static_cast<int64_t>(indices.size()), q = data.num_quantizers, r = o.compression;
  struct Choice {
    const TokenItem* item;
    int64_t memory_begin, target_begin, target_end;
  };
  std::vector<Choice> choices;
  std::vector<int64_t> memory_lengths, target_lengths;
  TokenBatch batch;
  const auto uniform = [](int64_t n) { return torch::randint(n, {1}, torch::kInt64).item<int64_t>(); };
  for (int64_t index : indices) {
    const TokenItem& item = data.items[static_cast<size_t>(index)];
    const int64_t length = item.codes.size(1);
    batch.captions.push_back(item.captions[static_cast<size_t>(uniform(static_cast<int64_t>(item.captions.size())))]);
    int64_t split = item.context;
    int64_t memory = 0;
    const bool with_memory = o.memory_tokens >= r && torch::rand({1}).item<double>() < o.memory_prob;
    if (with_memory) {
      if (split == 0 && length >= 2 * r + 2) split = r + uniform(length - 2 * r - 1);  // tokens [0, split) precede
      memory = std::min(o.memory_tokens, split) / r * r;
      if (memory > 0) memory = r * (1 + uniform(memory / r));  // R..memory tokens
    }
    const int64_t target_end = std::min(length, split + o.max_target_tokens);
    choices.push_back({&item, split - memory, split, target_end});
    memory_lengths.push_back(memory);
    target_lengths.push_back(target_end - split);
  }
  batch.layout =
      model::TokenLayout::of(torch::tensor(memory_lengths, torch::kInt64), torch::tensor(target_lengths, torch::kInt64), r);
  batch.codes = torch::zeros({b, q, batch.layout.length()}, torch::kInt64);
  for (int64_t i = 0; i < b; ++i) {
    const Choice& ch = choices[static_cast<size_t>(i)];
    const int64_t total = ch.target_end - ch.memory_begin;
    batch.codes[i].narrow(1, 0, total).copy_(ch.item->codes.narrow(1, ch.memory_begin, total));
  }
  return batch;
}

}  // namespace ms::train
