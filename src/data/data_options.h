// Where a text-motion dataset is and which of its items are trained and evaluated on. Each
// default is written here once (HumanML3D's official loader); declare() gives them their
// `data.*` keys.
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "src/util/option_declarations.h"

namespace ms::data {

enum class BadClipPolicy {
  fail,  // the first bad clip is a DataError naming its file
  skip,  // bad clips are left out and listed in MotionDataset::skipped
};

// The names configs and --on-bad-clip use.
inline const std::vector<std::pair<std::string, BadClipPolicy>> kBadClipPolicies = {{"fail", BadClipPolicy::fail},
                                                                                  {"skip", BadClipPolicy::skip}};
// One of kBadClipPolicies' names; anything else is a UsageError naming `key`.
BadClipPolicy parse_bad_clip_policy(const std::string& value, const std::string& key);

struct DataOptions {
  std::string root = "data/HumanML3D";  // a HumanML3D-layout folder or a packed .h5 file
  std::string sequences;                // composition sequences: folder with <split>.json + features/
  double feat_bias = 5.0;               // Std divisor of the root and foot-contact dims (MoMask's RVQ-VAE: 5)
  // Training-item length bounds in frames (see training_items). An item is kept when
  // min_frames <= length <= max_source_frames, both inclusive; a sampler then takes a
  // window of at most max_frames frames from it (item_window).
  int min_frames = 40;
  int max_frames = 196;         // the model window (HumanML3D max_motion_length)
  int max_source_frames = 199;  // the official loader keeps lengths < 200
  double fps = 20.0;            // converts caption start/end seconds to frames (HumanML3D: 20)
  BadClipPolicy on_bad_clip = BadClipPolicy::fail;
  // Split files (<root>/<name>.txt) to load; the clips loaded are the union of
  // their ids.
  std::vector<std::string> splits = {"train", "val", "test"};

  void declare(const OptionDeclarations& d) {
    d.add("root", &root, "A HumanML3D-layout folder or a file packed by `motionstream data pack` (.h5).");
    d.add("sequences", &sequences,
          "Composition sequences: a folder holding <split>.json (BABEL v1.0 format) and "
          "features/<sid>.npy; empty for none.");
    d.add("min_frames", &min_frames, "Shortest motion (frames) used.", {{1}, {}});
    d.add("max_frames", &max_frames, "Longest motion (frames) used.", {{1}, {}});
    d.add("fps", &fps, "Frame rate of the features (HumanML3D 20, BABEL 30).", {{1.0}, {1000.0}});
    d.add_choice("on_bad_clip", &on_bad_clip, kBadClipPolicies,
                 "A clip that cannot be read: fail (stop, naming it) or skip (count and go on).");
    d.add("feat_bias", &feat_bias, "Std divisor for the root (0..3) and foot-contact dims before normalising (1 = none).",
          {{1e-6}, {1e6}});
  }
};

}  // namespace ms::data
