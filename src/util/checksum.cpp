#include "src/util/checksum.h"

#include <fmt/format.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <optional>
#include <vector>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms {
namespace {

constexpr const char* kTag = "\nmotionstream-crc32 ";

uint32_t crc32_update(uint32_t crc, const char* data, size_t size) {
  uLong c = crc;
  for (size_t at = 0; at < size; at += 1u << 30) {
    const size_t n = std::min<size_t>(size - at, 1u << 30);
    c = crc32(c, reinterpret_cast<const Bytef*>(data + at), static_cast<uInt>(n));
  }
  return static_cast<uint32_t>(c);
}

uint32_t crc32_initial() { return static_cast<uint32_t>(crc32(0L, Z_NULL, 0)); }

std::string format_trailer(uint32_t crc, size_t size) { return fmt::format("{}{:08x} size {:016x}\n", kTag, crc, size); }

struct Trailer {
  uint32_t crc;
  size_t size;
};

std::optional<Trailer> parse_trailer(const std::string& tail) {
  if (tail.size() != kChecksumTrailerSize || tail.rfind(kTag, 0) != 0 || tail.compare(28, 6, " size ") != 0 ||
      tail.back() != '\n')
    return std::nullopt;
  const auto hex = [](const std::string& digits) {
    if (digits.find_first_not_of("0123456789abcdef") != std::string::npos) throw std::invalid_argument(digits);
    return std::stoull(digits, nullptr, 16);
  };
  try {
    return Trailer{static_cast<uint32_t>(hex(tail.substr(20, 8))), static_cast<size_t>(hex(tail.substr(34, 16)))};
  } catch (const std::exception&) {
    return std::nullopt;  // not a trailer after all
  }
}

[[noreturn]] void mismatch(const std::string& name, const Trailer& trailer, size_t found) {
  throw DataError(fmt::format("{}: checksum mismatch, the file is damaged ({} bytes recorded, {} found{})", name,
                              trailer.size, found, trailer.size == found ? ", contents differ" : ""));
}

// Calls `each` with the file's bytes in pieces, up to `limit` bytes.
template <typename Each>
void read_pieces(std::ifstream& in, size_t limit, const std::filesystem::path& file, Each&& each) {
  std::vector<char> piece(1 << 20);
  while (limit > 0) {
    const size_t n = std::min(limit, piece.size());
    if (!in.read(piece.data(), static_cast<std::streamsize>(n)))
      throw DataError(file.string() + ": cannot read: " + std::strerror(errno));
    each(piece.data(), n);
    limit -= n;
  }
}

}  // namespace

std::string checksum_trailer(const std::string& bytes) {
  return format_trailer(crc32_update(crc32_initial(), bytes.data(), bytes.size()), bytes.size());
}

void append_checksum_trailer(const std::filesystem::path& file) {
  std::error_code ec;
  const size_t size = std::filesystem::file_size(file, ec);
  if (ec) throw DataError(file.string() + ": cannot read: " + ec.message());
  std::ifstream in(file, std::ios::binary);
  if (!in) throw DataError(file.string() + ": cannot read: " + std::strerror(errno));
  uint32_t crc = crc32_initial();
  read_pieces(in, size, file, [&](const char* data, size_t n) { crc = crc32_update(crc, data, n); });
  in.close();
  AppendFile(file).append(format_trailer(crc, size));
}

bool strip_checksum_trailer(std::string& bytes, const std::string& name) {
  if (bytes.size() < kChecksumTrailerSize) return false;
  const auto trailer = parse_trailer(bytes.substr(bytes.size() - kChecksumTrailerSize));
  if (!trailer) return false;
  bytes.resize(bytes.size() - kChecksumTrailerSize);
  if (trailer->size != bytes.size() || trailer->crc != crc32_update(crc32_initial(), bytes.data(), bytes.size()))
    mismatch(name, *trailer, bytes.size());
  return true;
}

bool verify_checksum_trailer(const std::filesystem::path& file) {
  std::error_code ec;
  const size_t size = std::filesystem::file_size(file, ec);
  if (ec) throw DataError(file.string() + ": cannot open: " + ec.message());
  if (size < kChecksumTrailerSize) return false;
  std::ifstream in(file, std::ios::binary);
  if (!in) throw DataError(file.string() + ": cannot open: " + std::strerror(errno));
  std::string tail(kChecksumTrailerSize, '\0');
  in.seekg(static_cast<std::streamoff>(size - kChecksumTrailerSize));
  if (!in.read(tail.data(), static_cast<std::streamsize>(tail.size())))
    throw DataError(file.string() + ": cannot read: " + std::strerror(errno));
  const auto trailer = parse_trailer(tail);
  if (!trailer) return false;
  const size_t content = size - kChecksumTrailerSize;
  if (trailer->size != content) mismatch(file.string(), *trailer, content);
  in.seekg(0);
  uint32_t crc = crc32_initial();
  read_pieces(in, content, file, [&](const char* data, size_t n) { crc = crc32_update(crc, data, n); });
  if (crc != trailer->crc) mismatch(file.string(), *trailer, content);
  return true;
}

}  // namespace ms
