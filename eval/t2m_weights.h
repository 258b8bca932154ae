// Import of the official T2M evaluator weights: `text_mot_match/model/finest.tar` is what
// T2M's TextMotionMatchTrainer.save writes — torch.save of a dict holding the state dicts
// `text_encoder`, `motion_encoder` and `movement_encoder` (collections.OrderedDict with
// `_metadata`), the optimisers' state dicts, `epoch` and `iter`. The archive is read with
// LibTorch's zip reader and its pickle with eval/python_pickle.h (LibTorch's own
// unpickler turns every OrderedDict into None); the optimiser entries are ignored and the
// tensors copied by name into an Evaluator, whose children carry the official names.
#pragma once
#include <filesystem>

#include "eval/evaluator_model.h"

namespace ms::eval {

// DataError naming the file and the first missing, unexpected or mis-shaped tensor.
// The word embedding is not part of finest.tar (T2M feeds GloVe vectors directly).
void load_t2m_weights(const std::filesystem::path& path, Evaluator& model);

}  // namespace ms::eval
