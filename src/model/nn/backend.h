// The seam between the model and a faster implementation of some of its passes. Every
// module is written once, in LibTorch operators: that reference path runs on every device
// and LibTorch. At the few points declared here a module first asks the process's backend,
// which either does the work or answers "not taken" (an undefined tensor, a null pointer),
// and the module then runs its own operators. The reference backend takes nothing. The CPU
// kernels (src/kernels) install theirs under `kernels: auto | cpu`; the model knows only
// this interface (docs/architecture.md, "The kernel backend").
//
// Every hook but dropout serves inference: a backend takes only passes that record no
// gradient. What a backend prepares for a module (its products, its block pass) is
// immutable once made, so that several threads may run one prepared model at once.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <utility>

#include "src/model/nn/epilogue.h"

namespace ms::model {

struct KeyValue;
class LayerNormImpl;
class LinearImpl;
class MultiheadAttentionImpl;

// A weight (N, K) and bias as a backend prepared them for its own products; the module
// keeps it beside its parameters.
class PreparedProduct {
 public:
  virtual ~PreparedProduct() = default;
  // epilogue(x · Wᵀ + b) for `x` (..., K), or undefined where the backend does not take
  // `x` (then the module multiplies by its parameters).
  virtual torch::Tensor multiply(const torch::Tensor& x, Epilogue epilogue) const = 0;
  // residual + x · Wᵀ + b in float32, `residual` (..., N), or undefined.
  virtual torch::Tensor multiply_plus(const torch::Tensor& x, const torch::Tensor& residual) const = 0;
};

// The modules of a pre-norm transformer block, x += self_attention(norm_self(x));
// x += cross_attention(norm_cross(x)) where there is one; x += down(activation(up(norm_ffn(x)))),
// for a backend to prepare the whole pass from. Their products are prepared first.
struct BlockParts {
  LayerNormImpl* norm_self = nullptr;
  MultiheadAttentionImpl* self_attention = nullptr;
  LayerNormImpl* norm_cross = nullptr;  // null without cross-attention
  MultiheadAttentionImpl* cross_attention = nullptr;
  LayerNormImpl* norm_ffn = nullptr;
  LinearImpl* up = nullptr;
  Epilogue activation = Epilogue::kGelu;
  LinearImpl* down = nullptr;
};

// A block's whole inference pass as a backend prepared it: the output for `x` (B, T, W),
// or undefined where it does not take it (then the block runs its modules). `self_bias`
// and `cross_bias` are additive attention biases (model/nn/attention.h), undefined for none;
// `cross` the projected context, null for a block without cross-attention.
class PreparedBlock {
 public:
  virtual ~PreparedBlock() = default;
  virtual torch::Tensor run(const torch::Tensor& x, const torch::Tensor& self_bias, const KeyValue* cross,
                            const torch::Tensor& cross_bias) const = 0;
};

// A block module whose whole pass a backend may take over: the transformers' blocks and
// CLIP's (prepared by store_matmul_weights_for_inference, model/inference_weights.h).
class PreparableBlock {
 public:
  virtual ~PreparableBlock() = default;
  // Null where the block cannot be taken as a whole (e.g. adaLN-Zero's modulated norms).
  virtual std::optional<BlockParts> block_parts() = 0;
  std::shared_ptr<const PreparedBlock> prepared_block;
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual const char* name() const = 0;

  // Preparation, once per model (model/inference_weights.h). `made_from`: the parameter
  // `weight` was computed from, where it is not the parameter itself or a view of it, so
  // that a later change in place is seen.
  virtual std::shared_ptr<const PreparedProduct> prepare_product(const torch::Tensor& /*weight*/,
                                                                 const torch::Tensor& /*bias*/,
                                                                 const torch::Tensor& /*made_from*/) const {
    return nullptr;
  }
  virtual std::shared_ptr<const PreparedBlock> prepare_block(const BlockParts& /*parts*/) const { return nullptr; }

  // Runs `work`, a span of inference passes whose products have `rows` rows and whose
  // states are like `states` (e.g. on a team of threads kept open for the span).
  virtual void run_span(const torch::Tensor& /*states*/, int64_t /*rows*/, const std::function<void()>& work) const {
    work();
  }
  // `input` (..., W) layer-normalised by `norm` for matrix products to read (bfloat16
  // where they run in it), or undefined.
  virtual torch::Tensor normalise_for_products(const LayerNormImpl& /*norm*/, const torch::Tensor& /*input*/) const {
    return {};
  }
  // The heads of softmax(scale · q · kᵀ + bias) · v merged, (B, T, W), for `q`
  // (B, heads, T, W / heads), or undefined.
  virtual torch::Tensor attend(const torch::Tensor& /*q*/, const KeyValue& /*kv*/, const torch::Tensor& /*bias*/,
                               double /*scale*/) const {
    return {};
  }

  // Decoding (model/transformer/decoding.h), with the arithmetic and the random draws of
  // its tensor path. The `k` largest of each row of `logits` (rows, n), as (values,
  // indices) in index order, among ties the first:
  virtual std::optional<std::pair<torch::Tensor, torch::Tensor>> top_k(const torch::Tensor& /*logits*/,
                                                                       int64_t /*k*/) const {
    return std::nullopt;
  }
  // lowest_scored(scores, count, target), or undefined.
  virtual torch::Tensor lowest_scored(const torch::Tensor& /*scores*/, const torch::Tensor& /*count*/,
                                      const torch::Tensor& /*target*/) const {
    return {};
  }
  // draw_guided_codes with Gumbel-max sampling among the `k` largest guided logits at
  // `temperature`: (codes, confidence), or nullopt.
  virtual std::optional<std::pair<torch::Tensor, torch::Tensor>> draw_guided_codes(
      const torch::Tensor& /*both*/, double /*scale*/, double /*temperature*/, int64_t /*k*/,
      const torch::Tensor& /*needed*/, const torch::Tensor& /*current*/, bool /*with_confidence*/) const {
    return std::nullopt;
  }

  // Training: dropout of `x` with probability p in (0, 1), or undefined.
  virtual torch::Tensor dropout(const torch::Tensor& /*x*/, double /*p*/) const { return {}; }
};

// The backend the process runs on: the reference one until use_backend says otherwise.
const Backend& backend();
// `chosen` must outlive every use (the kernels' backends are static). Set it before models
// are prepared for inference: a model keeps what the backend of its preparation made.
void use_backend(const Backend& chosen);
const Backend& reference_backend();

}  // namespace ms::model
