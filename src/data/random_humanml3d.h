// Writes a HumanML3D-layout folder of random but valid data (finite features of
// realistic lengths, well-formed captions, splits, Mean/Std): load-time benchmarks
// and tests of the loaders at scale, where the real dataset is not available.
// The features are noise, not motion: never train on them.
#pragma once
#include <cstdint>
#include <filesystem>

namespace ms::data {

struct RandomFolderSpec {
  int clips = 14616;  // HumanML3D's motion count
  int captions_per_clip = 3;
  int min_frames = 40;
  int max_frames = 196;
  uint32_t seed = 1;
};

struct RandomFolderSummary {
  int64_t clips = 0;
  int64_t captions = 0;
  int64_t frames = 0;
};

// Clip ids are 000000, 000001, ...; every 10th caption is a sub-clip
// (start#end inside the clip), the rest describe the whole clip; ids go 80/5/15%
// to the train, val and test splits; Mean.npy is 0 and Std.npy 1 (the features are standard normal).
RandomFolderSummary write_random_humanml3d(const std::filesystem::path& root, const RandomFolderSpec& spec);

}  // namespace ms::data
