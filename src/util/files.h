// File helpers shared by every writer: atomic replacement and whole-file reads.
#pragma once
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <ostream>
#include <string>

namespace ms {

// Writes `path` atomically: `write` fills a temporary file beside it, which is
// flushed, fsync'ed and renamed over `path`, so a killed process never leaves a
// half-written file. Parent directories are created. A failed write (a full disk, a
// read-only folder, a file size limit) removes the temporary and throws DataError
// naming the file and the system's reason, and saying the previous file is unchanged.
void write_file_atomic(const std::filesystem::path& path,
                       const std::function<void(std::ostream&)>& write);

// A log that only grows (metrics lines, TensorBoard records): each append() reaches the
// file in one write(2) before it returns. A failed append throws DataError naming the
// file and the system's reason; what was appended before stays (at most the failed
// record is cut short, which readers of these logs skip).
class AppendFile {
 public:
  explicit AppendFile(const std::filesystem::path& path);  // created if absent
  ~AppendFile();
  AppendFile(const AppendFile&) = delete;
  AppendFile& operator=(const AppendFile&) = delete;
  void append(const std::string& bytes);
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int fd_ = -1;
};

// An output too long to hold in memory (a long stream's motion.npy or motion.bvh),
// written front to back into PATH.partial and renamed to PATH by finish(). Its header
// (the first bytes, of a length fixed by the first append) is rewritten in place as it
// grows, so after each rewrite_header() the .partial file is a complete, readable file of
// what came so far: a killed process leaves it, never a broken PATH. Errors are
// DataErrors naming the file and the system's reason.
//
// view() reads the file as it stood at the last rewrite_header() while it keeps growing
// (a server's download of a stream still running), without holding it in memory.
class GrowingFile {
 public:
  // The complete file of the last rewrite_header(): that header, then the bytes after
  // it up to where the file then ended, read from a descriptor that stays valid when the
  // file is renamed or grows on.
  class View {
   public:
    uint64_t size() const { return size_; }
    // Up to `length` bytes from `offset`; fewer only at the end. DataError on a failed read.
    std::string read(uint64_t offset, size_t length) const;

   private:
    friend class GrowingFile;
    std::shared_ptr<const int> fd_;
    std::string header_, name_;
    uint64_t size_ = 0;
  };

  explicit GrowingFile(const std::filesystem::path& path);
  ~GrowingFile();  // unfinished: the .partial file stays
  GrowingFile(const GrowingFile&) = delete;
  GrowingFile& operator=(const GrowingFile&) = delete;
  void append(const std::string& bytes);
  void rewrite_header(const std::string& header);  // exactly as long as the first append
  void finish();                                    // fsync, then rename over the path
  // Drops what follows the first `bytes` (at least the header); the next append goes there.
  void truncate(uint64_t bytes);
  uint64_t size() const { return size_; }
  std::filesystem::path partial_path() const;
  View view() const;  // not after finish()

 private:
  std::filesystem::path path_;
  int fd_ = -1;
  std::string header_;                   // as last written
  uint64_t size_ = 0, viewed_size_ = 0;  // bytes now; bytes at the last header
};

// What a failed write of `path` leaves: " (the previous file is unchanged)" when there
// is one, else " (nothing was written)"; every failed-write message ends in it.
std::string unchanged_note(const std::filesystem::path& path);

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
