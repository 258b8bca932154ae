// Every model family computes on CUDA what it computes on the CPU: built from the tiny
// config on the CPU (each test's generator is seeded from its name, seed_each_test.cpp),
// a copy of its weights moved to CUDA as the pipeline moves its models
// (`module->to(device)`), the same float32 inputs on both. Without a CUDA device every
// test skips.
//
// There is no meta-device variant that would run without a GPU: LibTorch's C++
// Module::to moves each parameter with Variable::set_data, which refuses a meta tensor
// for a CPU parameter ("incompatible tensor type": on 1.13
// TensorImpl::has_compatible_shallow_copy_type admits CPU, CUDA, MPS, HIP and XPU
// tensors only), so a module cannot be put on the meta device from C++.
#include <ATen/Context.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "eval/evaluator_model.h"
#include "src/model/transformer/length_estimator.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/tokenizer.h"
#include "src/motion/skeleton.h"
#include "src/runtime/checkpoint.h"
#include "src/runtime/model_factory.h"
#include "src/text/text_encoder.h"
#include "tests/test_support.h"

namespace ms {
namespace {

const std::vector<std::string> kCaptions = {"a person walks forward and turns around", "jumps up"};
constexpr int64_t kBatch = 2, kFrames = 16, kTokens = 12, kTextTokens = 5;

// Both devices compute in float32 (TF32 is off, see DeviceParity), in different
// summation orders and with different transcendental functions: a few ulps (~1e-7
// relative) an operation, ~1e-5 after the tiny models' few layers. A wrong or missing
// weight, a mask or an input lost on the way moves the outputs by O(0.1).
constexpr double kTolerance = 1e-4;

// A second model of `source`'s options holding its weights (parameters and buffers, as a
// checkpoint names them), moved to `device` as the pipeline moves its models.
// Cloneable::clone cannot copy these models: model::Linear and model::LayerNorm inherit
// the Cloneable of torch's classes, whose clone returns the torch class.
template <typename Holder>
Holder copy_to(const Holder& source, const torch::Device& device) {
  Holder copy(source->options);
  const auto from = runtime::module_tensors({{"model", source.ptr()}});
  const auto to = runtime::module_tensors({{"model", copy.ptr()}});
  TORCH_CHECK(from.size() == to.size(), "a model of the same options has other tensors");
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < from.size(); ++i) {
    TORCH_CHECK(from[i].first == to[i].first, from[i].first, " is ", to[i].first, " in a model of the same options");
    to[i].second.copy_(from[i].second);
  }
  copy->train(source->is_training());
  copy->to(device);
  return copy;
}

// `on_device` was computed on CUDA and stayed there, and equals `on_cpu` within
// kTolerance of the larger of 1 and on_cpu's largest magnitude (exactly for integer and
// boolean outputs).
void expect_same(const torch::Tensor& on_cpu, const torch::Tensor& on_device, const std::string& what) {
  ASSERT_TRUE(on_device.is_cuda()) << what << " is on " << on_device.device();
  const torch::Tensor back = on_device.to(torch::kCPU);
  ASSERT_EQ(back.sizes(), on_cpu.sizes()) << what;
  ASSERT_EQ(back.scalar_type(), on_cpu.scalar_type()) << what;
  if (!on_cpu.is_floating_point()) {
    EXPECT_TRUE(back.equal(on_cpu)) << what;
    return;
  }
  const double scale = std::max(1.0, on_cpu.abs().max().item<double>());
  EXPECT_LE((back - on_cpu).abs().max().item<double>(), kTolerance * scale) << what;
}

// Text features as a text encoder gives them: the second caption shorter than the first.
model::TextFeatures random_text(int64_t width, int64_t pooled_dim) {
  model::TextFeatures f;
  f.pooled = torch::randn({kBatch, pooled_dim});
  f.tokens = torch::randn({kBatch, kTextTokens, width});
  f.padding_mask = torch::arange(kTextTokens).unsqueeze(0).ge(torch::tensor({kTextTokens, int64_t{3}}).unsqueeze(1));
  f.tokens.masked_fill_(f.padding_mask.unsqueeze(-1), 0.0);
  return f;
}

model::TextFeatures to_device(const model::TextFeatures& f, const torch::Device& device) {
  return {f.pooled.to(device), f.tokens.to(device), f.padding_mask.to(device)};
}

// The first sample has no memory, the second 2 tokens of it (a multiple of each
// transformer's R) and padding after 8 tokens.
torch::Tensor memory_lengths() { return torch::tensor({int64_t{0}, int64_t{2}}); }
torch::Tensor padding() { return torch::arange(kTokens).unsqueeze(0).ge(torch::tensor({kTokens, int64_t{8}}).unsqueeze(1)); }

class DeviceParity : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!torch::cuda::is_available()) GTEST_SKIP() << "no CUDA device";
    // TF32 rounds float32 products to 10-bit mantissas (~1e-3): off for cuBLAS by default
    // since LibTorch 1.12, on for cuDNN (convolutions, GRUs). Both off, as on the CPU.
    auto& context = at::globalContext();
    tf32_cublas_ = context.allowTF32CuBLAS();
    tf32_cudnn_ = context.allowTF32CuDNN();
    context.setAllowTF32CuBLAS(false);
    context.setAllowTF32CuDNN(false);
    restore_tf32_ = true;
    config_ = test::tiny_config(dir_.path());
  }
  void TearDown() override {
    if (!restore_tf32_) return;
    at::globalContext().setAllowTF32CuBLAS(tf32_cublas_);
    at::globalContext().setAllowTF32CuDNN(tf32_cudnn_);
  }

  // The run's text encoder on the CPU, in eval mode (RUN_DIR/text gets its vocabulary).
  std::shared_ptr<text::TextEncoder> text_encoder() {
    auto encoder = runtime::create_text_encoder(train::run_models(config_), kCaptions, torch::kCPU);
    encoder->model->eval();
    return encoder;
  }

  const torch::Device cuda_{torch::kCUDA};
  test::ScratchDir dir_{"device_parity"};
  train::RunConfig config_;
  torch::NoGradGuard no_grad_;

 private:
  bool restore_tf32_ = false, tf32_cublas_ = false, tf32_cudnn_ = false;
};

