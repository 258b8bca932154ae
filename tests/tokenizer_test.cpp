// The causal RVQ-VAE tokenizer: causal convs, streaming, residual VQ, code masking,
// double-round training, and a tiny overfit.
#include "src/model/vq/tokenizer.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <chrono>
#include <cmath>
#include <random>
#include <vector>

#include "src/model/vq/causal_conv.h"
#include "src/model/inference_weights.h"
#include "src/model/nn/backend.h"
#include "src/model/nn/precision.h"
#include "src/model/vq/rvq.h"
#include "src/util/error.h"
#include "tests/test_support.h"

namespace ms::model {
namespace {

using namespace ms::kernels;

// A model small enough for many forward passes on one CPU thread.
TokenizerOptions small_options(int64_t width = 16, double dropout = 0.2, double code_mask = 0.0) {
  TokenizerOptions o;
  o.conv().input_dim(6).width(width).dropout(0.0);  // deterministic in training mode too
  o.quantizer().num_quantizers(3).codebook_size(32).quantizer_dropout_prob(dropout).code_mask_fraction(code_mask);
  return o;
}

double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).abs().max().item<double>();
}

// Random chunk lengths (0 and lengths not aligned to 4 included) summing to `total`.
std::vector<int64_t> random_chunks(int64_t total, std::mt19937& rng, int64_t longest = 9) {
  std::uniform_int_distribution<int64_t> length(0, longest);
  std::vector<int64_t> chunks;
  for (int64_t left = total; left > 0;) {
    const int64_t n = std::min(left, length(rng));
    chunks.push_back(n);
    left -= n;
  }
  return chunks;
}

// Smooth random curves, (B, T, D): a few sinusoids per channel, about unit variance.
torch::Tensor smooth_sequences(int64_t batch, int64_t frames, int64_t dim) {
  const torch::Tensor time = torch::arange(frames, torch::kFloat).view({1, frames, 1, 1});
  const torch::Tensor frequency = torch::rand({batch, 1, dim, 3}) * 0.12 + 0.02;  // cycles / frame
  const torch::Tensor phase = torch::rand({batch, 1, dim, 3}) * 2 * M_PI;
  const torch::Tensor amplitude = torch::randn({batch, 1, dim, 3}) * 0.8;
  return (amplitude * torch::sin(2 * M_PI * frequency * time + phase)).sum(3);
}

// For each row of `rows`: the max-abs distance to the nearest row of `candidates`
// (computed directly: cdist's matrix-product shortcut is only accurate to ~1e-3).
torch::Tensor distance_to_nearest(const torch::Tensor& rows, const torch::Tensor& candidates) {
  return std::get<0>((rows.unsqueeze(1) - candidates.unsqueeze(0)).abs().amax(2).min(1));
}

// ----------------------------------------------------------------------------- causal conv

TEST(CausalConv1d, PadsOnTheLeftOnly) {
  CausalConv1d conv(CausalConv1dOptions(1, 1, 3));
  torch::NoGradGuard no_grad;
  conv->conv->weight.copy_(torch::tensor({1.0f, 2.0f, 3.0f}).view({1, 1, 3}));
  conv->conv->bias.zero_();
  // An impulse at frame 0: out[t] = w[2 - t]. Symmetric padding would give out[0] = 2.
  const torch::Tensor impulse = torch::tensor({1.0f, 0.0f, 0.0f, 0.0f, 0.0f}).view({1, 5, 1});
  const torch::Tensor out = conv(impulse).flatten();
  EXPECT_TRUE(torch::equal(out, torch::tensor({3.0f, 2.0f, 1.0f, 0.0f, 0.0f}))) << out;
}

