#include "eval/evaluator_model.h"

#include "src/model/nn/layer_norm.h"
#include "src/model/nn/precision.h"

namespace ms::eval {

namespace nn = torch::nn;

nn::Sequential output_net(int64_t in, int64_t hidden, int64_t out) {
  return nn::Sequential(nn::Linear(in, hidden), model::LayerNorm(nn::LayerNormOptions({hidden})),
                        nn::LeakyReLU(nn::LeakyReLUOptions().negative_slope(0.2)), nn::Linear(hidden, out));
}

MovementConvEncoderImpl::MovementConvEncoderImpl(EvaluatorOptions options_) : options(options_) { reset(); }

void MovementConvEncoderImpl::reset() {
  const int64_t w = options.movement_width();
  const auto leaky = [] { return nn::LeakyReLU(nn::LeakyReLUOptions().negative_slope(0.2)); };
  main = register_module("main", nn::Sequential(nn::Conv1d(nn::Conv1dOptions(options.motion_dim(), w, 4).stride(2).padding(1)),
                                                nn::Dropout(0.2), leaky(),
                                                nn::Conv1d(nn::Conv1dOptions(w, w, 4).stride(2).padding(1)),
                                                nn::Dropout(0.2), leaky()));
  out_net = register_module("out_net", nn::Linear(w, w));
}

torch::Tensor MovementConvEncoderImpl::forward(const torch::Tensor& motion) {
  return out_net(main->forward(motion.transpose(1, 2)).transpose(1, 2));
}

BiGruEncoderImpl::BiGruEncoderImpl(int64_t input_, int64_t hidden_, int64_t output_, int64_t pos_classes_, int64_t word_dim_)
    : input(input_), hidden_size(hidden_), output(output_), pos_classes(pos_classes_), word_dim(word_dim_) {
  reset();
}

void BiGruEncoderImpl::reset() {
  if (pos_classes > 0) pos_emb = register_module("pos_emb", nn::Linear(pos_classes, word_dim));
  input_emb = register_module("input_emb", nn::Linear(input, hidden_size));
  gru = register_module("gru", nn::GRU(nn::GRUOptions(hidden_size, hidden_size).batch_first(true).bidirectional(true)));
  output_net_ = register_module("output_net", output_net(2 * hidden_size, hidden_size, output));
  hidden = register_parameter("hidden", torch::randn({2, 1, hidden_size}));
}

torch::Tensor BiGruEncoderImpl::forward(const torch::Tensor& inputs, const torch::Tensor& lengths) {
  // The recurrence reads float32 under bfloat16 autocast too: LibTorch's CPU GRU takes no
  // bfloat16 input beside float32 weights.
  const torch::Tensor embedded = model::at_least_float32(input_emb(inputs));
  const auto packed = nn::utils::rnn::pack_padded_sequence(embedded, lengths.to(torch::kCPU, torch::kInt64),
                                                           /*batch_first=*/true, /*enforce_sorted=*/false);
  const torch::Tensor h0 = hidden.repeat({1, inputs.size(0), 1}).contiguous();
  const torch::Tensor last = std::get<1>(gru->forward_with_packed_input(packed, h0));  // (2, B, H), batch order restored
  return output_net_->forward(torch::cat({last[0], last[1]}, -1));
}

EvaluatorImpl::EvaluatorImpl(EvaluatorOptions options_) : options(options_) { reset(); }

void EvaluatorImpl::reset() {
  word_embedding = register_module("word_embedding", nn::Embedding(options.vocabulary(), options.word_dim()));
  text_encoder = register_module("text_encoder", BiGruEncoder(options.word_dim(), options.text_hidden(), options.embedding_dim(),
                                                              options.pos_classes(), options.word_dim()));
  motion_encoder = register_module("motion_encoder", BiGruEncoder(options.movement_width(), options.motion_hidden(),
                                                                  options.embedding_dim()));
  movement_encoder = register_module("movement_encoder", MovementConvEncoder(options));
}

torch::Tensor EvaluatorImpl::text_embedding(const torch::Tensor& word_ids, const torch::Tensor& pos_ids,
                                            const torch::Tensor& lengths) {
  const torch::Tensor pos = torch::one_hot(pos_ids, options.pos_classes()).to(torch::kFloat);
  const torch::Tensor inputs = word_embedding(word_ids) + text_encoder->pos_emb(pos);
  return text_encoder(inputs, lengths);
}

torch::Tensor EvaluatorImpl::motion_embedding(const torch::Tensor& features, const torch::Tensor& lengths) {
  const torch::Tensor movements = movement_encoder(features.narrow(2, 0, options.motion_dim()));
  return motion_encoder(movements, torch::div(lengths, 4, "floor").clamp_min(1));
}

torch::Tensor matching_loss(const torch::Tensor& text_embedding, const torch::Tensor& motion_embedding, int64_t shift,
                            double margin) {
  // A loss is float32 whatever precision the embeddings were computed in.
  const torch::Tensor text = model::at_least_float32(text_embedding), motion = model::at_least_float32(motion_embedding);
  const torch::Tensor positive = (text - motion).pow(2).sum(1);
  const torch::Tensor negative_distance = (text - motion.roll(-shift, 0)).pow(2).sum(1).add(1e-12).sqrt();
  return positive.mean() + (margin - negative_distance).clamp_min(0).pow(2).mean();
}

}  // namespace ms::eval
