#include "src/stream/compute_bound.h"

#include "src/model/transformer/token_layout.h"

namespace ms::stream {

double first_frame_macs(int64_t text_tokens, int64_t tokens, int64_t memory,
                        pipeline::TextToMotion& g, int64_t chunk_tokens) {
  const runtime::RunModelOptions& c = g.options().models;
  const double s = static_cast<double>(text_tokens), w = static_cast<double>(c.text.width);
  const int64_t per_token = g.frames_per_token();
  const double text = static_cast<double>(c.text.layers) * (12 * s * w * w + 2 * s * s * w);
  const auto transformer = [&](const model::TransformerOptions& t, double passes, bool residual) {
    const double r = static_cast<double>(t.compression()), d = static_cast<double>(t.width()),
                 f = static_cast<double>(t.ffn_width());
    const double length = static_cast<double>(model::padded_to_compression(memory + tokens, t.compression()));
    const double n = length / r, k = static_cast<double>(c.tokenizer.quantizer().codebook_size());
    const bool cross = t.condition() == model::ConditionMode::kCrossAttention;
    double block = 4 * n * d * d + 2 * n * n * d + 2 * n * d * f;   // self-attention, FFN
    if (cross) block += 2 * n * d * d + 2 * n * s * d;
    double pass = static_cast<double>(t.layers()) * block + (r > 1 ? 2 * n * r * d * d : 0) + length * d * k;
    if (residual) pass += length * d * d;
    const double text_keys = cross ? static_cast<double>(t.layers()) * 2 * s * d * d + s * w * d : 0;
    return 2 * (passes * pass + text_keys);  // x2: the conditional and unconditional rows
  };
  const double mask = transformer(c.mask.backbone(), static_cast<double>(g.options().generate.iterations), false);
  const double residual =
      transformer(c.residual.backbone(), static_cast<double>(c.tokenizer.quantizer().num_quantizers() - 1), true);
  double decoder = 0;  // every decoder conv at the full frame rate: an upper bound
  for (const auto& p : g.tokenizer()->decoder->named_parameters())
    if (p.value().dim() == 3) decoder += static_cast<double>(p.value().numel()) * static_cast<double>(chunk_tokens * per_token);
  return text + mask + residual + decoder;
}

}  // namespace ms::stream