TEST(CausalConv1d, EqualsLibTorchsConvolutionOnTheLeftPaddedInputInBothPrecisions) {
  // Against torch::conv1d in float64 on (B, C, T) with the causal padding, forward and both
  // gradients, for every kind of window the tokenizer uses: in float32 (LibTorch's
  // convolution) and under bfloat16 autocast (the taps-side-by-side product), on inputs and
  // weights that bfloat16 represents exactly, so only the products' rounding differs.
  const auto representable = [](const torch::Tensor& x) { return x.to(torch::kBFloat16).to(torch::kFloat); };
  for (const auto& options : {CausalConv1dOptions(5, 7, 1), CausalConv1dOptions(5, 7, 3),
                              CausalConv1dOptions(5, 7, 3).dilation(9), CausalConv1dOptions(5, 7, 4).stride(2),
                              CausalConv1dOptions(5, 7, 6).stride(3).dilation(2)}) {
    CausalConv1d conv(options);
    {
      torch::NoGradGuard no_grad;
      for (auto& p : conv->parameters()) p.copy_(representable(p));
    }
    const torch::Tensor input = representable(torch::randn({3, 23, 5})).requires_grad_(true);
    const torch::Tensor weight = conv->conv->weight;

    const torch::Tensor input64 = input.detach().to(torch::kDouble).requires_grad_(true);
    const torch::Tensor weight64 = weight.detach().to(torch::kDouble).requires_grad_(true);
    const torch::Tensor padded = torch::constant_pad_nd(input64.transpose(1, 2), {conv->left_padding(), 0});
    const torch::Tensor reference =
        torch::nn::functional::conv1d(padded, weight64,
                                      torch::nn::functional::Conv1dFuncOptions()
                                          .bias(conv->conv->bias.detach().to(torch::kDouble))
                                          .stride(options.stride())
                                          .dilation(options.dilation()))
            .transpose(1, 2);
    const torch::Tensor upstream = representable(torch::randn(reference.sizes())).to(torch::kDouble);
    const auto reference_grads = torch::autograd::grad({reference}, {input64, weight64}, {upstream});
    const auto relative = [](const torch::Tensor& ours, const torch::Tensor& expected) {
      return max_abs_diff(ours.to(torch::kDouble), expected) / expected.abs().max().item<double>();
    };
    for (const Precision precision : {Precision::kFloat32, Precision::kBFloat16}) {
      torch::Tensor ours;
      {
        PrecisionScope scope(precision, torch::kCPU);
        ours = conv(input);
      }
      const auto grads = torch::autograd::grad({ours}, {input, weight}, {upstream.to(ours.scalar_type())});
      ASSERT_EQ(ours.sizes(), reference.sizes());
      EXPECT_EQ(ours.size(1), 23 / options.stride());
      // bfloat16: its 2^-8 rounding of the products' inputs and outputs (up to 1.6 % of the
      // largest weight gradient measured); a wrong tap or stride is off by the whole value.
      const double tolerance = precision == Precision::kFloat32 ? 1e-6 : 3e-2;
      EXPECT_LT(relative(ours, reference), tolerance) << precision_name(precision);
      EXPECT_LT(relative(grads[0], reference_grads[0]), tolerance) << precision_name(precision);
      EXPECT_LT(relative(grads[1], reference_grads[1]), tolerance) << precision_name(precision);
    }
    // Prepared for inference by the backend (packed by the kernels): the same window without gradients.
    conv->prepared = backend().prepare_product(conv->tap_major_weight(), conv->conv->bias, conv->conv->weight);
    torch::NoGradGuard no_grad;
    const PrecisionScope bfloat16(Precision::kBFloat16, torch::kCPU);
    EXPECT_LT(relative(conv(input), reference), 3e-2) << "packed";
  }
}

TEST(CausalConv1d, StridedOutputSeesItsStrideBlockAndNothingLater) {
  CausalConv1d conv(CausalConv1dOptions(3, 4, 4).stride(2));
  conv->to(torch::kDouble);
  torch::NoGradGuard no_grad;
  const int64_t frames = 15;
  const torch::Tensor input = torch::randn({1, frames, 3}, torch::kDouble);
  const torch::Tensor base = conv(input);
  ASSERT_EQ(base.size(1), frames / 2);
  for (int64_t f = 0; f < 2 * (frames / 2); ++f) {
    torch::Tensor changed = input.clone();
    changed.select(1, f).add_(1.0);
    const torch::Tensor diff = (conv(changed) - base).abs().amax({0, 2});
    // Output t reads frames 2t-2 .. 2t+1: the first output frame f reaches is floor(f / 2).
    for (int64_t t = 0; t < f / 2; ++t) EXPECT_EQ(diff[t].item<double>(), 0.0) << "frame " << f << " output " << t;
    EXPECT_GT(diff[f / 2].item<double>(), 1e-6) << "frame " << f;
  }
}

TEST(CausalConv1d, StreamMatchesWholeSequence) {
  std::mt19937 rng(2);
  for (const auto& options : {CausalConv1dOptions(3, 5, 4).stride(2), CausalConv1dOptions(3, 5, 3).dilation(9),
                              CausalConv1dOptions(3, 5, 6).stride(3).dilation(2), CausalConv1dOptions(3, 5, 1)}) {
    CausalConv1d conv(options);
    torch::NoGradGuard no_grad;
    const torch::Tensor input = torch::randn({2, 61, 3});
    CausalConv1dState state;
    std::vector<torch::Tensor> pieces;
    int64_t offset = 0, emitted = 0;
    for (int64_t n : random_chunks(61, rng)) {
      pieces.push_back(conv->stream(input.narrow(1, offset, n), state));
      offset += n;
      emitted += pieces.back().size(1);
      EXPECT_EQ(emitted, offset / options.stride()) << "an output comes as soon as its stride block is complete";
    }
    const torch::Tensor streamed = torch::cat(pieces, 1);
    const torch::Tensor whole = conv(input);
    ASSERT_EQ(streamed.sizes(), whole.sizes());
    EXPECT_LT(max_abs_diff(streamed, whole), 1e-5);
  }
}

// ----------------------------------------------------------------------------- causality

TEST(TokenizerCausality, LatentDependsOnlyOnFramesUpToItsLastFrame) {
  MotionEncoder encoder(small_options().conv());
  encoder->to(torch::kDouble);
  torch::NoGradGuard no_grad;
  const int64_t frames = 32;
  const torch::Tensor features = torch::randn({1, frames, 6}, torch::kDouble);
  const torch::Tensor base = encoder(features);
  ASSERT_EQ(base.size(1), frames / 4);
  for (int64_t f = 0; f < frames; ++f) {
    torch::Tensor changed = features.clone();
    changed.select(1, f).add_(1.0);
    const torch::Tensor diff = (encoder(changed) - base).abs().amax({0, 2});
    // Latent t reads frames <= 4t+3: changing frame f leaves latents t < floor(f/4)
    // bit-identical and does change latent floor(f/4) (the bound is tight).
    for (int64_t t = 0; t < f / 4; ++t) EXPECT_EQ(diff[t].item<double>(), 0.0) << "frame " << f << " latent " << t;
    EXPECT_GT(diff[f / 4].item<double>(), 1e-9) << "frame " << f;
  }
}

