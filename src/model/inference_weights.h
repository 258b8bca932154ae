// Inference in bfloat16 without casting the weights again on every call. Under autocast
// (model/nn/precision.h) every matrix product casts its float32 weight to bfloat16 each time
// it runs, and in streaming that conversion costs as much as the products themselves,
// because streaming multiplies a few dozen rows by large weight matrices (the mask
// transformer runs its whole stack once per decoding iteration). Autocast's own cache
// would not help: it skips views (the attention's packed projections) and is dropped at
// the end of each scope.
#pragma once
#include "src/model/nn/precision_options.h"

namespace torch::nn {
class Module;
}

namespace ms::model {

// With `precision` bfloat16, stores the weights that autocast hands to matrix products in
// bfloat16 (of every Linear, Conv1d and MultiheadAttention in `module`): the same rounding
// autocast applies, once. It also hands the process's backend (model/nn/backend.h) the
// weights of the Linear and attention products, the residual transformer's output
// projections and the tokenizer's causal convolutions to prepare, then the transformer
// blocks (PreparableBlock); the modules keep what it returns. The kernel backend packs
// them (kernels/cpu_backend.h) and adds their biases in float32: results within bfloat16
// rounding of autocast's. Biases, embeddings, layer norms and codebooks stay float32. For
// models that only run forward passes inside a bfloat16 PrecisionScope; a prepared weight
// changed in place afterwards is multiplied by its parameters (correct, slower, with a
// warning) until this runs again. Nothing for float32. Idempotent.
void store_matmul_weights_for_inference(torch::nn::Module& module, Precision precision);

}  // namespace ms::model
