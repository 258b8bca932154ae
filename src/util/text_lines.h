// Line-oriented input files (caption lists, token lists, file lists).
#pragma once
#include <filesystem>
#include <string>
#include <vector>

namespace ms {

// Every line of a text file (without its line end). DataError when it cannot be read;
// UsageError naming file:line for a blank line, and naming the file when it has none.
std::vector<std::string> read_nonblank_lines(const std::filesystem::path& path);

}  // namespace ms
