// In-memory text-motion datasets (HumanML3D layout) and the training-item view the
// official HumanML3D Text2MotionDataset builds from them.
#pragma once
#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include "src/data/data_options.h"
#include "src/data/statistics.h"
#include "src/motion/skeleton.h"

namespace ms::data {

// One line of texts/<id>.txt: `text#word/POS word/POS ...#start_s#end_s`.
struct Caption {
  std::string text;
  std::vector<std::string> tokens;  // "word/POS", in order
  double start_s = 0.0;             // both 0: the caption describes the whole clip
  double end_s = 0.0;

  bool whole_clip() const { return start_s == 0.0 && end_s == 0.0; }
  bool operator==(const Caption& other) const {
    return text == other.text && tokens == other.tokens && start_s == other.start_s &&
           end_s == other.end_s;
  }
};

struct Clip {
  std::string id;
  motion::FeatureMatrix features;  // T x 263
  std::vector<Caption> captions;   // file order
};

// A clip left out under BadClipPolicy::skip, with the first problem found in it.
struct SkippedClip {
  std::string id;
  std::string reason;
  bool operator==(const SkippedClip& other) const { return id == other.id && reason == other.reason; }
};

struct MotionDataset {
  std::vector<Clip> clips;  // order of first appearance in the loaded split files
  // Split name ("train", ...) -> ids in file order. Only ids of loaded clips: skipped
  // clips are removed, so every id here names an entry of `clips`.
  std::map<std::string, std::vector<std::string>> splits;
  FeatureStatistics statistics;  // Mean.npy / Std.npy
  std::vector<SkippedClip> skipped;

  // Index into `clips`, or -1.
  std::ptrdiff_t index_of(const std::string& id) const;
  size_t caption_count() const;
  size_t frame_count() const;
};

// Letters, digits, '_' and '-' only (non-empty): what clip ids and split names may
// be, so they are safe as file and HDF5 dataset names.
bool is_plain_name(const std::string& name);

// UsageError naming the field unless 1 <= min_frames <= max_frames <=
// max_source_frames, fps > 0 and every split name is a plain word.
void validate(const DataOptions& options);

// One training sample: frames [start_frame, end_frame) of a clip and the captions
// that describe exactly those frames.
struct TrainingItem {
  size_t clip_index = 0;
  int start_frame = 0;
  int end_frame = 0;
  std::vector<Caption> captions;

  int length() const { return end_frame - start_frame; }
};

// The items of one split, built as HumanML3D's Text2MotionDataset builds them:
//  * a clip whose full length T is outside [min_frames, max_source_frames] gives no
//    items at all, its sub-clip captions included (the official loader skips such a
//    clip before reading its texts);
//  * the captions with start = end = 0 together form one item of the whole clip
//    (no item when there is no such caption);
//  * every other caption becomes its own item, the crop
//    [int(start_s * fps), min(int(end_s * fps), T)) (int() truncates, as Python's),
//    kept only if its length is within [min_frames, max_source_frames].
// Items come in clip order; within a clip the whole-clip item first, then crops in
// caption order (the official code also sorts by length; callers shuffle anyway).
// Why max_source_frames and not max_frames: about a third of HumanML3D clips are 199
// frames long (10 s cuts, index.csv); the official code keeps them and crops a random 196-frame
// window when sampling, so a hard 196 bound would drop a third of the data.
// An unknown split name is a UsageError.
std::vector<TrainingItem> training_items(const MotionDataset& dataset, const std::string& split,
                                         const DataOptions& options);

// The window [start + offset, start + offset + min(length, max_frames)) of `item`,
// offset clamped into range: what a sampler returns for a random offset in
// [0, length - max_frames].
TrainingItem item_window(const TrainingItem& item, int max_frames, int offset);

// The frames of an item (a copy).
motion::FeatureMatrix item_features(const MotionDataset& dataset, const TrainingItem& item);

// Empty when `a` and `b` hold the same clips (ids, bit-identical features,
// captions), splits, statistics and skipped list; otherwise a description of the
// first difference, for tests and the benchmark's cross-check.
std::string first_difference(const MotionDataset& a, const MotionDataset& b);

}  // namespace ms::data
