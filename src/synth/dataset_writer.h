// Writes the synthetic dataset in HumanML3D's layout, plus composition sequences in
// BABEL v1.0's annotation format, so the real-data readers read it unchanged:
//
//   new_joint_vecs/<id>.npy   (T, 263) float32 features
//   new_joints/<id>.npy       (T, 22, 3) float32, recover_joints of the features
//   texts/<id>.txt            caption#word/POS ...#0.0#0.0, 1-3 lines
//   train.txt val.txt test.txt   ids, 80/10/10, every family in proportion
//   Mean.npy Std.npy          (263,) over the train split (data/statistics.h)
//   sequences/<split>.json    BABEL-style: sid -> {babel_sid, feat_p, dur, seq_ann, frame_ann}
//   sequences/features/<sid>.npy  (T, 263) float32 at 20 fps
//   synth.json                the options and each clip's family
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>

namespace ms::synth {

struct SynthOptions {
  int clips = 600;
  int sequences = 60;
  uint64_t seed = 1234;
};

struct SynthSummary {
  int clips = 0;
  int captions = 0;
  int clip_frames = 0;
  int sequences = 0;
  int segments = 0;
  int sequence_frames = 0;
};

// The seeds clip `index` and sequence `index` of a dataset are generated from
// (generate_clip, generate_sequence): each item depends only on its own index.
uint64_t clip_seed(uint64_t dataset_seed, int index);
uint64_t sequence_seed(uint64_t dataset_seed, int index);

// Split of item `index` when items cycle through `cycle` kinds: the rank within
// its kind decides, 8 of every 10 to train, then one to val, one to test.
std::string split_of(int index, int cycle);

// Writes the dataset into `out`. An existing `out` must be empty or a previous
// synthetic dataset (it holds synth.json), whose files are replaced; anything else
// is a UsageError, so a wrong --out never mixes with other data.
SynthSummary write_dataset(const std::filesystem::path& out, const SynthOptions& options);

}  // namespace ms::synth
