// Inference in bfloat16 without casting the weights again on every call. Under autocast
// (model/precision.h) every matrix product casts its float32 weight to bfloat16 each time
// it runs, and in streaming that conversion costs as much as the products themselves,
// because streaming multiplies a few dozen rows by large weight matrices (the mask
// transformer runs its whole stack once per decoding iteration). Autocast's own cache
// would not help: it skips views (the attention's packed projections) and is dropped at
// the end of each scope.
#pragma once
#include "src/model/precision_options.h"

namespace torch::nn {
class Module;
}

namespace ms::model {

// With `precision` bfloat16, stores the weights that autocast hands to matrix products in
// bfloat16 (of every Linear, Conv1d and MultiheadAttention in `module`): the same rounding
// autocast applies, once. On the CPU it also packs the transformers' and text encoder's
// Linear and attention weights, the residual transformer's output projections and the
// tokenizer's causal convolutions for oneDNN (model/linear.h, model/onednn_kernels.h), which
// adds their biases in float32: results within bfloat16 rounding of autocast's. Biases,
// embeddings, layer norms and codebooks stay float32. For models that only run forward
// passes inside a bfloat16 PrecisionScope; a packed weight changed in place afterwards is
// multiplied unpacked (correct, slower, with a warning) until this runs again. Nothing for
// float32. Idempotent.
void store_matmul_weights_for_inference(torch::nn::Module& module, Precision precision);

}  // namespace ms::model
