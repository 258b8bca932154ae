// torch::nn::LayerNorm that reads a bfloat16 or float16 input as float32: under bfloat16
// autocast (model/precision.h) a layer norm is a float32 island, as CUDA autocast makes it
// and as LibTorch 1.13's CPU kernel needs (it rejects bfloat16 inputs with float32
// weights). The same parameters and names, so checkpoints and CLIP weights load unchanged.
#pragma once
#include <torch/torch.h>

namespace ms::model {

class LayerNormImpl : public torch::nn::LayerNormImpl {
 public:
  using torch::nn::LayerNormImpl::LayerNormImpl;
  torch::Tensor forward(const torch::Tensor& input);
  // forward(input) for matrix products to read. Where they run in bfloat16 on a CPU with
  // AVX-512 BF16 with no gradient recorded (as packed weights do, model/linear.h), the
  // rows are normalised in float32 and written as bfloat16 in one pass: the values the
  // products would have rounded forward(input) to, without LibTorch's layer norm and cast.
  // Otherwise forward(input).
  torch::Tensor forward_for_products(const torch::Tensor& input);

  // Whether forward_for_products(input) runs that one pass.
  bool normalises_in_one_pass(const torch::Tensor& input) const;
  // The one pass on `rows` float32 rows of the width at `x`, written to `out` as bfloat16
  // bits, for an inference pass that keeps its rows in its own buffers
  // (model/few_row_block.h). Needs normalises_in_one_pass() of a float32 input.
  void normalise_rows(const float* x, int64_t rows, uint16_t* out) const;

 private:
  template <typename In>
  void run_one_pass(const In* x, int64_t rows, uint16_t* out) const;
};
TORCH_MODULE(LayerNorm);

}  // namespace ms::model
