// Reader of a HumanML3D folder as the official scripts leave it:
//   new_joint_vecs/<id>.npy   (T, 263) float32 or float64
//   texts/<id>.txt            one caption a line: text#word/POS word/POS ...#start#end
//   <split>.txt               ids, one a line (train.txt, val.txt, test.txt, ...)
//   Mean.npy, Std.npy         (263,)
#pragma once
#include <filesystem>
#include <optional>
#include <string>

#include "src/data/dataset.h"
#include "src/data/problem.h"

namespace ms::data {

// Every problem in the folder for the splits in `options`: missing or unreadable
// files, malformed caption lines (with their line numbers), arrays of the wrong
// shape, NaN/Inf values, clips too short to be motions, split ids without files
// (naming the split file and line), invalid statistics. Empty when the folder loads
// cleanly. Never throws for bad data.
DataProblems check_humanml3d(const std::filesystem::path& root, const DataOptions& options = {});

// Loads the clips of the splits in `options`. A problem with the folder itself (split
// files, Mean/Std) is a DataError; a bad clip is a DataError naming its file under
// BadClipPolicy::fail, and is left out and listed in `skipped` under ::skip.
MotionDataset load_humanml3d(const std::filesystem::path& root, const DataOptions& options = {});

// One texts line (line_number is 1-based, for messages). Follows the official
// parser: the line is stripped and split on '#' into exactly 4 fields; tokens are
// split on single spaces and each must be word/POS; start and end are decimal
// seconds >= 0 with end > start unless both are 0, and "nan" reads as 0 as the
// official loader does. nullopt with the problems appended when malformed.
std::optional<Caption> parse_caption_line(const std::string& line, const std::filesystem::path& file,
                                          int line_number, DataProblems& problems);

}  // namespace ms::data
