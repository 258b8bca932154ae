// Sizes shared by the tokenizer's convolutional encoder and decoder.
#pragma once
#include <torch/arg.h>

#include <cstdint>

namespace ms::model {

struct MotionConvOptions {
  TORCH_ARG(int64_t, input_dim) = 263;  // features per frame (HumanML3D)
  TORCH_ARG(int64_t, width) = 512;      // channels inside the conv stack
  TORCH_ARG(int64_t, code_dim) = 8;     // latent size at the quantiser
  TORCH_ARG(int64_t, down_t) = 2;       // downsampling blocks, each by `stride`
  TORCH_ARG(int64_t, stride) = 2;
  TORCH_ARG(int64_t, depth) = 3;  // residual blocks per ResNet1D
  TORCH_ARG(int64_t, dilation_growth) = 3;

 public:  // TORCH_ARG leaves the struct in private access
  // Frames per latent: stride^down_t.
  int64_t frames_per_latent() const {
    int64_t frames = 1;
    for (int64_t i = 0; i < down_t_; ++i) frames *= stride_;
    return frames;
  }
};

}  // namespace ms::model
