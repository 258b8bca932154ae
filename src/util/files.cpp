#include "src/util/files.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <streambuf>
#include <vector>

#include "src/util/error.h"

namespace ms {
namespace fs = std::filesystem;

namespace {

// Writes everything or returns the errno of the failure.
int write_all(int fd, const char* data, size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    data += n;
    size -= static_cast<size_t>(n);
  }
  return 0;
}

// An ostream's buffer over a file descriptor that keeps the errno of a failed write, so
// the message can say why (std::ofstream only sets failbit).
class DescriptorBuffer : public std::streambuf {
 public:
  explicit DescriptorBuffer(int fd) : fd_(fd), buffer_(1 << 20) { reset(); }
  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override {
    if (!drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  int sync() override { return drain() ? 0 : -1; }

 private:
  void reset() { setp(buffer_.data(), buffer_.data() + buffer_.size()); }
  bool drain() {
    if (!error_) error_ = write_all(fd_, pbase(), static_cast<size_t>(pptr() - pbase()));
    reset();
    return error_ == 0;
  }
  int fd_;
  std::vector<char> buffer_;
  int error_ = 0;
};

void fsync_directory(const fs::path& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;  // best effort for directories on exotic filesystems
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

std::string unchanged_note(const fs::path& path) {
  std::error_code ec;
  return fs::exists(path, ec) ? " (the previous file is unchanged)" : " (nothing was written)";
}

void write_file_atomic(const fs::path& path, const std::function<void(std::ostream&)>& write) {
  fs::path parent = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw DataError(path.string() + ": cannot create directory: " + ec.message());
  fs::path tmp = parent / ("." + path.filename().string() + ".tmp" + std::to_string(::getpid()));
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) throw DataError(path.string() + ": cannot write: " + std::strerror(errno) + unchanged_note(path));
  int error = 0;
  try {
    DescriptorBuffer buffer(fd);
    std::ostream out(&buffer);
    write(out);
    out.flush();
    error = buffer.error() ? buffer.error() : (out ? 0 : EIO);
  } catch (...) {
    ::close(fd);
    fs::remove(tmp, ec);
    throw;
  }
  // Delayed allocation can report a full disk only here.
  if (!error && ::fsync(fd) != 0) error = errno;
  if (::close(fd) != 0 && !error) error = errno;
  if (!error) {
    fs::rename(tmp, path, ec);
    if (ec) error = ec.value();
  }
  if (error) {
    fs::remove(tmp, ec);
    throw DataError(path.string() + ": cannot write: " + std::strerror(error) + unchanged_note(path));
  }
  fsync_directory(parent);
}

AppendFile::AppendFile(const fs::path& path) : path_(path) {
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0666);
  if (fd_ < 0) throw DataError(path.string() + ": cannot open for appending: " + std::strerror(errno));
}

AppendFile::~AppendFile() { ::close(fd_); }

void AppendFile::append(const std::string& bytes) {
  if (const int error = write_all(fd_, bytes.data(), bytes.size()))
    throw DataError(path_.string() + ": cannot append: " + std::strerror(error) + " (the earlier records are kept)");
}

GrowingFile::GrowingFile(const fs::path& path) : path_(path) {
  std::error_code ec;
  if (path.has_parent_path()) fs::create_directories(path.parent_path(), ec);
  if (ec) throw DataError(path.string() + ": cannot create directory: " + ec.message());
  fd_ = ::open(partial_path().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd_ < 0) throw DataError(partial_path().string() + ": cannot write: " + std::strerror(errno));
}

GrowingFile::~GrowingFile() {
  if (fd_ >= 0) ::close(fd_);
}

fs::path GrowingFile::partial_path() const { return path_.string() + ".partial"; }

void GrowingFile::append(const std::string& bytes) {
  if (const int error = write_all(fd_, bytes.data(), bytes.size()))
    throw DataError(partial_path().string() + ": cannot write: " + std::strerror(error) +
                    " (what it held before is kept)");
  if (size_ == 0) header_ = bytes, viewed_size_ = bytes.size();
  size_ += bytes.size();
}

void GrowingFile::rewrite_header(const std::string& header) {
  if (header.size() != header_.size())
    throw std::logic_error(partial_path().string() + ": a header must keep its length");
  if (::pwrite(fd_, header.data(), header.size(), 0) != static_cast<ssize_t>(header.size()))
    throw DataError(partial_path().string() + ": cannot write: " + std::strerror(errno));
  header_ = header;
  viewed_size_ = size_;
}

void GrowingFile::truncate(uint64_t bytes) {
  if (bytes < header_.size() || bytes > size_) throw std::logic_error(partial_path().string() + ": cannot cut there");
  if (::ftruncate(fd_, static_cast<off_t>(bytes)) != 0 || ::lseek(fd_, static_cast<off_t>(bytes), SEEK_SET) < 0)
    throw DataError(partial_path().string() + ": cannot cut: " + std::strerror(errno));
  size_ = bytes;
  viewed_size_ = std::min(viewed_size_, bytes);
}

GrowingFile::View GrowingFile::view() const {
  View v;
  const int fd = ::open(partial_path().c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw DataError(partial_path().string() + ": cannot read: " + std::strerror(errno));
  v.fd_ = std::shared_ptr<const int>(new int(fd), [](const int* p) {
    ::close(*p);
    delete p;
  });
  v.header_ = header_;
  v.name_ = partial_path().string();
  v.size_ = viewed_size_;
  return v;
}

std::string GrowingFile::View::read(uint64_t offset, size_t length) const {
  if (offset >= size_) return {};
  std::string out(static_cast<size_t>(std::min<uint64_t>(length, size_ - offset)), '\0');
  size_t done = 0;
  for (; done < out.size() && offset + done < header_.size(); ++done) out[done] = header_[offset + done];
  while (done < out.size()) {
    const ssize_t got = ::pread(*fd_, &out[done], out.size() - done, static_cast<off_t>(offset + done));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) throw DataError(name_ + ": cannot read: " + (got < 0 ? std::strerror(errno) : "the file is shorter"));
    done += static_cast<size_t>(got);
  }
  return out;
}

void GrowingFile::finish() {
  if (::fsync(fd_) != 0 || ::close(fd_) != 0) {
    const int error = errno;
    fd_ = -1;
    throw DataError(partial_path().string() + ": cannot write: " + std::strerror(error) + " (left as it is)");
  }
  fd_ = -1;
  std::error_code ec;
  fs::rename(partial_path(), path_, ec);
  if (ec) throw DataError(path_.string() + ": cannot replace with " + partial_path().string() + ": " + ec.message());
  fsync_directory(path_.has_parent_path() ? path_.parent_path() : fs::path("."));
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path.string() + ": cannot open: " + std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

ScratchDirectory::ScratchDirectory(const std::string& prefix) {
  std::string pattern = (std::filesystem::temp_directory_path() / (prefix + "_XXXXXX")).string();
  if (!mkdtemp(pattern.data())) throw DataError(pattern + ": cannot make a scratch directory: " + std::strerror(errno));
  path_ = pattern;
}

ScratchDirectory::~ScratchDirectory() {
  std::error_code ignored;  // nothing of value is in it; never throw from a destructor
  std::filesystem::remove_all(path_, ignored);
}

}  // namespace ms
