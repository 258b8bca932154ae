#include "src/runtime/trained_run.h"

#include "src/runtime/checkpoint.h"
#include "src/runtime/model_factory.h"

namespace ms::runtime {

namespace fs = std::filesystem;

model::Tokenizer load_trained_tokenizer(const RunModelOptions& m, const c10::Device& device, fs::path* path) {
  const fs::path checkpoint = m.tokenizer_checkpoint.empty()
                                  ? trained_checkpoint(fs::path(m.run_dir) / "tokenizer", "tokenizer")
                                  : fs::path(m.tokenizer_checkpoint);
  model::Tokenizer tokenizer(m.tokenizer);
  load_module_weights(checkpoint, {{"tokenizer", tokenizer.ptr()}}, device);
  tokenizer->to(device);
  tokenizer->eval();
  if (path) *path = checkpoint;
  return tokenizer;
}

std::shared_ptr<text::TextEncoder> stage_text_encoder(const RunModelOptions& m,
                                                      std::shared_ptr<text::TextEncoder>& frozen,
                                                      const c10::Device& device) {
  if (!m.text.trainable && frozen) return frozen;
  auto encoder = create_text_encoder(m, {}, device);
  encoder->model->eval();
  if (!m.text.trainable) frozen = encoder;
  return encoder;
}

void load_trained_stage(const RunModelOptions& m, const std::string& stage,
                        const std::shared_ptr<torch::nn::Module>& module, text::TextEncoder& text,
                        const c10::Device& device) {
  NamedModules modules = {{stage, module}};
  if (text.trainable()) modules.emplace_back("text", text.model.ptr());
  load_module_weights(trained_checkpoint(fs::path(m.run_dir) / stage, stage), modules, device);
  module->to(device);
  module->eval();
  text.model->to(device);
  text.model->eval();
}

fs::path run_statistics_dir(const RunModelOptions& m) { return fs::path(m.run_dir) / "tokens"; }

data::Normalizer load_run_normalizer(const RunModelOptions& m) {
  const fs::path dir = run_statistics_dir(m);
  return data::load_normalizer(dir / "mean.npy", dir / "std.npy");
}

}  // namespace ms::runtime
