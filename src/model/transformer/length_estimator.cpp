#include "src/model/transformer/length_estimator.h"

#include "src/model/nn/dropout.h"
#include "src/model/nn/layer_norm.h"
#include "src/model/nn/linear.h"

namespace ms::model {

LengthEstimatorImpl::LengthEstimatorImpl(LengthEstimatorOptions options_) : options(options_) { reset(); }

void LengthEstimatorImpl::reset() {
  const int64_t h = options.hidden();
  const auto act = [] { return torch::nn::LeakyReLU(torch::nn::LeakyReLUOptions().negative_slope(0.2)); };
  layers = register_module(
      "layers", torch::nn::Sequential(Linear(options.text_dim(), h), LayerNorm(torch::nn::LayerNormOptions({h})),
                                      act(), Dropout(options.dropout()), Linear(h, h / 2),
                                      LayerNorm(torch::nn::LayerNormOptions({h / 2})), act(),
                                      Dropout(options.dropout()), Linear(h / 2, h / 4),
                                      LayerNorm(torch::nn::LayerNormOptions({h / 4})), act(),
                                      Linear(h / 4, options.max_tokens() + 1)));
}

torch::Tensor LengthEstimatorImpl::forward(const torch::Tensor& pooled) { return layers->forward(pooled); }

}  // namespace ms::model
