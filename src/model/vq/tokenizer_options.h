// Options of the causal RVQ-VAE tokenizer and its parts (paper §3.1). Each default is
// written here once, as the field's initial value (MoMask's HumanML3D configuration where
// the paper gives none); declare() gives each configurable field its `tokenizer.*` key.
// Only torch/arg.h is included, so the run's config can hold these structs without
// pulling in LibTorch.
#pragma once
#include <torch/arg.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "src/util/option_declarations.h"

namespace ms::model {

// Sizes of the convolutional encoder and decoder.
struct MotionConvOptions {
  TORCH_ARG(int64_t, input_dim) = 263;  // features per frame (HumanML3D)
  TORCH_ARG(int64_t, width) = 512;      // channels inside the conv stack
  TORCH_ARG(int64_t, code_dim) = 8;     // latent size at the quantiser
  TORCH_ARG(int64_t, down_t) = 2;       // downsampling blocks, each by `stride`
  TORCH_ARG(int64_t, stride) = 2;
  TORCH_ARG(int64_t, depth) = 3;  // residual blocks per ResNet1D
  TORCH_ARG(int64_t, dilation_growth) = 3;
  TORCH_ARG(double, dropout) = 0.2;  // in each residual block, before its skip sum (MoMask's ResConv1DBlock)

 public:  // TORCH_ARG leaves the struct in private access
  // Frames per latent: stride^down_t.
  int64_t frames_per_latent() const {
    int64_t frames = 1;
    for (int64_t i = 0; i < down_t_; ++i) frames *= stride_;
    return frames;
  }
  void declare(const OptionDeclarations& d) {
    d.add("width", &width_, "Channels of the causal conv encoder/decoder.", {{1}, {}});
    d.add("down_t", &down_t_, "Downsampling blocks (each by `stride`): stride^down_t frames per token.", {{1}, {6}});
    d.add("stride", &stride_, "Temporal stride of each downsampling block.", {{2}, {4}});
    d.add("depth", &depth_, "Residual blocks per ResNet1D.", {{1}, {}});
    d.add("dilation_growth", &dilation_growth_, "Dilation ratio between residual blocks (3: dilations 9, 3, 1).",
          {{1}, {}});
    d.add("dropout", &dropout_, "Dropout in each residual block (MoMask: 0.2).", {{0.0}, {1.0}});
    d.add("code_dim", &code_dim_, "Dimension of each code (latent projected down).", {{1}, {}});
  }
};

enum class CodebookMode {
  kEma,   // codebook = EMA of the vectors assigned to each code; no codebook loss
  kLoss,  // codebook is a parameter trained by ||sg(x) - q||^2 (L_emb)
};
// The names configs use.
inline const std::vector<std::pair<std::string, CodebookMode>> kCodebookModes = {{"ema", CodebookMode::kEma},
                                                                               {"loss", CodebookMode::kLoss}};

struct ResidualVQOptions {
  ResidualVQOptions() = default;
  ResidualVQOptions(int64_t code_dim, int64_t num_quantizers, int64_t codebook_size)
      : code_dim_(code_dim), num_quantizers_(num_quantizers), codebook_size_(codebook_size) {}
  // The latent size; a tokenizer sets it from its MotionConvOptions::code_dim.
  TORCH_ARG(int64_t, code_dim) = 0;
  TORCH_ARG(int64_t, num_quantizers) = 6;
  TORCH_ARG(int64_t, codebook_size) = 1024;
  TORCH_ARG(CodebookMode, codebook_mode) = CodebookMode::kEma;
  TORCH_ARG(double, ema_decay) = 0.99;
  // Laplace smoothing of the EMA counts, so a rarely used code never divides by ~0.
  TORCH_ARG(double, laplace_epsilon) = 1e-5;
  // A code whose EMA count falls below this is dead and gets reset.
  TORCH_ARG(double, dead_code_threshold) = 1.0;
  TORCH_ARG(double, commitment_weight) = 0.02;
  // Per training batch: with this probability keep only the first k+1 layers, k uniform.
  TORCH_ARG(double, quantizer_dropout_prob) = 0.2;
  // Per training batch and layer: this fraction of positions (Bernoulli per position)
  // gets a uniformly random code of that layer's codebook before decoding (the paper's
  // code masking, §3.1; the paper gives no fraction: 0.2 is this framework's choice, by
  // the rule and the runs in docs/method.md).
  TORCH_ARG(double, code_mask_fraction) = 0.2;

 public:
  void declare(const OptionDeclarations& d) {
    d.add("num_quantizers", &num_quantizers_, "Residual VQ layers.", {{1}, {}});
    d.add("codebook_size", &codebook_size_, "Codes per layer.", {{2}, {}});
    d.add_choice("codebook_mode", &codebook_mode_, kCodebookModes,
                 "Codebook update: ema (EMA + dead-code reset) or loss (the paper's L_emb term).");
    d.add("ema_decay", &ema_decay_, "EMA decay of the codebooks.", {{0.0}, {1.0}});
    d.add("commitment_weight", &commitment_weight_, "Weight of the commitment loss.", {{0.0}, {}});
    d.add("quantizer_dropout_prob", &quantizer_dropout_prob_,
          "Probability per batch of keeping only the first k+1 RVQ layers.", {{0.0}, {1.0}});
    d.add("code_mask_fraction", &code_mask_fraction_,
          "Code masking: fraction of token positions per layer replaced by random codes in training "
          "(0 = off; the paper gives no value).",
          {{0.0}, {1.0}});
  }
};

struct TokenizerOptions {
  TORCH_ARG(MotionConvOptions, conv);
  TORCH_ARG(ResidualVQOptions, quantizer);

 public:  // TORCH_ARG leaves the struct in private access
  // The quantiser's options with its code_dim taken from the conv stack.
  ResidualVQOptions rvq_options() const { return ResidualVQOptions(quantizer_).code_dim(conv_.code_dim()); }
  int64_t frames_per_token() const { return conv_.frames_per_latent(); }
  // UsageError naming the first option out of range.
  void validate() const;
  void declare(const OptionDeclarations& d) {
    conv_.declare(d);
    quantizer_.declare(d);
  }
};

}  // namespace ms::model
