// Text-to-motion inference from a trained run directory (paper §3.2-3.3): the length
// estimator (when no length is given), the mask transformer's iterative decoding of the
// base layer, the residual transformer's layers 1..Q-1, then the tokenizer's decoder,
// de-normalisation and joint recovery. Memory codes (the end of a motion already
// produced) can be given in front of a new segment; streaming builds on this.
#pragma once
#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "src/data/normalization.h"
#include "src/model/transformer/decoding.h"
#include "src/model/transformer/length_estimator.h"
#include "src/model/transformer/mask_transformer.h"
#include "src/model/nn/precision.h"
#include "src/model/transformer/residual_transformer.h"
#include "src/model/vq/tokenizer.h"
#include "src/pipeline/text_to_motion_options.h"
#include "src/text/text_encoder.h"

namespace ms::pipeline {

class TextToMotion {
 public:
  // Loads RUN_DIR/{tokenizer,mask,residual,length} (best checkpoints) and RUN_DIR/tokens
  // statistics. A missing stage is a UsageError naming its folder and the command that
  // trains it; the length estimator is only needed when lengths are not given.
  TextToMotion(const TextToMotionOptions& options, const c10::Device& device);
  // Every model at its random initial weights (benchmarks): a word vocabulary from
  // `captions` and identity normalisation; RUN_DIR/text receives the text artifacts.
  static std::unique_ptr<TextToMotion> untrained(const TextToMotionOptions& options, const c10::Device& device,
                                                 const std::vector<std::string>& captions);

  // Token counts the length estimator samples for each caption (at least 2).
  torch::Tensor estimate_tokens(const std::vector<std::string>& captions);

  // Where generate_codes spent its time (wall clock; on CUDA each part ends at the host's
  // next wait for the device, so read the parts together).
  struct CodeTiming {
    double text_s = 0;             // the text encoders and the cross-attention keys and values
    double base_layer_s = 0;       // the mask transformer's decoding iterations
    double residual_layers_s = 0;  // the residual transformer's passes
  };

  // Codes of every RVQ layer for each caption: (B, Q, L) with the memory in front, the
  // new tokens after it, padding (zeros) beyond target_tokens[b]. `memory` (B, Q, M),
  // M a multiple of R, or undefined for none. Uses LibTorch's default generator.
  // `timing`, when given, receives where the time went.
  torch::Tensor generate_codes(const std::vector<std::string>& captions, const torch::Tensor& target_tokens,
                               const torch::Tensor& memory = {}, CodeTiming* timing = nullptr);

  // One motion per caption, of target_tokens[b] tokens: generate_codes, then each row
  // decoded on its own (de-normalised features, frames_per_token() per token).
  std::vector<motion::FeatureMatrix> generate(const std::vector<std::string>& captions,
                                              const torch::Tensor& target_tokens);

  // (Q, L) codes -> de-normalised features (frames_per_token()·L, 263), whole sequence.
  motion::FeatureMatrix decode(const torch::Tensor& codes);

  // Autocast to the options' precision on this pipeline's device while it lives; every
  // method above opens one, a caller may hold one around several calls. A caller that runs
  // the models itself (mask_text().encode) must hold one: in bfloat16 their matrix-product
  // weights are stored in bfloat16.
  model::PrecisionScope precision_scope() const { return {options_.precision, device_}; }

  const TextToMotionOptions& options() const { return options_; }
  int64_t frames_per_token() const { return tokenizer_->options.frames_per_token(); }
  double fps() const { return options_.fps; }
  // Tokens for a duration, within [2, max_tokens()].
  int64_t tokens_for(double seconds) const;
  int64_t max_tokens() const { return max_tokens_; }
  int64_t compression() const { return mask_->options.backbone().compression(); }
  int64_t memory_tokens() const { return options_.models.memory_tokens; }
  text::TextEncoder& mask_text() { return *mask_text_; }
  model::Tokenizer& tokenizer() { return tokenizer_; }
  const data::Normalizer& normalizer() const { return *normalizer_; }

 private:
  TextToMotion(const TextToMotionOptions& options, const c10::Device& device, const std::vector<std::string>* captions);
  // In bfloat16 the models' matrix-product weights are kept in bfloat16
  // (model/inference_weights.h): every forward pass here runs in a precision scope.
  void store_weights_for_inference();

  TextToMotionOptions options_;
  c10::Device device_;
  int64_t max_tokens_ = 0;
  model::Tokenizer tokenizer_{nullptr};
  std::shared_ptr<text::TextEncoder> mask_text_, residual_text_, length_text_;
  model::MaskTransformer mask_{nullptr};
  model::ResidualTransformer residual_{nullptr};
  model::LengthEstimator length_{nullptr};
  std::unique_ptr<data::Normalizer> normalizer_;
};

}  // namespace ms::pipeline
