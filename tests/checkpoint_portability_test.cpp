// Checkpoints written by LibTorch 1.13 load, through the readers every later stage uses
// (runtime::load_trained_tokenizer, runtime::load_trained_stage), into models that give
// the outputs they gave on 1.13: run on LibTorch 2.x, this proves a 1.13 run carries over.
// The fixture, tests/fixtures/checkpoint_libtorch_1_13 (its README.md says how it was
// made), is a run directory: a tokenizer, and a mask transformer with the text encoder
// trained beside it, at their initial weights; the inputs; the outputs 1.13 computed.
// DISABLED_WriteFixture wrote it.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <filesystem>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "src/model/transformer/mask_transformer.h"
#include "src/model/vq/tokenizer.h"
#include "src/motion/skeleton.h"
#include "src/runtime/checkpoint.h"
#include "src/runtime/model_factory.h"
#include "src/runtime/trained_run.h"
#include "src/text/text_encoder.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace ms {
namespace {

namespace fs = std::filesystem;

fs::path fixture_dir() { return test::source_dir() / "tests" / "fixtures" / "checkpoint_libtorch_1_13"; }

// The tiny config at narrower widths, so that the fixture stays well under 1 MiB.
train::RunConfig fixture_config(const fs::path& run_dir) {
  return test::tiny_config(run_dir, {"tokenizer.width=16", "text.width=32", "text.layers=1", "text.heads=2",
                                     "text.embed_dim=32", "mask.width=32", "mask.layers=1", "mask.heads=2",
                                     "mask.ffn_width=64"});
}

const std::vector<std::string> kCaptions = {"a person walks forward and turns around", "jumps up"};

// The first sample has no memory, the second 2 tokens of it (a multiple of R = 2).
torch::Tensor memory_lengths() { return torch::tensor({int64_t{0}, int64_t{2}}); }

struct Inputs {
  torch::Tensor features;  // (2, 16, 263) normalised motion features
  torch::Tensor mask_ids;  // (2, 12) codes, [MASK] and [PAD]
};

struct Outputs {
  torch::Tensor tokens;          // tokenize(features)
  torch::Tensor reconstruction;  // detokenize(tokens)
  torch::Tensor mask_logits;     // the mask transformer on mask_ids, conditioned on kCaptions
};

Outputs run_models(model::Tokenizer& tokenizer, text::TextEncoder& text, model::MaskTransformer& mask,
                   const Inputs& inputs) {
  torch::NoGradGuard no_grad;
  Outputs out;
  out.tokens = tokenizer->tokenize(inputs.features);
  out.reconstruction = tokenizer->detokenize(out.tokens);
  out.mask_logits = mask(inputs.mask_ids, memory_lengths(), mask->backbone->encode_text(text.encode(kCaptions)));
  return out;
}

void save(const fs::path& path, const torch::Tensor& tensor) {
  const torch::Tensor t = tensor.contiguous();
  if (t.scalar_type() == torch::kInt64)
    write_npy<int64_t>(path, t.sizes().vec(), t.data_ptr<int64_t>());
  else
    write_npy<float>(path, t.sizes().vec(), t.data_ptr<float>());
}

template <typename T>
torch::Tensor load(const fs::path& path) {
  Array<T> array = read_npy<T>(path);
  return torch::from_blob(array.data.data(), array.shape, std::is_same_v<T, float> ? torch::kFloat : torch::kInt64)
      .clone();
}

// A stage's checkpoint with the entries the readers of a trained run use.
void write_checkpoint(const fs::path& stage_dir, const runtime::NamedModules& modules) {
  torch::serialize::OutputArchive archive;
  archive.write("format", c10::IValue(runtime::kCheckpointFormat));
  archive.write("step", c10::IValue(int64_t{0}));
  runtime::write_module_tensors(archive, modules);
  runtime::write_archive(runtime::CheckpointDirectory(stage_dir / "checkpoints").best_path(), archive);
}

// Writes the fixture into the source tree, from this test's own seed (seed_each_test.cpp):
//   ./motionstream_tests --gtest_also_run_disabled_tests --gtest_filter=CheckpointPortability.DISABLED_WriteFixture
// Disabled: it rewrites committed files, and only with the LibTorch the fixture is named
// after (1.13) does it mean anything; the suite only reads the fixture.
TEST(CheckpointPortability, DISABLED_WriteFixture) {
  const fs::path dir = fixture_dir();
  for (const char* stage : {"tokenizer", "mask", "text"}) fs::remove_all(dir / stage);
  const train::RunConfig c = fixture_config(dir);
  model::Tokenizer tokenizer(c.tokenizer);
  tokenizer->eval();
  const auto text = runtime::create_text_encoder(train::run_models(c), kCaptions, torch::kCPU);  // writes text/vocabulary.json
  text->model->eval();
  model::MaskTransformer mask(runtime::mask_options(train::run_models(c), *text));
  mask->eval();
  write_checkpoint(dir / "tokenizer", {{"tokenizer", tokenizer.ptr()}});
  write_checkpoint(dir / "mask", {{"mask", mask.ptr()}, {"text", text->model.ptr()}});

  Inputs inputs{torch::randn({2, 16, motion::kFeatureDim}),
                torch::randint(mask->options.codebook_size(), {2, 12}, torch::kInt64)};
  inputs.mask_ids.narrow(1, 4, 4).fill_(mask->options.mask_id());
  inputs.mask_ids[1].narrow(0, 8, 4).fill_(mask->options.pad_id());
  save(dir / "features.npy", inputs.features);
  save(dir / "mask_ids.npy", inputs.mask_ids);
  const Outputs outputs = run_models(tokenizer, *text, mask, inputs);
  save(dir / "tokens.npy", outputs.tokens);
  save(dir / "reconstruction.npy", outputs.reconstruction);
  save(dir / "mask_logits.npy", outputs.mask_logits);
}

// Another LibTorch's float32 kernels (oneDNN, BLAS, vectorised functions) may round
// differently: a few ulps an operation, ~1e-6 after these few layers. Weights read wrongly
// (missing, misplaced, transposed: models at this test's own random initial weights)
// move the outputs by O(0.1).
constexpr double kTolerance = 1e-4;

void expect_close(const torch::Tensor& got, const torch::Tensor& expected, const std::string& what) {
  ASSERT_EQ(got.sizes(), expected.sizes()) << what;
  const double scale = std::max(1.0, expected.abs().max().item<double>());
  EXPECT_LE((got - expected).abs().max().item<double>(), kTolerance * scale) << what;
}

TEST(CheckpointPortability, ALibTorch113CheckpointLoadsWithEqualOutputs) {
  // A copy: whatever the readers write into a run directory stays out of the source tree.
  test::ScratchDir run("checkpoint_portability");
  fs::copy(fixture_dir(), run.path(), fs::copy_options::recursive);
  const train::RunConfig c = fixture_config(run.path());
  model::Tokenizer tokenizer = runtime::load_trained_tokenizer(train::run_models(c), torch::kCPU);
  std::shared_ptr<text::TextEncoder> frozen;
  const auto text = runtime::stage_text_encoder(train::run_models(c), frozen, torch::kCPU);
  ASSERT_TRUE(text->trainable());  // its weights come from the mask checkpoint
  model::MaskTransformer mask(runtime::mask_options(train::run_models(c), *text));
  runtime::load_trained_stage(train::run_models(c), "mask", mask.ptr(), *text, torch::kCPU);

  const Inputs inputs{load<float>(run / "features.npy"), load<int64_t>(run / "mask_ids.npy")};
  const Outputs got = run_models(tokenizer, *text, mask, inputs);
  const torch::Tensor tokens = load<int64_t>(run / "tokens.npy");
  ASSERT_EQ(got.tokens.sizes(), tokens.sizes());
  EXPECT_TRUE(got.tokens.equal(tokens));
  expect_close(got.reconstruction, load<float>(run / "reconstruction.npy"), "reconstruction");
  expect_close(got.mask_logits, load<float>(run / "mask_logits.npy"), "mask logits");
}

}  // namespace
}  // namespace ms
