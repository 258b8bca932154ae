// The HumanML3D text-motion matching model (Guo et al. 2022, "text_mot_match";
// T2M's networks) with the published shapes and the official state-dict names, so T2M's
// released `finest.tar` weights map one to one:
//   movement_encoder  Conv1d(259→512, k4 s2 p1) → Dropout 0.2 → LeakyReLU 0.2 → Conv1d(512→512,
//                     k4 s2 p1) → Dropout → LeakyReLU, then Linear(512→512) per step
//   motion_encoder    Linear(512→1024) → bi-GRU(1024), learned initial state, packed by
//                     length / 4 → [fwd; bwd] final states → Linear(2048→1024) → LayerNorm →
//                     LeakyReLU 0.2 → Linear(1024→512)
//   text_encoder      word vector (300) + Linear(15→300)(POS one-hot) → Linear(300→512) →
//                     bi-GRU(512) → Linear(1024→512) → LayerNorm → LeakyReLU → Linear(512→512)
// Word vectors come from `word_embedding` (GloVe rows, frozen, or a learned embedding
// over the training vocabulary when GloVe is not available).
#pragma once
#include <torch/torch.h>

#include <cstdint>

#include "eval/evaluator_options.h"

namespace ms::eval {

// Linear → LayerNorm → LeakyReLU(0.2) → Linear, children "0", "1", "3" as in the original.
torch::nn::Sequential output_net(int64_t in, int64_t hidden, int64_t out);

class MovementConvEncoderImpl : public torch::nn::Cloneable<MovementConvEncoderImpl> {
 public:
  explicit MovementConvEncoderImpl(EvaluatorOptions options);
  void reset() override;
  torch::Tensor forward(const torch::Tensor& motion);  // (B, T, 259) -> (B, T / 4, 512)
  EvaluatorOptions options;
  torch::nn::Sequential main{nullptr};
  torch::nn::Linear out_net{nullptr};
};
TORCH_MODULE(MovementConvEncoder);

// A bi-GRU over packed sequences with a learned initial state, then output_net.
class BiGruEncoderImpl : public torch::nn::Cloneable<BiGruEncoderImpl> {
 public:
  BiGruEncoderImpl(int64_t input, int64_t hidden, int64_t output, int64_t pos_classes = 0, int64_t word_dim = 0);
  void reset() override;
  // (B, T, input) with `lengths` (B) valid steps -> (B, output).
  torch::Tensor forward(const torch::Tensor& inputs, const torch::Tensor& lengths);
  int64_t input, hidden_size, output, pos_classes, word_dim;
  torch::nn::Linear pos_emb{nullptr};  // text encoder only
  torch::nn::Linear input_emb{nullptr};
  torch::nn::GRU gru{nullptr};
  torch::nn::Sequential output_net_{nullptr};
  torch::Tensor hidden;  // (2, 1, hidden)
};
TORCH_MODULE(BiGruEncoder);

class EvaluatorImpl : public torch::nn::Cloneable<EvaluatorImpl> {
 public:
  explicit EvaluatorImpl(EvaluatorOptions options);
  void reset() override;

  // word_ids, pos_ids (B, 22) int64; lengths (B): tokens incl. sos/eos -> (B, 512).
  torch::Tensor text_embedding(const torch::Tensor& word_ids, const torch::Tensor& pos_ids, const torch::Tensor& lengths);
  // Normalised features (B, T, 263), T a multiple of 4, zero beyond each length;
  // lengths (B) in frames -> (B, 512).
  torch::Tensor motion_embedding(const torch::Tensor& features, const torch::Tensor& lengths);

  EvaluatorOptions options;
  torch::nn::Embedding word_embedding{nullptr};
  BiGruEncoder text_encoder{nullptr}, motion_encoder{nullptr};
  MovementConvEncoder movement_encoder{nullptr};
};
TORCH_MODULE(Evaluator);

// T2M's contrastive matching loss: squared distance of matching pairs, and
// max(0, margin − d)² for each text against the motion `shift` rows later (1 <= shift < B).
torch::Tensor matching_loss(const torch::Tensor& text, const torch::Tensor& motion, int64_t shift, double margin = 10.0);

}  // namespace ms::eval
