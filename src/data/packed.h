// A whole MotionDataset in one HDF5 file, so training starts without opening tens of
// thousands of small files. Layout (format_version 1):
//   attributes /format = "motionstream-dataset", /format_version = 1
//   /features            float32 (total_frames, 263), all clips concatenated
//   /clips/id            string (n_clips)
//   /clips/offset        int64 (n_clips)   first row of each clip in /features
//   /clips/length        int64 (n_clips)   frames of each clip
//   /captions/text       string (n_captions), grouped by clip, file order
//   /captions/tokens     string (n_captions), tokens joined with single spaces
//   /captions/start_s    float64 (n_captions)
//   /captions/end_s      float64 (n_captions)
//   /captions/clip_index int64 (n_captions)  non-decreasing
//   /splits/<name>       string (n_ids)
//   /statistics/mean, /statistics/std   float32 (263)
//   /skipped/id, /skipped/reason        string (n_skipped)
#pragma once
#include <filesystem>

#include "src/data/dataset.h"

namespace ms::data {

constexpr int kPackedFormatVersion = 1;

// Writes `dataset` to `path` atomically (a temporary file in the same folder, renamed
// over `path` once complete). DataError naming the file when it cannot be written.
void pack_dataset(const MotionDataset& dataset, const std::filesystem::path& path);

// Reads a packed file, keeping the clips of the splits in `options` (all of them
// must be in the file). A file that is not HDF5, another format or version, or
// inconsistent (offsets, lengths, indices, NaN/Inf) is a DataError naming the file;
// on_bad_clip does not apply (pack_dataset only writes clean data).
MotionDataset load_packed(const std::filesystem::path& path, const DataOptions& options = {});

// A HumanML3D folder (load_humanml3d) or a packed file (load_packed): the same
// dataset either way.
MotionDataset load_dataset(const std::filesystem::path& path, const DataOptions& options = {});

}  // namespace ms::data