TEST(TokenizerCausality, DecodedFrameDependsOnlyOnLatentsUpToItsToken) {
  MotionDecoder decoder(small_options().conv());
  decoder->to(torch::kDouble);
  torch::NoGradGuard no_grad;
  const int64_t tokens = 8;
  const torch::Tensor latents = torch::randn({1, tokens, 8}, torch::kDouble);
  const torch::Tensor base = decoder(latents);
  ASSERT_EQ(base.size(1), 4 * tokens);
  for (int64_t t = 0; t < tokens; ++t) {
    torch::Tensor changed = latents.clone();
    changed.select(1, t).add_(1.0);
    const torch::Tensor diff = (decoder(changed) - base).abs().amax({0, 2});
    // Frames before 4t are bit-identical; each of the token's own frames 4t..4t+3 changes.
    for (int64_t f = 0; f < 4 * t; ++f) EXPECT_EQ(diff[f].item<double>(), 0.0) << "latent " << t << " frame " << f;
    for (int64_t f = 4 * t; f < 4 * t + 4; ++f) EXPECT_GT(diff[f].item<double>(), 1e-9) << "latent " << t;
  }
}

// ----------------------------------------------------------------------------- streaming

TEST(TokenizerStreaming, EncoderChunksMatchWholeSequence) {
  std::mt19937 rng(5);
  MotionEncoder encoder(small_options(32).conv());
  torch::NoGradGuard no_grad;
  const int64_t frames = 77;
  const torch::Tensor features = torch::randn({2, frames, 6});
  const torch::Tensor whole = encoder(features);
  for (int trial = 0; trial < 4; ++trial) {
    EncoderState state;
    std::vector<torch::Tensor> pieces;
    int64_t seen = 0, emitted = 0;
    for (int64_t n : random_chunks(frames, rng)) {
      pieces.push_back(encoder->stream(features.narrow(1, seen, n), state));
      seen += n;
      emitted += pieces.back().size(1);
      EXPECT_EQ(emitted, seen / 4) << "a latent is emitted as soon as its 4th frame arrives";
    }
    const torch::Tensor streamed = torch::cat(pieces, 1);
    ASSERT_EQ(streamed.sizes(), whole.sizes());
    const double diff = max_abs_diff(streamed, whole);
    EXPECT_LT(diff, 1e-5);
    if (trial == 0) std::cout << "[ encoder stream vs whole, float ] max |diff| = " << diff << "\n";
  }
}

TEST(TokenizerStreaming, DecoderChunksMatchWholeSequence) {
  std::mt19937 rng(6);
  MotionDecoder decoder(small_options(32).conv());
  torch::NoGradGuard no_grad;
  const int64_t tokens = 23;
  const torch::Tensor latents = torch::randn({2, tokens, 8});
  const torch::Tensor whole = decoder(latents);
  for (int trial = 0; trial < 4; ++trial) {
    DecoderState state;
    std::vector<torch::Tensor> pieces;
    int64_t offset = 0;
    for (int64_t n : random_chunks(tokens, rng, 5)) {
      pieces.push_back(decoder->stream(latents.narrow(1, offset, n), state));
      offset += n;
      EXPECT_EQ(pieces.back().size(1), 4 * n) << "every frame of a token comes out with the token";
    }
    const torch::Tensor streamed = torch::cat(pieces, 1);
    ASSERT_EQ(streamed.sizes(), whole.sizes());
    const double diff = max_abs_diff(streamed, whole);
    EXPECT_LT(diff, 1e-5);
    if (trial == 0) std::cout << "[ decoder stream vs whole, float ] max |diff| = " << diff << "\n";
  }
}

TEST(TokenizerStreaming, TokenizeAndDetokenizeStreamsMatchWholeSequence) {
  std::mt19937 rng(7);
  Tokenizer tokenizer(small_options());
  tokenizer->to(torch::kDouble);
  tokenizer->eval();
  const torch::Tensor features = torch::randn({2, 50, 6}, torch::kDouble);
  const torch::Tensor tokens = tokenizer->tokenize(features);
  EncoderState encoder_state;
  std::vector<torch::Tensor> token_pieces;
  int64_t offset = 0;
  for (int64_t n : random_chunks(50, rng)) {
    token_pieces.push_back(tokenizer->tokenize_stream(features.narrow(1, offset, n), encoder_state));
    offset += n;
  }
  EXPECT_TRUE(torch::equal(torch::cat(token_pieces, 2), tokens));

  torch::NoGradGuard no_grad;
  DecoderState decoder_state;
  std::vector<torch::Tensor> frame_pieces;
  for (int64_t start = 0, n = 0; start < tokens.size(2); start += n) {
    n = std::min<int64_t>(1 + start % 3, tokens.size(2) - start);
    frame_pieces.push_back(tokenizer->detokenize_stream(tokens.narrow(2, start, n), decoder_state));
  }
  EXPECT_LT(max_abs_diff(torch::cat(frame_pieces, 1), tokenizer->detokenize(tokens)), 1e-10);
}

