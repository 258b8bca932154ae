#include "src/text/text_encoder.h"

#include <algorithm>

#include "src/model/nn/backend.h"
#include "src/text/clip_weights.h"
#include "src/text/feature_cache.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/hash.h"

namespace ms::text {

namespace fs = std::filesystem;

namespace {

void check_options(const TextEncoderOptions& o) {
  if (o.encoder == "clip") {
    if (o.clip_weights.empty()) throw UsageError("text.clip_weights: required by text.encoder=clip (OpenAI's ViT-B-32.pt)");
    if (o.merges.empty()) throw UsageError("text.merges: required by text.encoder=clip (bpe_simple_vocab_16e6.txt.gz)");
    if (o.trainable) throw UsageError("text.trainable: CLIP's text tower is kept frozen; use text.encoder=small to train one");
  } else if (o.width % o.heads != 0) {
    throw UsageError("text.heads: " + std::to_string(o.heads) + " does not divide text.width " + std::to_string(o.width));
  }
}

// A frozen small encoder's random initial weights, fixed on first use so every stage and
// every later generation of the run sees the same encoder.
void load_or_save_frozen(TextTransformer& model, const fs::path& path) {
  if (fs::exists(path)) {
    try {
      torch::serialize::InputArchive archive;
      archive.load_from(path.string());
      model->load(archive);
    } catch (const c10::Error& e) {
      throw DataError(path.string() + ": does not hold a text encoder of the configured text.* sizes (" +
                      e.what_without_backtrace() + "); remove it to start a new one");
    }
    return;
  }
  torch::serialize::OutputArchive archive;
  model->save(archive);
  write_file_atomic(path, [&](std::ostream& out) { archive.save_to(out); });
}

}  // namespace

std::shared_ptr<TextEncoder> TextEncoder::create(const TextEncoderOptions& options, const fs::path& artifacts,
                                                 const std::vector<std::string>& training_captions) {
  check_options(options);
  std::shared_ptr<TextEncoder> encoder(new TextEncoder());
  encoder->context_length_ = options.context_length;
  encoder->trainable_ = options.trainable;

  int64_t vocab_size = 0;
  if (!options.merges.empty()) {
    encoder->bpe_ = ClipTokenizer::load(options.merges);
    const std::string merges = read_file(options.merges);
    encoder->tokenizer_identity_ = "clip-bpe-" + hex64(fnv1a64(merges.data(), merges.size()));
    vocab_size = encoder->bpe_->vocab_size();
  } else {
    const fs::path path = artifacts / "vocabulary.json";
    if (fs::exists(path)) {
      encoder->words_ = WordVocabulary::load(path);
    } else {
      if (training_captions.empty())
        throw DataError(path.string() + ": missing, and there are no training captions to build it from");
      encoder->words_ = WordVocabulary::build(training_captions);
      encoder->words_->save(path);
    }
    std::string joined;
    for (const auto& w : encoder->words_->words()) joined += w + '\n';
    encoder->tokenizer_identity_ = "words-" + hex64(fnv1a64(joined.data(), joined.size()));
    vocab_size = encoder->words_->size();
  }

  if (options.encoder == "clip") {
    encoder->model = load_clip_text_transformer(options.clip_weights);
    if (encoder->model->options.vocab_size() != vocab_size)
      throw DataError(options.clip_weights + ": vocabulary of " + std::to_string(encoder->model->options.vocab_size()) +
                      " tokens, but " + options.merges + " gives " + std::to_string(vocab_size));
    if (options.context_length > encoder->model->options.context_length())
      throw UsageError("text.context_length: " + std::to_string(options.context_length) + " exceeds the " +
                       std::to_string(encoder->model->options.context_length()) + " positions of " +
                       options.clip_weights);
  } else {
    encoder->model = TextTransformer(TextTransformerOptions()
                                         .vocab_size(vocab_size)
                                         .context_length(options.context_length)
                                         .width(options.width)
                                         .layers(options.layers)
                                         .heads(options.heads)
                                         .embed_dim(options.embed_dim));
    if (!options.trainable) load_or_save_frozen(encoder->model, artifacts / "frozen_encoder.pt");
  }
  if (!encoder->trainable_) {
    encoder->model->eval();
    for (auto& p : encoder->model->parameters()) p.set_requires_grad(false);
  }
  return encoder;
}

int64_t TextEncoder::end_token() const { return bpe_ ? ClipTokenizer::kEndToken : WordVocabulary::kEnd; }

std::vector<int64_t> TextEncoder::token_ids(const std::string& caption) const {
  return bpe_ ? bpe_->tokenize(caption, static_cast<int>(context_length_)) : words_->tokenize(caption, context_length_);
}

std::string TextEncoder::identity() const {
  uint64_t hash = kFnvOffset;
  for (const auto& p : model->parameters()) {
    const torch::Tensor t = p.detach().to(torch::kCPU, torch::kFloat32).contiguous();
    hash = fnv1a64(t.data_ptr<float>(), t.numel() * sizeof(float), hash);
  }
  const auto& o = model->options;
  return tokenizer_identity_ + " ctx" + std::to_string(context_length_) + " w" + std::to_string(o.width()) + " l" +
         std::to_string(o.layers()) + " h" + std::to_string(o.heads()) + " e" + std::to_string(o.embed_dim()) +
         " weights-" + hex64(hash);
}

void TextEncoder::attach_cache(const fs::path& path, const std::vector<std::string>& captions) {
  TORCH_CHECK(!trainable_, "a trainable text encoder cannot be served from a cache");
  cache_ = std::make_shared<TextFeatureCache>(TextFeatureCache::open(
      path, identity(), captions, [this](const std::vector<std::string>& batch) { return run_model(batch); }));
}

TextFeatures TextEncoder::encode(const std::vector<std::string>& captions) {
  const bool cached = cache_ && std::all_of(captions.begin(), captions.end(),
                                            [&](const std::string& c) { return cache_->contains(c); });
  if (!cached) return run_model(captions);
  const torch::Device device = model->text_projection.device();
  TextFeatures f = cache_->lookup(captions);
  return {f.pooled.to(device), f.tokens.to(device), f.padding_mask.to(device)};
}

TextFeatures TextEncoder::run_model(const std::vector<std::string>& captions) {
  std::vector<std::vector<int64_t>> ids;
  size_t longest = 0;
  for (const auto& caption : captions) {
    ids.push_back(token_ids(caption));
    longest = std::max(longest, ids.back().size());
  }
  const int64_t b = static_cast<int64_t>(captions.size());
  torch::Tensor padded = torch::zeros({b, static_cast<int64_t>(longest)}, torch::kInt64);
  torch::Tensor ends = torch::empty({b}, torch::kInt64);
  for (int64_t i = 0; i < b; ++i) {
    const auto& row = ids[i];
    padded[i].narrow(0, 0, static_cast<int64_t>(row.size())).copy_(torch::tensor(row));
    ends[i] = static_cast<int64_t>(row.size()) - 1;
  }
  const torch::Device device = model->text_projection.device();
  std::optional<torch::NoGradGuard> no_grad;
  if (!trainable_) no_grad.emplace();
  TextFeatures f;
  model::backend().run_span(model->text_projection, padded.numel(),
                          [&] { f = model->forward(padded.to(device), ends.to(device)); });
  f.tokens = f.tokens.masked_fill(f.padding_mask.unsqueeze(-1), 0.0);
  return f;
}

}  // namespace ms::text
