// Bfloat16 attention over streaming's short sequences, heads merged on the way out:
// out[b, t, h·D .. h·D + D) = softmax(scale · q_bh[t] · k_bhᵀ + bias_bh[t]) · v_bh for
// every batch row b and head h, at a few dozen queries and keys (the transformers' 12-23
// tokens, the text encoder's 6-9). There the work of a head is a few microseconds and
// the cost lies around it: oneDNN's three primitives a call, and two copies to split the
// heads out of the projection and merge them back. These kernels read q, k and v through strides where the projection left
// them and write the merged heads, the products on AVX-512 BF16 (vdpbf16ps) and the
// softmax and the weighted sum of the values in float32.
#pragma once
#include <cstdint>

namespace ms::kernels {

// Rows of bfloat16 values (uint16 bits) for every (batch row, head): element d of row i of
// head h of batch row b at data[b · batch_stride + h · head_stride + i · row_stride + d].
struct HeadRows {
  const uint16_t* data;
  int64_t batch_stride, head_stride, row_stride;
};

// The additive bias (0 to attend, -inf not to) in float32, the same strides (0 where it
// is broadcast); element s of a row contiguous.
struct HeadBias {
  const float* data;
  int64_t batch_stride, head_stride, row_stride;
};

struct FewRowAttentionShape {
  int64_t batch, heads, queries, keys, width;  // width: of a head
};

// Whether the kernels run this shape here: a CPU with AVX-512 BF16
// (FewRowMatmul::supported()), at least one key, and a head width that is a multiple of 16.
bool few_row_attention_takes(const FewRowAttentionShape& shape);

// `out` (batch, queries, heads · width) bfloat16, contiguous; `bias` null for none. A query
// row whose every key is masked gives NaN, as torch::softmax does. The (batch row, head)
// pairs are split over LibTorch's threads. Throws std::invalid_argument for a shape that
// few_row_attention_takes() refuses.
void few_row_attention(const FewRowAttentionShape& shape, const HeadRows& q, const HeadRows& k, const HeadRows& v,
                       const HeadBias* bias, float scale, uint16_t* out);

}  // namespace ms::kernels