TEST_F(DeviceParity, TokenizerEncodesAndDecodesAsOnTheCpu) {
  model::Tokenizer cpu(config_.tokenizer);
  cpu->eval();
  model::Tokenizer cuda = copy_to(cpu, cuda_);
  const torch::Tensor features = torch::randn({kBatch, kFrames, cpu->options.conv().input_dim()});

  // Tokens must be equal: at this test's seed every token's nearest code is nearer than
  // the next by at least 0.4 % of its distance, far more than float32 rounding can change.
  const model::TokenizerOutput expected = cpu->forward(features), got = cuda->forward(features.to(cuda_));
  expect_same(expected.latents, got.latents, "forward: latents");
  expect_same(expected.quantization.indices, got.quantization.indices, "forward: tokens");
  expect_same(expected.reconstruction, got.reconstruction, "forward: reconstruction");

  const torch::Tensor tokens = cpu->tokenize(features);
  expect_same(tokens, cuda->tokenize(features.to(cuda_)), "tokenize");
  expect_same(cpu->detokenize(tokens), cuda->detokenize(tokens.to(cuda_)), "detokenize");
  // Streaming, where each chunk continues the state the last one left.
  model::DecoderState cpu_state, cuda_state;
  for (const int64_t first : {0, 1}) {
    const torch::Tensor chunk = tokens.narrow(2, first * 2, 2);
    expect_same(cpu->detokenize_stream(chunk, cpu_state), cuda->detokenize_stream(chunk.to(cuda_), cuda_state),
                "detokenize_stream, chunk " + std::to_string(first));
  }
}

TEST_F(DeviceParity, TextEncoderEncodesAsOnTheCpu) {
  const auto cpu = text_encoder();
  const auto cuda = runtime::create_text_encoder(train::run_models(config_), {}, torch::kCPU);  // the vocabulary cpu wrote
  cuda->model = copy_to(cpu->model, cuda_);
  const model::TextFeatures expected = cpu->encode(kCaptions), got = cuda->encode(kCaptions);
  expect_same(expected.pooled, got.pooled, "pooled");
  expect_same(expected.tokens, got.tokens, "tokens");
  expect_same(expected.padding_mask, got.padding_mask, "padding mask");
}