// With two threads a streamed chunk's bfloat16 convolutions run on a kernel team
// (kernels/kernel_team.h): the frames are those of one thread, bit for bit.
TEST(TokenizerStreaming, Bfloat16ChunksAreTheSameOnOneAndTwoThreads) {
  Tokenizer tokenizer(small_options(128, 0.0));  // products of 4 column blocks: split in two
  tokenizer->eval();
  const torch::Tensor tokens = tokenizer->tokenize(torch::randn({1, 40, 6}));
  store_matmul_weights_for_inference(*tokenizer, Precision::kBFloat16);
  const auto [one, two] = ms::test::on_one_then_two_threads([&] {
    torch::InferenceMode inference;
    const PrecisionScope scope(Precision::kBFloat16, torch::kCPU);
    DecoderState state;
    std::vector<torch::Tensor> chunks;
    for (int64_t start = 0; start < tokens.size(2); start += 2)
      chunks.push_back(tokenizer->detokenize_stream(tokens.narrow(2, start, 2), state));
    return torch::cat(chunks, 1);
  }, ms::test::TwoThreads::kOnARunningKernelTeam);
  EXPECT_EQ(one.size(1), 40);
  EXPECT_TRUE(two.equal(one));
  EXPECT_GT(one.abs().sum().item<double>(), 0.0);
}

// ----------------------------------------------------------------------------- residual VQ

ResidualVQ tiny_rvq(int64_t dim, int64_t layers, int64_t size, double decay) {
  return ResidualVQ(ResidualVQOptions(dim, layers, size).ema_decay(decay).quantizer_dropout_prob(0.0));
}

TEST(Rvq, FirstBatchInitialisesEachLayerWithItsInputVectors) {
  // Decay 1 freezes the EMA, so the codebooks stay exactly as initialised.
  ResidualVQ rvq = tiny_rvq(4, 2, 16, 1.0);
  const torch::Tensor latents = torch::randn({2, 32, 4});
  EXPECT_FALSE(rvq->layer_initialised(0));
  rvq->forward(latents);
  ASSERT_TRUE(rvq->layer_initialised(0) && rvq->layer_initialised(1));
  const torch::Tensor vectors = latents.reshape({-1, 4});
  const torch::Tensor book0 = rvq->codebook(0);
  EXPECT_LT(distance_to_nearest(book0, vectors).max().item<double>(), 1e-5);
  // 64 vectors for 16 codes: drawn without replacement, so 16 different vectors.
  EXPECT_GT((torch::cdist(book0, book0) + torch::eye(16) * 1e9).min().item<double>(), 1e-4);
  // Layer 1 starts from layer 1's inputs: the residuals x - q0(x).
  const torch::Tensor codes0 = rvq->quantize(latents).select(1, 0).flatten();
  const torch::Tensor residuals = vectors - book0.index_select(0, codes0);
  EXPECT_LT(distance_to_nearest(rvq->codebook(1), residuals).max().item<double>(), 1e-5);
  EXPECT_GT(distance_to_nearest(rvq->codebook(1), vectors).max().item<double>(), 1e-3);
}

TEST(Rvq, EmaUpdateMatchesHandComputation) {
  ResidualVQ rvq = tiny_rvq(2, 1, 2, 0.5);
  rvq->to(torch::kDouble);
  const auto f64 = torch::kDouble;
  rvq->forward(torch::tensor({0.0, 0.0, 10.0, 0.0}, f64).view({1, 2, 2}));  // initialises {a, b}
  rvq->update_codebooks();
  const int64_t a = rvq->codebook(0)[0][0].item<double>() < 5.0 ? 0 : 1, b = 1 - a;
  // Second batch: two vectors nearest a=(0,0), two nearest b=(10,0).
  rvq->forward(torch::tensor({1.0, 1.0, -1.0, 1.0, 9.0, 0.0, 11.0, 2.0}, f64).view({1, 4, 2}));
  rvq->update_codebooks();
  // By hand, decay 0.5: counts 0.5·1 + 0.5·2 = 1.5 each; sums a = 0.5·(0,0) + 0.5·(0,2) = (0,1),
  // b = 0.5·(10,0) + 0.5·(20,2) = (15,1); Laplace: n = 3, smoothed = (1.5+ε)/(n+2ε)·n = 1.5.
  const double eps = 1e-5, n = 3.0, smoothed = (1.5 + eps) / (n + 2 * eps) * n;
  EXPECT_NEAR(rvq->ema_counts(0)[a].item<double>(), 1.5, 1e-12);
  EXPECT_NEAR(rvq->ema_counts(0)[b].item<double>(), 1.5, 1e-12);
  EXPECT_TRUE(torch::allclose(rvq->ema_sums(0)[a], torch::tensor({0.0, 1.0}, f64)));
  EXPECT_TRUE(torch::allclose(rvq->ema_sums(0)[b], torch::tensor({15.0, 1.0}, f64)));
  EXPECT_TRUE(torch::allclose(rvq->codebook(0)[a], torch::tensor({0.0, 1.0 / smoothed}, f64), 0, 1e-12));
  EXPECT_TRUE(torch::allclose(rvq->codebook(0)[b], torch::tensor({15.0 / smoothed, 1.0 / smoothed}, f64), 0, 1e-12));
}

