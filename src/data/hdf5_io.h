// Thin HDF5 helpers for the packed dataset: 1-D string and number datasets, a 2-D
// float32 matrix written and read in row blocks, scalar attributes on the root.
// Every failure is a DataError "<file>: <object>: <reason>"; HDF5's own error stack
// printing is turned off, so a bad file gives one message and no stack dump. Every file
// written ends in a checksum trailer (src/util/checksum.h), checked before libhdf5 reads
// a byte of it: a damaged file is refused instead of reaching the library, which can
// hang on one (found by tests/fuzz/packed_fuzz.cpp).
#pragma once
#include <H5Cpp.h>

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace ms::data::hdf5 {

class Writer {
 public:
  // Creates (truncates) `path`.
  explicit Writer(const std::filesystem::path& path);

  void attribute(const std::string& name, const std::string& value);
  void attribute(const std::string& name, int64_t value);
  void group(const std::string& name);
  void strings(const std::string& name, const std::vector<std::string>& values);
  void int64s(const std::string& name, const std::vector<int64_t>& values);
  void doubles(const std::string& name, const std::vector<double>& values);
  void floats(const std::string& name, const std::vector<float>& values);
  void create_matrix(const std::string& name, int64_t rows, int64_t cols);
  void write_rows(const std::string& name, int64_t first_row, int64_t rows, int64_t cols, const float* data);
  void close();

 private:
  template <typename Body>
  void guarded(const std::string& object, Body&& body);

  std::filesystem::path path_;
  H5::H5File file_;
  std::string matrix_name_;  // kept open across write_rows calls
  H5::DataSet matrix_;
};

// Writes `path` atomically: `fill` writes a temporary file beside it, which is fsync'ed
// and renamed over `path`, so a killed writer never leaves a half-written file. Errors
// name `path`, not the temporary.
void write_atomic(const std::filesystem::path& path, const std::function<void(Writer&)>& fill);

class Reader {
 public:
  // DataError when `path` is missing or not an HDF5 file.
  explicit Reader(const std::filesystem::path& path);

  std::string string_attribute(const std::string& name);
  int64_t int64_attribute(const std::string& name);
  std::vector<std::string> member_names(const std::string& group);
  std::vector<std::string> strings(const std::string& name);
  std::vector<int64_t> int64s(const std::string& name);
  std::vector<double> doubles(const std::string& name);
  std::vector<float> floats(const std::string& name);
  // Dimensions of a dataset.
  std::vector<int64_t> shape(const std::string& name);
  void read_rows(const std::string& name, int64_t first_row, int64_t rows, int64_t cols, float* data);

  // "<file>: <what>" as a DataError, for inconsistencies the caller finds.
  [[noreturn]] void fail(const std::string& what) const;

 private:
  template <typename Body>
  auto guarded(const std::string& object, Body&& body) -> decltype(body());
  template <typename T>
  std::vector<T> numbers(const std::string& name, const H5::PredType& memory_type);

  std::filesystem::path path_;
  H5::H5File file_;
  std::string matrix_name_;  // kept open across read_rows calls
  H5::DataSet matrix_;
};

}  // namespace ms::data::hdf5
