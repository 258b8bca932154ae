#include "src/util/text_lines.h"

#include <fstream>

#include "src/util/error.h"

namespace ms {

std::vector<std::string> read_nonblank_lines(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw DataError(path.string() + ": cannot open the file");
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos)
      throw UsageError(path.string() + ":" + std::to_string(lines.size() + 1) + ": a blank line");
    lines.push_back(line);
  }
  if (in.bad()) throw DataError(path.string() + ": read error");
  if (lines.empty()) throw UsageError(path.string() + ": no lines");
  return lines;
}

}  // namespace ms