// A step cut into micro-batches updates the codebook once, from the statistics of all.
TEST(Rvq, MicroBatchesUpdateTheCodebookLikeTheirWholeBatch) {
  const auto f64 = torch::kDouble;
  const torch::Tensor first = torch::tensor({0.0, 0.0, 10.0, 0.0}, f64).view({1, 2, 2});
  const torch::Tensor half1 = torch::tensor({1.0, 1.0, 9.0, 0.0}, f64).view({1, 2, 2});
  const torch::Tensor half2 = torch::tensor({-1.0, 1.0, 11.0, 2.0}, f64).view({1, 2, 2});
  torch::manual_seed(3);
  ResidualVQ whole = tiny_rvq(2, 1, 2, 0.5), split = tiny_rvq(2, 1, 2, 0.5);
  for (ResidualVQ* rvq : {&whole, &split}) {
    (*rvq)->to(f64);
    torch::manual_seed(4);
    (*rvq)->forward(first);
    (*rvq)->update_codebooks();
  }
  whole->forward(torch::cat({half1, half2}, 1));
  whole->update_codebooks();
  split->forward(half1);
  const torch::Tensor before = split->codebook(0).clone();
  split->forward(half2);
  EXPECT_TRUE(torch::equal(split->codebook(0), before)) << "the second micro-batch sees the step's codebook";
  split->update_codebooks();
  EXPECT_TRUE(torch::allclose(split->codebook(0), whole->codebook(0), 0, 1e-12));
  EXPECT_TRUE(torch::allclose(split->ema_counts(0), whole->ema_counts(0), 0, 1e-12));
  EXPECT_FALSE(torch::equal(split->codebook(0), before));
  split->update_codebooks();  // nothing gathered: no change
  EXPECT_TRUE(torch::allclose(split->codebook(0), whole->codebook(0), 0, 1e-12));
}

TEST(Rvq, DeadCodeIsResetToAVectorOfTheCurrentBatch) {
  // Decay 3/4: after the first batch each count is exactly 0.75·1 + 0.25·1 = 1 (alive).
  ResidualVQ rvq = tiny_rvq(2, 1, 4, 0.75);
  rvq->forward(torch::tensor({0.f, 0.f, 10.f, 0.f, 0.f, 10.f, 10.f, 10.f}).view({1, 4, 2}));
  rvq->update_codebooks();
  const torch::Tensor origin = torch::zeros({1, 2});
  ASSERT_LT(distance_to_nearest(origin, rvq->codebook(0)).item<double>(), 1e-5);
  const int64_t live = torch::cdist(origin, rvq->codebook(0)).argmin().item<int64_t>();
  // Every vector of the second batch is nearest the code at the origin: the other three
  // codes' counts decay to 0.75 < 1, so they are dead and restart at this batch's vectors.
  const torch::Tensor batch = torch::tensor({0.1f, 0.f, -0.1f, 0.f, 0.f, 0.1f, 0.f, -0.1f}).view({4, 2});
  rvq->forward(batch.view({1, 4, 2}));
  rvq->update_codebooks();
  for (int64_t code = 0; code < 4; ++code) {
    if (code == live) {
      EXPECT_NEAR(rvq->ema_counts(0)[code].item<double>(), 0.75 + 0.25 * 4, 1e-6);
      continue;
    }
    EXPECT_LT(distance_to_nearest(rvq->codebook(0)[code].unsqueeze(0), batch).item<double>(), 1e-7) << code;
    EXPECT_EQ(rvq->ema_counts(0)[code].item<double>(), 1.0) << "restarts as if assigned its vector once";
    EXPECT_TRUE(torch::equal(rvq->ema_sums(0)[code], rvq->codebook(0)[code]));
  }
}

TEST(Rvq, ResidualShrinksLayerByLayer) {
  ResidualVQ rvq = tiny_rvq(8, 4, 32, 0.9);
  const torch::Tensor latents = smooth_sequences(4, 64, 8);
  for (int step = 0; step < 10; ++step) {
    rvq->forward(latents);
    rvq->update_codebooks();
  }
  rvq->eval();
  const torch::Tensor tokens = rvq->quantize(latents);
  std::vector<double> errors{latents.pow(2).mean().item<double>()};
  for (int64_t q = 1; q <= 4; ++q)
    errors.push_back((latents - rvq->dequantize(tokens.narrow(1, 0, q))).pow(2).mean().item<double>());
  for (int64_t q = 1; q <= 4; ++q) EXPECT_LT(errors[q], 0.9 * errors[q - 1]) << "layer " << q;
  EXPECT_LT(errors[4], 0.2 * errors[0]);
  std::cout << "[ rvq mse by layers 0..4 ] " << errors[0] << " " << errors[1] << " " << errors[2] << " "
            << errors[3] << " " << errors[4] << "\n";
  // The eval forward agrees with quantize / dequantize.
  const ResidualVQOutput out = rvq->forward(latents);
  EXPECT_TRUE(torch::equal(out.indices, tokens));
  EXPECT_LT(max_abs_diff(out.quantized, rvq->dequantize(tokens)), 1e-5);
}

TEST(Rvq, StraightThroughGradientIsIdentity) {
  ResidualVQ rvq = tiny_rvq(4, 3, 8, 0.99);  // 16 vectors for 8 codes: some error left to commit
  const torch::Tensor latents = torch::randn({2, 8, 4}, torch::requires_grad());
  const torch::Tensor weights = torch::randn({2, 8, 4});
  const ResidualVQOutput out = rvq->forward(latents);
  (out.quantized * weights).sum().backward();
  EXPECT_TRUE(torch::equal(latents.grad(), weights));
  EXPECT_GT(out.commit_loss.item<double>(), 0.0);
  EXPECT_EQ(out.codebook_loss.item<double>(), 0.0) << "EMA mode has no codebook loss";
  EXPECT_EQ(rvq->named_parameters().size(), 0u) << "EMA codebooks are buffers";
}

