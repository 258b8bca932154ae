#include "train/fused_adamw.h"

#include <ATen/Parallel.h>

#include <cmath>
#include <memory>
#include <vector>

#include "src/kernels/kernel_choice.h"
#include "src/util/libtorch_compat.h"

namespace ms::train {

namespace {

using torch::optim::AdamWOptions;
using torch::optim::AdamWParamState;

bool plain_float32_like(const torch::Tensor& t, const torch::Tensor& p) {
  return t.is_cpu() && t.layout() == torch::kStrided && t.scalar_type() == torch::kFloat && t.is_contiguous() &&
         t.sizes() == p.sizes();
}

// Whether `p`'s update can run here: float32 CPU values, gradient and moments (a state
// loaded from an archive included), and no AMSGrad.
bool fusable(const torch::Tensor& p, const AdamWOptions& options, const AdamWParamState* state) {
  return !options.amsgrad() && plain_float32_like(p, p) && plain_float32_like(p.grad(), p) &&
         (!state || (plain_float32_like(state->exp_avg(), p) && plain_float32_like(state->exp_avg_sq(), p)));
}

// AdamW's update of one parameter (torch/csrc/api/src/optim/adamw.cpp, LibTorch 1.13), in
// the same order of operations, in float32 as LibTorch's tensor operations compute it.
void update(torch::Tensor& p, AdamWParamState& state, const AdamWOptions& options) {
  state.step(state.step() + 1);
  const double beta1 = std::get<0>(options.betas()), beta2 = std::get<1>(options.betas());
  const double correction1 = 1 - std::pow(beta1, state.step()), correction2 = 1 - std::pow(beta2, state.step());
  const float decay = static_cast<float>(1 - options.lr() * options.weight_decay());  // 1 without decay: exact
  const float b1 = static_cast<float>(beta1), one_minus_b1 = static_cast<float>(1 - beta1);
  const float b2 = static_cast<float>(beta2), one_minus_b2 = static_cast<float>(1 - beta2);
  const float sqrt_correction2 = static_cast<float>(std::sqrt(correction2)), eps = static_cast<float>(options.eps());
  const float step_size = static_cast<float>(-options.lr() / correction1);
  float* param = p.data_ptr<float>();
  const float* grad = p.grad().data_ptr<float>();
  float* m = state.exp_avg().data_ptr<float>();
  float* v = state.exp_avg_sq().data_ptr<float>();
  // Captured by value and restrict-qualified: with the constants behind references that
  // the stores might alias, GCC kept the loop scalar (divss, sqrtss).
  at::parallel_for(0, p.numel(), 1 << 14, [=](int64_t begin, int64_t end) {
    float* __restrict__ param_out = param;
    const float* __restrict__ grad_in = grad;
    float* __restrict__ m_out = m;
    float* __restrict__ v_out = v;
    for (int64_t i = begin; i < end; ++i) {
      const float g = grad_in[i];
      const float mi = m_out[i] * b1 + one_minus_b1 * g;
      const float vi = v_out[i] * b2 + one_minus_b2 * g * g;
      m_out[i] = mi;
      v_out[i] = vi;
      const float denominator = std::sqrt(vi) / sqrt_correction2 + eps;
      param_out[i] = param_out[i] * decay + step_size * (mi / denominator);
    }
  });
  // As an in-place operation would: autograd's checks and packed inference copies
  // (kernels/onednn_kernels.h) see that the parameter changed.
  p.unsafeGetTensorImpl()->bump_version();
}

}  // namespace

torch::Tensor FusedAdamW::step(LossClosure closure) {
  torch::NoGradGuard no_grad;
  torch::Tensor loss;
  if (closure) {  // first, as AdamW does: it may be what computes the gradients
    at::AutoGradMode enable_grad(true);
    loss = closure();
  }
  // Every parameter with a gradient, and its state where it has one yet; AdamW's own step
  // for all of them where any cannot be fused.
  struct Update {
    torch::Tensor* p;
    const AdamWOptions* options;
    compat::OptimizerStateKey key;  // AdamW's, so that its archives hold these moments
    AdamWParamState* state;
  };
  std::vector<Update> updates;
  for (auto& group : param_groups()) {
    const auto& options = static_cast<const AdamWOptions&>(group.options());
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      compat::OptimizerStateKey key = compat::optimizer_state_key(p);
      const auto found = state_.find(key);
      auto* state = found == state_.end() ? nullptr : static_cast<AdamWParamState*>(found->second.get());
      if (!kernels::kernels_enabled() || !fusable(p, options, state)) {
        torch::optim::AdamW::step();
        return loss;
      }
      updates.push_back({&p, &options, key, state});
    }
  }
  for (Update& u : updates) {
    if (!u.state) {  // AdamW's initial state
      auto state = std::make_unique<AdamWParamState>();
      state->step(0);
      state->exp_avg(torch::zeros_like(*u.p, torch::MemoryFormat::Preserve));
      state->exp_avg_sq(torch::zeros_like(*u.p, torch::MemoryFormat::Preserve));
      u.state = state.get();
      state_.emplace(u.key, std::move(state));
    }
    update(*u.p, *u.state, *u.options);
  }
  return loss;
}

}  // namespace ms::train
