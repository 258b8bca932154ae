// NumPy .npy files (format versions 1.0, 2.0 and 3.0): the array format of HumanML3D
// and of every tensor the CLI reads or writes.
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "src/util/files.h"

namespace ms {

// A dense C-order array with its shape.
template <typename T>
struct Array {
  std::vector<int64_t> shape;
  std::vector<T> data;

  int64_t dim(size_t i) const { return shape.at(i); }
  std::string shape_string() const;
};

// Reads a little-endian float32/float64/int32/int64/uint32/uint64 array (C or Fortran
// order) and converts it to T. Any other dtype, a truncated file or a malformed header
// is a DataError that names the file.
template <typename T>
Array<T> read_npy(const std::filesystem::path& path);

// The same from a .npy file's bytes; `name` names it in errors (e.g. "model.npz:shapedirs").
template <typename T>
Array<T> parse_npy(const std::string& bytes, const std::string& name);

// A one-element ASCII string array ('<U' UTF-32 or '|S' bytes), such as AMASS's gender;
// `is_bytes` (when given) tells which of the two it was.
std::string parse_npy_string(const std::string& bytes, const std::string& name, bool* is_bytes = nullptr);

// Writes float32 (T = float) or int64 (T = int64_t) arrays, atomically.
template <typename T>
void write_npy(const std::filesystem::path& path, const std::vector<int64_t>& shape,
               const T* data);

template <typename T>
void write_npy(const std::filesystem::path& path, const Array<T>& array) {
  write_npy(path, array.shape, array.data.data());
}

// A float32 array of shape (rows, row_shape...) written as rows arrive, for outputs too
// long to hold in memory (GrowingFile: PATH.partial until finish()). After each flush()
// the .partial file is a valid .npy of the rows so far (its header has room for any row
// count), so a killed writer leaves those.
class NpyRowWriter {
 public:
  NpyRowWriter(const std::filesystem::path& path, std::vector<int64_t> row_shape);
  void append(const float* rows, int64_t count);  // count rows, C order
  void flush();
  void finish();
  void truncate(int64_t rows);  // the first `rows` stay (flushed)
  int64_t rows() const { return rows_; }
  GrowingFile::View view() const { return file_.view(); }  // the rows of the last flush()

 private:
  std::string header() const;
  GrowingFile file_;
  std::vector<int64_t> row_shape_;
  int64_t row_size_ = 1, rows_ = 0;
};

}  // namespace ms