TEST(Rvq, CodebookLossModeTrainsTheCodebookByGradient) {
  ResidualVQ rvq(ResidualVQOptions(4, 2, 16).codebook_mode(CodebookMode::kLoss).quantizer_dropout_prob(0.0));
  ASSERT_EQ(rvq->named_parameters().size(), 1u);
  rvq->forward(torch::randn({2, 16, 4}));  // first batch initialises (codes = its vectors)
  // A new batch: no vector coincides with its code, so every used code gets a gradient.
  const ResidualVQOutput out = rvq->forward(torch::randn({2, 16, 4}));
  EXPECT_GT(out.codebook_loss.item<double>(), 0.0);
  out.codebook_loss.backward();
  const torch::Tensor grad = rvq->parameters()[0].grad();
  ASSERT_TRUE(grad.defined());
  // Only codes that were used get a gradient.
  const torch::Tensor used0 = torch::zeros({16}, torch::kBool).index_fill_(0, out.indices.select(1, 0).flatten(), true);
  EXPECT_TRUE(torch::equal(grad[0].abs().sum(1) > 0, used0));
}

TEST(Rvq, QuantizerDropoutKeepsTheExpectedNumberOfLayers) {
  ResidualVQ rvq(ResidualVQOptions(2, 4, 8).quantizer_dropout_prob(0.5));
  const torch::Tensor latents = torch::randn({1, 8, 2});
  std::vector<int> histogram(5, 0);
  const int draws = 1000;
  for (int i = 0; i < draws; ++i) {
    const ResidualVQOutput out = rvq->forward(latents);
    ASSERT_EQ(out.indices.size(1), out.active_layers);
    ASSERT_EQ(out.perplexity.size(0), out.active_layers);
    ++histogram[out.active_layers];
  }
  // P(all 4) = 0.5 + 0.5/4, P(k < 4 layers) = 0.5/4 each.
  // Tolerances are about 3.3 standard deviations of a frequency over 1000 draws.
  EXPECT_NEAR(histogram[4] / double(draws), 0.625, 0.05);
  for (int k = 1; k < 4; ++k) EXPECT_NEAR(histogram[k] / double(draws), 0.125, 0.035) << k;
  rvq->eval();
  EXPECT_EQ(rvq->forward(latents).active_layers, 4);
}

TEST(Rvq, CodeMaskingReplacesTheConfiguredFractionWithCodesInRange) {
  const double fraction = 0.25;
  const int64_t size = 64;
  // Decay 1 keeps the codebooks fixed, so the decoder input can be checked against them.
  ResidualVQ rvq(ResidualVQOptions(4, 3, size).ema_decay(1.0).quantizer_dropout_prob(0.0).code_mask_fraction(fraction));
  const torch::Tensor latents = torch::randn({4, 64, 4});
  std::vector<double> changed(3, 0.0);
  const int draws = 20;
  for (int i = 0; i < draws; ++i) {
    const ResidualVQOutput out = rvq->forward(latents);
    ASSERT_EQ(out.decoder_indices.sizes(), out.indices.sizes());
    EXPECT_GE(out.decoder_indices.min().item<int64_t>(), 0);
    EXPECT_LT(out.decoder_indices.max().item<int64_t>(), size);
    for (int64_t layer = 0; layer < 3; ++layer)
      changed[layer] += (out.decoder_indices.select(1, layer) != out.indices.select(1, layer)).to(torch::kDouble).mean().item<double>();
    EXPECT_LT(max_abs_diff(out.quantized, rvq->dequantize(out.decoder_indices)), 1e-5) << "the decoder sees the masked codes";
  }
  // A replacement draws the original code again with probability 1/K.
  for (int64_t layer = 0; layer < 3; ++layer)
    EXPECT_NEAR(changed[layer] / draws, fraction * (1.0 - 1.0 / size), 0.015) << "layer " << layer;
  rvq->eval();
  const ResidualVQOutput out = rvq->forward(latents);
  EXPECT_TRUE(torch::equal(out.decoder_indices, out.indices)) << "no masking outside training";
}

// ----------------------------------------------------------------------------- double round

TEST(TokenizerDoubleRound, MatchesRoundsRunWithExplicitStates) {
  Tokenizer tokenizer(small_options());
  tokenizer->to(torch::kDouble);
  tokenizer->eval();  // no dropout or masking: the rounds are deterministic
  const torch::Tensor window = torch::randn({2, 40, 6}, torch::kDouble);
  const int64_t split = 16;
  const TokenizerOutput out = tokenizer->forward_double_round(window, split);

  torch::NoGradGuard no_grad;
  EncoderState head_encoder, tail_encoder;  // round 2 starts a fresh encoder
  const torch::Tensor head_tokens = tokenizer->tokenize_stream(window.narrow(1, 0, split), head_encoder);
  const torch::Tensor tail_tokens = tokenizer->tokenize_stream(window.narrow(1, split, 40 - split), tail_encoder);
  DecoderState decoder;  // round 2 continues round 1's decoder
  const torch::Tensor head_frames = tokenizer->detokenize_stream(head_tokens, decoder);
  const torch::Tensor tail_frames = tokenizer->detokenize_stream(tail_tokens, decoder);
  EXPECT_TRUE(torch::equal(out.quantization.indices, torch::cat({head_tokens, tail_tokens}, 2)));
  ASSERT_EQ(out.reconstruction.sizes(), window.sizes());
  EXPECT_LT(max_abs_diff(out.reconstruction, torch::cat({head_frames, tail_frames}, 1)), 1e-10);
}

