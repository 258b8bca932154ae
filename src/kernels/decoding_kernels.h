// Decoding's draws on raw CPU rows, for the kernel backend (kernels/cpu_backend.h): the
// same results and random draws as the tensor paths of model/transformer/decoding.h,
// without their operators around a few dozen rows.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <utility>

namespace ms::kernels {

// The k largest entries of each row of a CPU float32 `logits` (rows, n), as (values,
// indices) (rows, k) in index order; among entries tied at the k-th largest value, the
// first. LibTorch's CPU topk is an nth_element whose comparisons mispredict on fresh
// logits; here the k-th largest key is found by a histogram of each key's top 11 bits,
// then an nth_element among the few keys of its bucket, and the kept entries are gathered
// without data-dependent branches. Nullopt for another device or type.
std::optional<std::pair<torch::Tensor, torch::Tensor>> top_k_rows(const torch::Tensor& logits, int64_t k);

// model::lowest_scored by a partial sort of each row, in place of the two argsorts of a
// rank and the operators around them; undefined for a tensor not contiguous float32 on the CPU.
torch::Tensor lowest_scored_on_rows(const torch::Tensor& scores, const torch::Tensor& count, const torch::Tensor& target);

// model::draw_guided_codes with Gumbel-max sampling (Backend::draw_guided_codes), on a CPU
// with AVX-512 BF16; nullopt elsewhere.
std::optional<std::pair<torch::Tensor, torch::Tensor>> draw_guided_on_rows(const torch::Tensor& both, double scale,
                                                                           double temperature, int64_t k,
                                                                           const torch::Tensor& needed,
                                                                           const torch::Tensor& current,
                                                                           bool with_confidence);

}  // namespace ms::kernels
