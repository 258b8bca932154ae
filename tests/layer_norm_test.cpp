// model::LayerNorm (src/model/nn/layer_norm.h): a float32 island under bfloat16 autocast, and
// forward_for_products, which normalises straight into bfloat16 where the products that
// read it run in bfloat16 without gradients, and is forward() everywhere else.
#include "src/model/nn/layer_norm.h"
#include "src/kernels/layer_norm_one_pass.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "src/kernels/few_row_matmul.h"
#include "src/model/nn/precision.h"

namespace ms::model {
namespace {

using namespace ms::kernels;

const c10::Device kCpu(c10::kCPU);

// LibTorch's float32 layer norm of `x`, computed in double, for `norm`'s parameters.
torch::Tensor reference(const LayerNorm& norm, const torch::Tensor& x) {
  const auto& o = norm->options;
  const torch::Tensor weight = o.elementwise_affine() ? norm->weight.to(torch::kDouble) : torch::Tensor();
  const torch::Tensor bias = o.elementwise_affine() ? norm->bias.to(torch::kDouble) : torch::Tensor();
  return torch::layer_norm(x.to(torch::kDouble), o.normalized_shape(), weight, bias, o.eps());
}

// Within bfloat16's rounding (2^-8 relative) of `expected`, plus float32's error in the
// statistics (a value near a rounding boundary may round either way). A biased/unbiased
// variance mix-up alone is 11 % at width 5 and 0.7 % at width 71.
void expect_bfloat16_of(const torch::Tensor& got, const torch::Tensor& expected) {
  ASSERT_EQ(got.scalar_type(), torch::kBFloat16);
  ASSERT_EQ(got.sizes(), expected.sizes());
  const torch::Tensor error = (got.to(torch::kDouble) - expected).abs();
  const torch::Tensor allowed = expected.abs() * (std::ldexp(1.0, -8) + 1e-5) + 1e-6;
  EXPECT_TRUE(error.le(allowed).all().item<bool>()) << "worst excess " << (error - allowed).max().item<double>();
}

// Widths around the 16 lanes of the sums (a remainder of 7, and fewer than 16), every
// row count of streaming's products, float32 and bfloat16 inputs, with and without the
// affine parameters.
TEST(LayerNorm, NormalisesStraightIntoBfloat16ForBfloat16Products) {
  if (!FewRowMatmul::supported()) GTEST_SKIP() << "the one-pass norm needs AVX-512 BF16; forward_for_products is forward()";
  torch::manual_seed(11);
  for (int64_t width : {384, 71, 5})
    for (bool affine : {true, false}) {
      LayerNorm norm(torch::nn::LayerNormOptions({width}).elementwise_affine(affine));
      if (affine) {
        torch::NoGradGuard no_grad;
        norm->weight.normal_(1.0, 0.3);
        norm->bias.normal_(0.0, 0.5);
      }
      for (int64_t rows : {1, 24, 46, 97})
        for (auto type : {torch::kFloat, torch::kBFloat16}) {
          SCOPED_TRACE(::testing::Message() << width << " wide, " << rows << " rows, affine " << affine << ", "
                                            << c10::toString(type));
          // Off-centre rows of unequal scales, as a residual stream has.
          const torch::Tensor x =
              (torch::randn({2, rows, width}) * (torch::rand({2, rows, 1}) * 8 + 0.5) + torch::randn({2, rows, 1}) * 3)
                  .to(type);
          const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
          torch::NoGradGuard no_grad;
          ASSERT_TRUE(normalises_in_one_pass(*norm, x));
          const torch::Tensor y = norm->forward_for_products(x);
          expect_bfloat16_of(y, reference(norm, x));
        }
    }
}

TEST(LayerNorm, IsItsFloat32ForwardWhereProductsAreNotInBfloat16OrGradientsAreRecorded) {
  torch::manual_seed(12);
  LayerNorm norm(torch::nn::LayerNormOptions({32}));
  const torch::Tensor x = torch::randn({3, 7, 32});
  {
    torch::NoGradGuard no_grad;  // float32 products
    const torch::Tensor y = norm->forward_for_products(x);
    EXPECT_EQ(y.scalar_type(), torch::kFloat);
    EXPECT_TRUE(torch::equal(y, norm(x)));
  }
  // Under bfloat16 autocast with gradients: LibTorch's norm in float32, and the
  // parameters get their gradients.
  const PrecisionScope bfloat16(Precision::kBFloat16, kCpu);
  const torch::Tensor y = norm->forward_for_products(x.to(torch::kBFloat16));
  EXPECT_EQ(y.scalar_type(), torch::kFloat);
  ASSERT_TRUE(y.requires_grad());
  (y * torch::randn_like(y)).sum().backward();
  EXPECT_GT(norm->weight.grad().abs().sum().item<double>(), 0.0);
  EXPECT_GT(norm->bias.grad().abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace ms::model
