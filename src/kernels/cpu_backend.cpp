#include "src/kernels/cpu_backend.h"

#include <spdlog/spdlog.h>

#include <atomic>
#include <cstdint>
#include <mutex>

#include "src/kernels/attention_views.h"
#include "src/kernels/decoding_kernels.h"
#include "src/kernels/fast_dropout.h"
#include "src/kernels/few_row_block.h"
#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_team.h"
#include "src/kernels/layer_norm_one_pass.h"
#include "src/model/nn/precision.h"

namespace ms::kernels {

CpuProduct::CpuProduct(std::shared_ptr<const PackedMatmul> packed, torch::Tensor parameter)
    : packed_(std::move(packed)), parameter_(std::move(parameter)) {}

const PackedMatmul* CpuProduct::packed_for(const torch::Tensor& x) const {
  const bool records_gradient = torch::GradMode::is_enabled() && (x.requires_grad() || parameter_.requires_grad());
  if (!x.is_cpu() || !model::products_in_bfloat16(x) || records_gradient) return nullptr;
  if (packed_->is_current()) return packed_.get();
  static std::once_flag warned;
  std::call_once(warned, [] {
    spdlog::warn("a weight changed after it was packed for inference: its products run on the parameters (slower) "
                 "until store_matmul_weights_for_inference packs them again");
  });
  return nullptr;
}

torch::Tensor CpuProduct::multiply(const torch::Tensor& x, model::Epilogue epilogue) const {
  const PackedMatmul* packed = packed_for(x);
  return packed ? (*packed)(x, epilogue) : torch::Tensor();
}

torch::Tensor CpuProduct::multiply_plus(const torch::Tensor& x, const torch::Tensor& residual) const {
  const PackedMatmul* packed = packed_for(x);
  return packed ? packed->plus(x, residual) : torch::Tensor();
}

const FewRowMatmul* CpuProduct::few_row_kernels(const torch::Tensor& probe, int64_t rows) const {
  const PackedMatmul* packed = packed_for(probe);
  return packed ? packed->few_row_kernels(rows) : nullptr;
}

namespace {

std::atomic<uint32_t> declined{0};  // a bit per KernelHook

bool takes(KernelHook hook) { return (declined.load(std::memory_order_relaxed) & (1u << static_cast<unsigned>(hook))) == 0; }

class CpuBackend final : public model::Backend {
 public:
  const char* name() const override { return "cpu"; }

  std::shared_ptr<const model::PreparedProduct> prepare_product(const torch::Tensor& weight, const torch::Tensor& bias,
                                                                const torch::Tensor& made_from) const override {
    if (!takes(KernelHook::kProducts)) return nullptr;
    auto packed = made_from.defined() ? PackedMatmul::for_inference(weight, bias, made_from)
                                      : PackedMatmul::for_inference(weight, bias);
    if (!packed) return nullptr;
    return std::make_shared<CpuProduct>(std::move(packed), made_from.defined() ? made_from : weight);
  }

  std::shared_ptr<const model::PreparedBlock> prepare_block(const model::BlockParts& parts) const override {
    if (!takes(KernelHook::kBlocks)) return nullptr;
    return FewRowBlock::prepare(parts);
  }

  void run_span(const torch::Tensor& states, int64_t rows, const std::function<void()>& work) const override {
    if (takes(KernelHook::kSpans))
      run_few_row_work(states, rows, work);
    else
      work();
  }

  torch::Tensor normalise_for_products(const model::LayerNormImpl& norm, const torch::Tensor& input) const override {
    return takes(KernelHook::kLayerNorm) ? normalise_in_one_pass(norm, input) : torch::Tensor();
  }

  torch::Tensor attend(const torch::Tensor& q, const model::KeyValue& kv, const torch::Tensor& bias,
                       double scale) const override {
    if (!takes(KernelHook::kAttention) || !PackedMatmul::available() || !q.is_cpu() || !model::products_in_bfloat16(q))
      return {};
    if (torch::Tensor merged = few_row_attention_merged(q, kv, bias, scale); merged.defined()) return merged;
    const int64_t b = q.size(0), heads = q.size(1), t = q.size(2), d = q.size(3), s = kv.keys.size(2);
    const auto as_batch = [&](const torch::Tensor& x) { return x.reshape({b * heads, x.size(2), d}); };
    const torch::Tensor bias3 =
        bias.defined() ? bias.expand({b, heads, bias.size(-2), s}).reshape({b * heads, bias.size(-2), s}) : torch::Tensor();
    const torch::Tensor core = attention_core(as_batch(q), as_batch(kv.keys), as_batch(kv.values), bias3, scale);
    return core.view({b, heads, t, d}).transpose(1, 2).reshape({b, t, heads * d});
  }

  std::optional<std::pair<torch::Tensor, torch::Tensor>> top_k(const torch::Tensor& logits, int64_t k) const override {
    if (!takes(KernelHook::kDecoding)) return std::nullopt;
    return top_k_rows(logits, k);
  }

  torch::Tensor lowest_scored(const torch::Tensor& scores, const torch::Tensor& count,
                              const torch::Tensor& target) const override {
    return takes(KernelHook::kDecoding) ? lowest_scored_on_rows(scores, count, target) : torch::Tensor();
  }

  std::optional<std::pair<torch::Tensor, torch::Tensor>> draw_guided_codes(
      const torch::Tensor& both, double scale, double temperature, int64_t k, const torch::Tensor& needed,
      const torch::Tensor& current, bool with_confidence) const override {
    if (!takes(KernelHook::kDecoding)) return std::nullopt;
    return draw_guided_on_rows(both, scale, temperature, k, needed, current, with_confidence);
  }

  torch::Tensor dropout(const torch::Tensor& x, double p) const override {
    // CUDA's own kernel already draws its mask in parallel (Philox): only the CPU's is slow.
    return takes(KernelHook::kDropout) && x.device().is_cpu() ? fast_dropout(x, p) : torch::Tensor();
  }
};

}  // namespace

void leave_to_reference(const std::vector<KernelHook>& hooks) {
  uint32_t bits = 0;
  for (const KernelHook hook : hooks) bits |= 1u << static_cast<unsigned>(hook);
  declined.store(bits, std::memory_order_relaxed);
}

const model::Backend& cpu_backend() {
  static const CpuBackend backend;
  return backend;
}

}  // namespace ms::kernels
