// How well a tokenizer reconstructs motions (paper §4, the tokenizer's table): joint and
// feature errors of the round trip on whole clips and at segment joins, and the FID of
// the reconstructed motions under the text-motion evaluator.
#pragma once
#include <torch/torch.h>

#include <map>
#include <string>
#include <vector>

#include "eval/evaluator.h"
#include "src/data/dataset.h"
#include "src/data/normalization.h"
#include "src/model/vq/tokenizer.h"

namespace ms::eval {

// Reconstruction quality of `tokenizer` on whole clips of `items` (trimmed to whole
// tokens): mpjpe_mm (mean joint error in mm of the global joints recovered from the
// de-normalised features, root trajectory drift included), root_relative_mpjpe_mm (the
// same after aligning each frame's root joint) and feature_l1 (mean absolute error of
// normalised features). Clips of at least 2·kJoinRadiusTokens tokens also give
// join_root_relative_mpjpe_mm and join_feature_l1: the error on the frames within
// kJoinRadiusTokens tokens of a split in the middle, when the two halves are tokenised
// independently and decoded as one stream (what streaming does at every segment join;
// what double-round training is for).
constexpr int64_t kJoinRadiusTokens = 2;
std::map<std::string, double> reconstruction_metrics(model::Tokenizer& tokenizer, const data::MotionDataset& dataset,
                                                     const data::Normalizer& normalizer,
                                                     const std::vector<data::TrainingItem>& items,
                                                     const c10::Device& device);

// FID between the evaluator's embeddings of the reconstructed and the real motions (each
// cut to at most `max_frames`, whole tokens).
double round_trip_fid(model::Tokenizer& tokenizer, TextMotionEvaluator& evaluator, const data::MotionDataset& dataset,
                      const data::Normalizer& normalizer, const std::vector<data::TrainingItem>& items,
                      int64_t max_frames, const c10::Device& device);

}  // namespace ms::eval
