// File helpers shared by every writer: atomic replacement and whole-file reads.
#pragma once
#include <filesystem>
#include <functional>
#include <ostream>
#include <string>

namespace ms {

// Writes `path` atomically: `write` fills a temporary file beside it, which is
// flushed, fsync'ed and renamed over `path`, so a killed process never leaves a
// half-written file. Parent directories are created. Throws DataError on failure.
void write_file_atomic(const std::filesystem::path& path,
                       const std::function<void(std::ostream&)>& write);

// Whole file as bytes; DataError naming the file when it cannot be read.
std::string read_file(const std::filesystem::path& path);

// A new, empty directory under the system's temporary directory, removed with everything
// in it when this object goes.
class ScratchDirectory {
 public:
  explicit ScratchDirectory(const std::string& prefix);
  ~ScratchDirectory();
  ScratchDirectory(const ScratchDirectory&) = delete;
  ScratchDirectory& operator=(const ScratchDirectory&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace ms
