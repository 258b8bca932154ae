#include "src/runtime/model_factory.h"

#include <filesystem>

#include "src/model/transformer/token_layout.h"
#include "src/text/text_encoder.h"

namespace ms::runtime {

namespace {

model::TransformerOptions backbone(const config::Config& c, model::TransformerOptions options,
                                   const text::TextEncoder& text) {
  const int64_t target = model::padded_to_compression(max_target_tokens(c), options.compression());
  return options.max_tokens(c.generate.memory_tokens + target)
      .text_width(text.width())
      .text_pooled_dim(text.pooled_dim());
}

}  // namespace

int64_t max_target_tokens(const config::Config& c) { return c.data.max_frames / c.tokenizer.frames_per_token(); }

model::TokenizerOptions tokenizer_options(const config::Config& c) { return c.tokenizer; }

model::MaskTransformerOptions mask_options(const config::Config& c, const text::TextEncoder& text) {
  model::MaskTransformerOptions options = c.mask;
  return options.codebook_size(c.tokenizer.quantizer().codebook_size()).backbone(backbone(c, c.mask.backbone(), text));
}

model::ResidualTransformerOptions residual_options(const config::Config& c, const text::TextEncoder& text) {
  model::ResidualTransformerOptions options = c.residual;
  return options.codebook_size(c.tokenizer.quantizer().codebook_size())
      .num_quantizers(c.tokenizer.quantizer().num_quantizers())
      .backbone(backbone(c, c.residual.backbone(), text));
}

model::LengthEstimatorOptions length_options(const config::Config& c, const text::TextEncoder& text) {
  model::LengthEstimatorOptions options = c.length;
  return options.text_dim(text.pooled_dim()).max_tokens(max_target_tokens(c));
}

std::shared_ptr<text::TextEncoder> create_text_encoder(const config::Config& c,
                                                       const std::vector<std::string>& training_captions,
                                                       const c10::Device& device) {
  auto encoder = text::TextEncoder::create(c.text, std::filesystem::path(c.run_dir) / "text", training_captions);
  encoder->model->to(device);
  return encoder;
}

}  // namespace ms::runtime
