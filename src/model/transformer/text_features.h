// What the conditioned transformers read of a text: the contract between the text
// encoders (src/text) and the models that condition on them.
#pragma once
#include <torch/torch.h>

namespace ms::model {

// A batch of encoded captions.
struct TextFeatures {
  torch::Tensor pooled;        // (B, embed_dim): projected state at each caption's end token
  torch::Tensor tokens;        // (B, L, width): final-LayerNorm states, L = longest caption in the batch
  torch::Tensor padding_mask;  // (B, L) bool, true after a caption's end token
};

}  // namespace ms::model