TEST_F(DeviceParity, MaskTransformerPredictsAsOnTheCpu) {
  const auto text = text_encoder();
  model::MaskTransformer cpu(runtime::mask_options(train::run_models(config_), *text));
  cpu->eval();
  model::MaskTransformer cuda = copy_to(cpu, cuda_);
  const model::TextFeatures features = random_text(text->width(), text->pooled_dim());
  const torch::Tensor drop = torch::tensor({false, true});  // the second row: the learned null condition
  // Codes, [MASK] over part of the target, [PAD] after the second row's 8 tokens.
  torch::Tensor ids = torch::randint(cpu->options.codebook_size(), {kBatch, kTokens}, torch::kInt64);
  ids.narrow(1, 4, 4).fill_(cpu->options.mask_id());
  ids.masked_fill_(padding(), cpu->options.pad_id());

  const torch::Tensor expected = cpu(ids, memory_lengths(), cpu->backbone->encode_text(features, drop));
  const torch::Tensor got = cuda(ids.to(cuda_), memory_lengths().to(cuda_),
                                 cuda->backbone->encode_text(to_device(features, cuda_), drop.to(cuda_)));
  expect_same(expected, got, "logits");
}

TEST_F(DeviceParity, ResidualTransformerPredictsAsOnTheCpu) {
  const auto text = text_encoder();
  model::ResidualTransformer cpu(runtime::residual_options(train::run_models(config_), *text));
  cpu->eval();
  model::ResidualTransformer cuda = copy_to(cpu, cuda_);
  const model::TextFeatures features = random_text(text->width(), text->pooled_dim());
  const int64_t q = cpu->options.num_quantizers();
  const torch::Tensor codes = torch::randint(cpu->options.codebook_size(), {kBatch, q, kTokens}, torch::kInt64);
  const auto predict = [&](model::ResidualTransformer& model, const torch::Tensor& layers, const torch::Device& device) {
    return model(codes.to(device), layers.to(device), memory_lengths().to(device), padding().to(device),
                 model->backbone->encode_text(to_device(features, device)));
  };
  // Rows predicting different layers (a product per layer), then one layer for every row
  // (as in decoding: one product).
  const torch::Tensor mixed = torch::tensor({int64_t{1}, q - 1}), same = torch::full({kBatch}, q - 1, torch::kInt64);
  expect_same(predict(cpu, mixed, torch::kCPU), predict(cuda, mixed, cuda_), "logits of layers 1 and Q - 1");
  expect_same(predict(cpu, same, torch::kCPU), predict(cuda, same, cuda_), "logits of layer Q - 1 for every row");
}

TEST_F(DeviceParity, LengthEstimatorPredictsAsOnTheCpu) {
  const auto text = text_encoder();
  model::LengthEstimator cpu(runtime::length_options(train::run_models(config_), *text));
  cpu->eval();
  model::LengthEstimator cuda = copy_to(cpu, cuda_);
  const torch::Tensor pooled = torch::randn({kBatch, text->pooled_dim()});
  expect_same(cpu(pooled), cuda(pooled.to(cuda_)), "length logits");
}

TEST_F(DeviceParity, EvaluatorEmbedsTextsAndMotionsAsOnTheCpu) {
  eval::Evaluator cpu(config_.evaluator.network);  // the matching model a run trains: no official weights needed
  cpu->eval();
  eval::Evaluator cuda = copy_to(cpu, cuda_);
  const eval::EvaluatorOptions& o = cpu->options;
  // Lengths differ within the batch: the packed GRUs stop at each row's own.
  const torch::Tensor motion = torch::randn({kBatch, kFrames, motion::kFeatureDim});
  const torch::Tensor frames = torch::tensor({kFrames, int64_t{12}});
  expect_same(cpu->motion_embedding(motion, frames), cuda->motion_embedding(motion.to(cuda_), frames.to(cuda_)),
              "motion embedding");
  const torch::Tensor words = torch::randint(o.vocabulary(), {kBatch, 22}, torch::kInt64);
  const torch::Tensor pos = torch::randint(o.pos_classes(), {kBatch, 22}, torch::kInt64);
  const torch::Tensor lengths = torch::tensor({int64_t{9}, int64_t{5}});
  expect_same(cpu->text_embedding(words, pos, lengths),
              cuda->text_embedding(words.to(cuda_), pos.to(cuda_), lengths.to(cuda_)), "text embedding");
}

}  // namespace
}  // namespace ms
