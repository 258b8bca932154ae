// Which items of a text-motion dataset are trained and evaluated on. Each default is
// written here once (HumanML3D's official loader); src/config binds them to `data.*`.
#pragma once
#include <string>
#include <utility>
#include <vector>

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
};

}  // namespace ms::data