TEST(TokenizerDoubleRound, ContinuedStatesEqualWholeSequenceWhenEncoderIsNotReset) {
  Tokenizer tokenizer(small_options());
  tokenizer->to(torch::kDouble);
  tokenizer->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor window = torch::randn({2, 40, 6}, torch::kDouble);
  const torch::Tensor tokens = tokenizer->tokenize(window);
  EncoderState encoder;  // continued, not reset
  const torch::Tensor head = tokenizer->tokenize_stream(window.narrow(1, 0, 20), encoder);
  const torch::Tensor tail = tokenizer->tokenize_stream(window.narrow(1, 20, 20), encoder);
  EXPECT_TRUE(torch::equal(torch::cat({head, tail}, 2), tokens));
  DecoderState decoder;
  const torch::Tensor frames = torch::cat({tokenizer->detokenize_stream(head, decoder),
                                           tokenizer->detokenize_stream(tail, decoder)}, 1);
  EXPECT_LT(max_abs_diff(frames, tokenizer->detokenize(tokens)), 1e-10);
}

TEST(TokenizerDoubleRound, ResettingTheEncoderChangesOnlyTailLatents) {
  Tokenizer tokenizer(small_options());
  tokenizer->to(torch::kDouble);
  tokenizer->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor window = torch::randn({2, 48, 6}, torch::kDouble);
  const int64_t split = 20, head_tokens = split / 4;
  const TokenizerOutput plain = tokenizer->forward(window);
  const TokenizerOutput rounds = tokenizer->forward_double_round(window, split);
  const torch::Tensor diff = (plain.latents - rounds.latents).abs().amax({0, 2});
  // (Tolerance, not equality: the two passes run convs of different lengths.)
  for (int64_t t = 0; t < head_tokens; ++t) EXPECT_LT(diff[t].item<double>(), 1e-12) << "head latent " << t;
  // The encoder's receptive field (> 48 frames) spans the whole tail: every tail latent moves.
  for (int64_t t = head_tokens; t < 12; ++t) EXPECT_GT(diff[t].item<double>(), 1e-9) << "tail latent " << t;
  // And the decoder, causal, reproduces the head frames exactly.
  EXPECT_LT(max_abs_diff(plain.reconstruction.narrow(1, 0, split), rounds.reconstruction.narrow(1, 0, split)), 1e-12);
}

TEST(TokenizerDoubleRound, SplitsLieOnTokenBoundariesInsideTheWindow) {
  Tokenizer tokenizer(small_options());
  const torch::Tensor window = torch::randn({1, 24, 6});
  EXPECT_THROW(tokenizer->forward_double_round(window, 0), UsageError);
  EXPECT_THROW(tokenizer->forward_double_round(window, 24), UsageError);
  EXPECT_THROW(tokenizer->forward_double_round(window, 10), UsageError);
  std::vector<int> seen(6, 0);
  for (int i = 0; i < 200; ++i) {
    const int64_t split = tokenizer->sample_split(24);
    ASSERT_TRUE(split > 0 && split < 24 && split % 4 == 0) << split;
    ++seen[split / 4];
  }
  for (int t = 1; t < 6; ++t) EXPECT_GT(seen[t], 0) << "every boundary is drawn";
  EXPECT_THROW(tokenizer->sample_split(7), UsageError);
}

// ----------------------------------------------------------------------------- tokenizer

TEST(Tokenizer, DefaultsArePaperConfiguration) {
  const TokenizerOptions o;
  const MotionConvOptions& c = o.conv();
  EXPECT_EQ(c.input_dim(), 263);
  EXPECT_EQ(c.width(), 512);
  EXPECT_EQ(c.down_t(), 2);
  EXPECT_EQ(c.stride(), 2);
  EXPECT_EQ(c.depth(), 3);
  EXPECT_EQ(c.dilation_growth(), 3);
  EXPECT_DOUBLE_EQ(c.dropout(), 0.2);  // MoMask's residual blocks
  EXPECT_EQ(c.code_dim(), 8);
  const ResidualVQOptions& q = o.rvq_options();
  EXPECT_EQ(q.code_dim(), 8);  // from the conv stack
  EXPECT_EQ(q.num_quantizers(), 6);
  EXPECT_EQ(q.codebook_size(), 1024);
  EXPECT_EQ(q.codebook_mode(), CodebookMode::kEma);
  EXPECT_DOUBLE_EQ(q.ema_decay(), 0.99);
  EXPECT_DOUBLE_EQ(q.commitment_weight(), 0.02);
  EXPECT_DOUBLE_EQ(q.quantizer_dropout_prob(), 0.2);
  EXPECT_DOUBLE_EQ(q.code_mask_fraction(), 0.2);
  EXPECT_EQ(o.frames_per_token(), 4);
  TokenizerOptions bad_mask;
  bad_mask.quantizer().code_mask_fraction(1.5);
  EXPECT_THROW(bad_mask.validate(), UsageError);
  TokenizerOptions no_width;
  no_width.conv().width(0);
  EXPECT_THROW(Tokenizer{no_width}, UsageError);
}

