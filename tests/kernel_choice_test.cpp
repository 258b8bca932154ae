// config `kernels` (src/kernels/kernel_choice.h): `reference` turns every hand-written CPU
// kernel off, and then the models run on LibTorch's operators alone; with the kernels
// (`auto`) each model's bfloat16 inference pass equals that reference path's within
// bfloat16 rounding, on 1 and on 2 threads. Training's pieces fall back too: dropout takes
// LibTorch's mask and the optimizer AdamW's own step.
#include "src/kernels/kernel_choice.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <atomic>
#include <thread>
#include <utility>
#include <vector>

#include "src/model/transformer/decoding.h"
#include "src/model/transformer/length_estimator.h"
#include "src/text/text_transformer.h"
#include "src/model/nn/dropout.h"
#include "src/model/inference_weights.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/nn/backend.h"
#include "src/model/nn/precision.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/tokenizer.h"
#include "src/util/error.h"
#include "tests/test_support.h"
#include "train/fused_adamw.h"

namespace ms::model {
namespace {

using namespace ms::kernels;

const c10::Device kCpu(c10::kCPU);

// The choice for one scope, the previous one restored after.
struct KernelsScope {
  explicit KernelsScope(Kernels choice) : before(kernels_in_use()) { use_kernels(choice); }
  ~KernelsScope() { use_kernels(before); }
  Kernels before;
};

double relative_difference(const torch::Tensor& a, const torch::Tensor& b) {
  const torch::Tensor x = a.to(torch::kFloat), y = b.to(torch::kFloat);
  return ((x - y).norm() / y.norm()).item<double>();
}

TEST(KernelChoice, ReferenceTurnsEveryKernelOffAndAutoBackOn) {
  const KernelSupport in_this_build = kernel_support();
  {
    const KernelsScope reference(Kernels::kReference);
    EXPECT_FALSE(kernels_enabled());
    EXPECT_STREQ(backend().name(), "reference");
    const KernelSupport off = kernel_support();
    EXPECT_FALSE(off.few_row_kernels);
    EXPECT_FALSE(off.onednn_products);
    EXPECT_EQ(backend().prepare_product(torch::randn({8, 8}), torch::Tensor(), torch::Tensor()), nullptr);
  }
  EXPECT_EQ(kernels_in_use(), Kernels::kAuto);
  EXPECT_EQ(kernels_enabled(), in_this_build.built);
  EXPECT_STREQ(backend().name(), in_this_build.built ? "cpu" : "reference");
  if (in_this_build.few_row_kernels) {
    const KernelsScope cpu(Kernels::kCpu);
    EXPECT_TRUE(kernel_support().few_row_kernels);
  } else {
    EXPECT_THROW(use_kernels(Kernels::kCpu), UsageError);
  }
}

TransformerOptions backbone() {
  return TransformerOptions().width(64).layers(2).heads(4).ffn_width(128).dropout(0.0).compression(2).max_tokens(24)
      .text_width(32).text_pooled_dim(16);
}

// Under `choice`: a model built from `seed`, its products' weights stored for inference in
// `precision`, then `run` on 1 and on 2 threads; with the kernel time each took.
struct Outputs {
  torch::Tensor one, two;
  double kernel_seconds = 0;
};

template <typename Build, typename Run>
Outputs infer(Kernels choice, const Build& build, const Run& run, Precision precision) {
  const KernelsScope scope(choice);
  torch::manual_seed(7);
  auto model = build();
  model->eval();
  torch::NoGradGuard no_grad;
  const PrecisionScope in_precision(precision, kCpu);
  store_matmul_weights_for_inference(*model, precision);
  const double before = kernel_activity().seconds_on_this_thread;
  auto [one, two] = test::on_one_then_two_threads([&] { return run(model).to(torch::kFloat); });
  return {one, two, kernel_activity().seconds_on_this_thread - before};
}

// The kernels ran (where this CPU has them) and their result is the reference path's
// within bfloat16 rounding, on either thread count; the reference ran no kernel.
void expect_parity(const Outputs& reference, const Outputs& kernels) {
  EXPECT_EQ(reference.kernel_seconds, 0);
  EXPECT_TRUE(torch::equal(reference.one, reference.two));
  const KernelSupport support = kernel_support();
  if (support.few_row_kernels || support.onednn_products) EXPECT_GT(kernels.kernel_seconds, 0);
  EXPECT_LT(relative_difference(kernels.one, reference.one), 0.01);
  EXPECT_LT(relative_difference(kernels.two, reference.one), 0.01);
  EXPECT_TRUE(torch::equal(kernels.one, kernels.two));
}

// In bfloat16 as above; in float32, where the backend takes only decoding's draws (none
// of them here), the kernels' outputs are the reference path's bit for bit.
template <typename Build, typename Run>
void expect_parity_in_every_precision(const Build& build, const Run& run) {
  {
    SCOPED_TRACE("bfloat16");
    expect_parity(infer(Kernels::kReference, build, run, Precision::kBFloat16),
                  infer(Kernels::kAuto, build, run, Precision::kBFloat16));
  }
  SCOPED_TRACE("float32");
  const Outputs reference = infer(Kernels::kReference, build, run, Precision::kFloat32);
  const Outputs kernels = infer(Kernels::kAuto, build, run, Precision::kFloat32);
  EXPECT_EQ(kernels.kernel_seconds, 0);
  EXPECT_TRUE(torch::equal(kernels.one, reference.one));
  EXPECT_TRUE(torch::equal(kernels.two, reference.two));
}

TextFeatures random_text() {
  torch::manual_seed(11);
  TextFeatures f;
  f.pooled = torch::randn({2, 16});
  f.tokens = torch::randn({2, 6, 32});
  f.padding_mask = torch::arange(6).unsqueeze(0).ge(torch::tensor({int64_t{4}, int64_t{6}}).unsqueeze(1));
  return f;
}

TEST(KernelChoice, TheMaskTransformersLogitsOnTheKernelsAreTheReferencePaths) {
  const TextFeatures text = random_text();
  const torch::Tensor ids = torch::randint(32, {2, 16}, torch::kInt64), memory = torch::tensor({int64_t{0}, int64_t{4}});
  const auto build = [] { return MaskTransformer(MaskTransformerOptions().codebook_size(32).backbone(backbone())); };
  const auto run = [&](MaskTransformer& m) { return m(ids, memory, m->backbone->encode_text(text)); };
  expect_parity_in_every_precision(build, run);
}

// The backend's concurrency contract (docs/architecture.md, "The kernel backend"): threads
// that run one prepared model at once each get what it gives alone, bit for bit, on the
// few-row kernels (a pass of decoding's size) and on oneDNN's cached primitives (a pass
// of more than 64 rows).
TEST(KernelChoice, ThreadsRunOnePreparedModelAtOnce) {
  torch::manual_seed(7);
  MaskTransformer model(MaskTransformerOptions().codebook_size(32).backbone(backbone()));
  model->eval();
  store_matmul_weights_for_inference(*model, Precision::kBFloat16);
  const TextFeatures two = random_text();
  const auto batch_of = [&](int64_t copies) {
    TextFeatures f{two.pooled.repeat({copies, 1}), two.tokens.repeat({copies, 1, 1}),
                   two.padding_mask.repeat({copies, 1})};
    return std::make_pair(f, torch::randint(32, {2 * copies, 24}, torch::kInt64));
  };
  const auto small = batch_of(1), large = batch_of(5);  // 24 and 120 compressed rows
  const auto logits = [&](const std::pair<TextFeatures, torch::Tensor>& batch) {
    torch::NoGradGuard no_grad;  // both thread-local, as autocast's state
    const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
    const torch::Tensor memory = torch::zeros({batch.second.size(0)}, torch::kInt64);
    return model(batch.second, memory, model->backbone->encode_text(batch.first)).to(torch::kFloat);
  };
  const torch::Tensor small_alone = logits(small), large_alone = logits(large);
  std::atomic<int> differing{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t)
    threads.emplace_back([&, t] {
      for (int i = 0; i < 10; ++i) {
        const bool is_small = (i + t) % 2 == 0;
        if (!torch::equal(logits(is_small ? small : large), is_small ? small_alone : large_alone)) ++differing;
      }
    });
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(differing.load(), 0);
}

TEST(KernelChoice, TheResidualTransformersLogitsOnTheKernelsAreTheReferencePaths) {
  const TextFeatures text = random_text();
  const torch::Tensor codes = torch::randint(32, {2, 3, 16}, torch::kInt64), memory = torch::tensor({int64_t{0}, int64_t{4}});
  const torch::Tensor padding = torch::zeros({2, 16}, torch::kBool), one_layer = torch::tensor({int64_t{2}, int64_t{2}});
  const auto build = [] {
    return ResidualTransformer(ResidualTransformerOptions().codebook_size(32).num_quantizers(3).backbone(backbone()));
  };
  const auto run = [&](ResidualTransformer& r) {
    return r(codes, one_layer, memory, padding, r->backbone->encode_text(text));
  };
  expect_parity_in_every_precision(build, run);
}

TEST(KernelChoice, TheTokenizersStreamedDecodingOnTheKernelsIsTheReferencePaths) {
  torch::manual_seed(3);
  const torch::Tensor codes = torch::randint(64, {1, 3, 8}, torch::kInt64);
  const auto build = [] {
    TokenizerOptions o;
    o.conv().input_dim(12).width(64).code_dim(64).dropout(0.0);
    o.quantizer().num_quantizers(3).codebook_size(64).quantizer_dropout_prob(0.0);
    return Tokenizer(o);
  };
  const auto run = [&](Tokenizer& t) {
    DecoderState state;
    return torch::cat({t->detokenize_stream(codes.narrow(2, 0, 3), state), t->detokenize_stream(codes.narrow(2, 3, 5), state)},
                      1);
  };
  expect_parity_in_every_precision(build, run);
}

TEST(KernelChoice, TheTextTowersFeaturesOnTheKernelsAreTheReferencePaths) {
  const torch::Tensor ids = torch::tensor(std::vector<int64_t>{1, 5, 9, 2, 0, 0, 1, 7, 3, 8, 4, 2}).view({2, 6});
  const torch::Tensor ends = torch::tensor({int64_t{3}, int64_t{5}});
  const auto build = [] {
    return text::TextTransformer(
        text::TextTransformerOptions().vocab_size(16).context_length(8).width(64).layers(2).heads(4).embed_dim(32));
  };
  const auto run = [&](text::TextTransformer& t) {
    const TextFeatures f = t(ids, ends);
    return torch::cat({f.pooled.flatten(), f.tokens.masked_fill(f.padding_mask.unsqueeze(-1), 0.0).flatten()});
  };
  expect_parity_in_every_precision(build, run);
}

TEST(KernelChoice, TheLengthEstimatorsLogitsOnTheKernelsAreTheReferencePaths) {
  const torch::Tensor pooled = torch::randn({3, 16});
  const auto build = [] {
    return LengthEstimator(LengthEstimatorOptions().text_dim(16).hidden(64).max_tokens(12).dropout(0.0));
  };
  const auto run = [&](LengthEstimator& m) { return m(pooled); };
  expect_parity_in_every_precision(build, run);
}

TEST(KernelChoice, TrainingFallsBackToLibTorchsDropoutAndAdamW) {
  const torch::Tensor x = torch::ones({64, 64});
  const KernelsScope reference(Kernels::kReference);
  torch::manual_seed(5);
  const torch::Tensor ours = model::dropout(x, 0.3, true);
  torch::manual_seed(5);
  EXPECT_TRUE(torch::equal(ours, torch::dropout(x, 0.3, true)));

  const auto one_step = [](auto& optimizer, torch::Tensor& p) {
    p.mutable_grad() = torch::linspace(-1, 1, p.numel()).view_as(p);
    optimizer.step();
    return p.detach().clone();
  };
  torch::Tensor a = torch::ones({4, 8}, torch::requires_grad()), b = torch::ones({4, 8}, torch::requires_grad());
  train::FusedAdamW fused({a}, torch::optim::AdamWOptions(1e-2).weight_decay(0.1));
  torch::optim::AdamW plain({b}, torch::optim::AdamWOptions(1e-2).weight_decay(0.1));
  for (int step = 0; step < 3; ++step) EXPECT_TRUE(torch::equal(one_step(fused, a), one_step(plain, b)));
}

}  // namespace
}  // namespace ms::model
