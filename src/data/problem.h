// One thing wrong with a dataset on disk, located precisely enough to fix by hand.
#pragma once
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

namespace ms::data {

struct DataProblem {
  std::filesystem::path file;
  int line = 0;  // 1-based line in `file`; 0 when the problem concerns the whole file
  std::string message;

  // "FILE:LINE: message" (or "FILE: message" for whole-file problems), the form
  // compilers use, so editors can jump to it.
  std::string to_string() const {
    return file.string() + (line > 0 ? ":" + std::to_string(line) : std::string()) + ": " + message;
  }
};

using DataProblems = std::vector<DataProblem>;

// A DataError about `file` as a problem; the "FILE: " prefix readers put on their
// messages is dropped so to_string() names the file once.
inline DataProblem problem_from_error(const std::filesystem::path& file, const std::exception& error) {
  const std::string message = error.what();
  const std::string prefix = file.string() + ": ";
  return {file, 0, message.rfind(prefix, 0) == 0 ? message.substr(prefix.size()) : message};
}

}  // namespace ms::data