TEST(Tokenizer, PaperConfigurationHasTheDescribedLayers) {
  const Tokenizer tokenizer{TokenizerOptions()};
  const int64_t W = 512, D = 263, d = 8;
  auto conv = [](int64_t in, int64_t out, int64_t k) { return in * out * k + out; };
  const int64_t resnet = 3 * (conv(W, W, 3) + conv(W, W, 1));
  const int64_t encoder = conv(D, W, 3) + 2 * (conv(W, W, 4) + resnet) + conv(W, W, 3) + conv(W, d, 1);
  const int64_t decoder = conv(d, W, 1) + conv(W, W, 3) + 2 * (resnet + conv(W, W, 3)) + conv(W, W, 3) + conv(W, D, 3);
  int64_t parameters = 0;
  for (const auto& p : tokenizer->parameters()) parameters += p.numel();
  EXPECT_EQ(parameters, encoder + decoder) << "EMA codebooks are buffers, not parameters";
  EXPECT_EQ(tokenizer->quantizer->codebook(5).sizes(), (std::vector<int64_t>{1024, 8}));
}

TEST(Tokenizer, ShapesOfForwardTokenizeDetokenize) {
  Tokenizer tokenizer(small_options(16, 0.0));
  const torch::Tensor features = torch::randn({2, 24, 6});
  const TokenizerOutput out = tokenizer->forward(features);
  EXPECT_EQ(out.reconstruction.sizes(), features.sizes());
  EXPECT_EQ(out.latents.sizes(), (std::vector<int64_t>{2, 6, 8}));
  EXPECT_EQ(out.quantization.indices.sizes(), (std::vector<int64_t>{2, 3, 6}));
  EXPECT_EQ(out.quantization.perplexity.sizes(), (std::vector<int64_t>{3}));
  EXPECT_EQ(out.quantization.commit_loss.dim(), 0);
  EXPECT_THROW(tokenizer->forward(torch::randn({2, 26, 6})), UsageError);

  tokenizer->eval();
  const torch::Tensor tokens = tokenizer->tokenize(torch::randn({2, 27, 6}));  // 3 trailing frames: no token
  EXPECT_EQ(tokens.sizes(), (std::vector<int64_t>{2, 3, 6}));
  EXPECT_EQ(tokens.scalar_type(), torch::kLong);
  EXPECT_GE(tokens.min().item<int64_t>(), 0);
  EXPECT_LT(tokens.max().item<int64_t>(), 32);
  EXPECT_EQ(tokenizer->detokenize(tokens).sizes(), (std::vector<int64_t>{2, 24, 6}));
  // The base layer alone (what the mask transformer predicts first) also decodes.
  EXPECT_EQ(tokenizer->detokenize(tokens.narrow(1, 0, 1)).sizes(), (std::vector<int64_t>{2, 24, 6}));
}

TEST(Tokenizer, DeterministicUnderManualSeed) {
  auto run = [] {
    torch::manual_seed(21);
    Tokenizer tokenizer(small_options(16, 0.5, 0.2));
    const torch::Tensor features = torch::randn({2, 16, 6});
    tokenizer->forward(features);
    const TokenizerOutput out = tokenizer->forward_double_round(features, 8);
    return std::make_pair(out.reconstruction.detach(), out.quantization.decoder_indices);
  };
  const auto first = run(), second = run();
  EXPECT_TRUE(torch::equal(first.first, second.first));
  EXPECT_TRUE(torch::equal(first.second, second.second));
}

TEST(Tokenizer, OverfitsFourSmoothSequences) {
  TokenizerOptions options;
  options.conv().input_dim(8).width(32).dropout(0.0);  // the regularisers off: this measures capacity
  options.quantizer().num_quantizers(4).codebook_size(32).quantizer_dropout_prob(0.0).code_mask_fraction(0.0);
  Tokenizer tokenizer(options);
  const torch::Tensor motion = smooth_sequences(4, 32, 8);
  auto evaluation_error = [&] {
    torch::NoGradGuard no_grad;
    tokenizer->eval();
    const double error = torch::mse_loss(tokenizer->forward(motion).reconstruction, motion).item<double>();
    tokenizer->train();
    return error;
  };
  const double before = evaluation_error();
  torch::optim::Adam optimizer(tokenizer->parameters(), torch::optim::AdamOptions(3e-3));
  const auto start = std::chrono::steady_clock::now();
  for (int step = 0; step < 250; ++step) {
    const TokenizerOutput out = tokenizer->forward(motion);
    const torch::Tensor loss = torch::mse_loss(out.reconstruction, motion) + out.quantization.commit_loss +
                               out.quantization.codebook_loss;
    optimizer.zero_grad();
    loss.backward();
    tokenizer->quantizer->update_codebooks();
    optimizer.step();
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double after = evaluation_error();
  std::cout << "[ overfit ] reconstruction mse " << before << " -> " << after << " in " << seconds << " s\n";
  EXPECT_LT(after, 0.02 * before);
}

}  // namespace
}  // namespace ms::model
