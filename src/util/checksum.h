// Checksum trailers: files the project writes and reads back (checkpoints, packed
// datasets) end in "\nmotionstream-crc32 XXXXXXXX size XXXXXXXXXXXXXXXX\n" (hex), the
// CRC-32 (zlib's) and length of every byte before it. The readers underneath (LibTorch's
// archive reader skips its zip CRCs; libhdf5 can hang on a damaged file) would otherwise
// meet damaged bytes, so the trailer is verified before they see any.
#pragma once
#include <cstddef>
#include <filesystem>
#include <string>

namespace ms {

constexpr size_t kChecksumTrailerSize = 51;

// The trailer for `bytes`.
std::string checksum_trailer(const std::string& bytes);

// Appends the trailer of the file's contents to it, reading it in pieces.
void append_checksum_trailer(const std::filesystem::path& file);

// Whether the bytes end in a trailer; if so, checks it and drops it. A trailer that does
// not match is a DataError naming `name`.
bool strip_checksum_trailer(std::string& bytes, const std::string& name);

// The same for a file on disk, read in pieces (it stays as it is): whether it has a
// trailer; a mismatch is a DataError naming the file.
bool verify_checksum_trailer(const std::filesystem::path& file);

}  // namespace ms
