#include "src/runtime/model_factory.h"

#include <filesystem>

#include "src/model/transformer/token_layout.h"
#include "src/text/text_encoder.h"

namespace ms::runtime {

namespace {

model::TransformerOptions backbone(const RunModelOptions& m, model::TransformerOptions options,
                                   const text::TextEncoder& text) {
  const int64_t target = model::padded_to_compression(max_target_tokens(m), options.compression());
  return options.max_tokens(m.memory_tokens + target)
      .text_width(text.width())
      .text_pooled_dim(text.pooled_dim());
}

}  // namespace

int64_t max_target_tokens(const RunModelOptions& m) { return m.max_frames / m.tokenizer.frames_per_token(); }

model::MaskTransformerOptions mask_options(const RunModelOptions& m, const text::TextEncoder& text) {
  model::MaskTransformerOptions options = m.mask;
  return options.codebook_size(m.tokenizer.quantizer().codebook_size()).backbone(backbone(m, m.mask.backbone(), text));
}

model::ResidualTransformerOptions residual_options(const RunModelOptions& m, const text::TextEncoder& text) {
  model::ResidualTransformerOptions options = m.residual;
  return options.codebook_size(m.tokenizer.quantizer().codebook_size())
      .num_quantizers(m.tokenizer.quantizer().num_quantizers())
      .backbone(backbone(m, m.residual.backbone(), text));
}

model::LengthEstimatorOptions length_options(const RunModelOptions& m, const text::TextEncoder& text) {
  model::LengthEstimatorOptions options = m.length;
  return options.text_dim(text.pooled_dim()).max_tokens(max_target_tokens(m));
}

std::shared_ptr<text::TextEncoder> create_text_encoder(const RunModelOptions& m,
                                                       const std::vector<std::string>& training_captions,
                                                       const c10::Device& device) {
  auto encoder = text::TextEncoder::create(m.text, std::filesystem::path(m.run_dir) / "text", training_captions);
  encoder->model->to(device);
  return encoder;
}

}  // namespace ms::runtime
