#include "src/util/npy.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <fstream>
#include <regex>
#include <sstream>
#include <type_traits>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms {
namespace {

struct Header {
  std::string descr;
  bool fortran_order = false;
  std::vector<int64_t> shape;
  size_t data_offset = 0;
};

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw DataError(path + ": not a valid .npy file: " + what);
}

Header parse_header(const std::string& path, const std::string& bytes) {
  static const char kMagic[] = "\x93NUMPY";
  if (bytes.size() < 10 || bytes.compare(0, 6, kMagic, 6) != 0) fail(path, "missing magic");
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_len = 0, prefix = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
    prefix = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) fail(path, "truncated header");
    for (int i = 0; i < 4; ++i) header_len |= size_t(static_cast<unsigned char>(bytes[8 + i])) << (8 * i);
    prefix = 12;
  } else {
    fail(path, "unsupported format version " + std::to_string(major));
  }
  if (bytes.size() < prefix + header_len) fail(path, "truncated header");
  const std::string dict = bytes.substr(prefix, header_len);
  Header h;
  h.data_offset = prefix + header_len;
  std::smatch m;
  if (!std::regex_search(dict, m, std::regex(R"('descr'\s*:\s*'([^']*)')"))) fail(path, "no descr");
  h.descr = m[1];
  if (!std::regex_search(dict, m, std::regex(R"('fortran_order'\s*:\s*(True|False))")))
    fail(path, "no fortran_order");
  h.fortran_order = m[1] == "True";
  if (!std::regex_search(dict, m, std::regex(R"('shape'\s*:\s*\(([^)]*)\))"))) fail(path, "no shape");
  std::string dims = m[1];
  std::regex number(R"(\d+)");
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), number); it != std::sregex_iterator(); ++it) {
    if (it->length() > 18) fail(path, "shape entry " + it->str() + " is too large");
    h.shape.push_back(std::stoll(it->str()));
  }
  return h;
}

// Every value must be representable in T: a float becomes an integer only when it is
// one, and float64 narrows to float32 only within its range (NaN and infinities stay).
template <typename T, typename Src>
bool representable(Src value) {
  if constexpr (std::is_floating_point_v<Src> && std::is_integral_v<T>) {
    return std::isfinite(value) && value == std::trunc(value) &&
           value >= static_cast<Src>(std::numeric_limits<T>::min()) &&
           value < -static_cast<Src>(std::numeric_limits<T>::min());
  } else if constexpr (std::is_floating_point_v<Src> && std::is_floating_point_v<T> && sizeof(T) < sizeof(Src)) {
    return !std::isfinite(value) || std::abs(value) <= static_cast<Src>(std::numeric_limits<T>::max());
  } else if constexpr (std::is_integral_v<Src> && std::is_integral_v<T>) {
    return std::is_signed_v<Src> || value <= static_cast<std::make_unsigned_t<T>>(std::numeric_limits<T>::max());
  } else {
    return true;  // integers to floats round
  }
}

template <typename Src, typename T>
void convert(const char* src, size_t count, std::vector<T>& out, const std::string& path) {
  out.resize(count);
  for (size_t i = 0; i < count; ++i) {
    Src value;
    std::memcpy(&value, src + i * sizeof(Src), sizeof(Src));
    if (!representable<T>(value))
      fail(path, "element " + std::to_string(i) + " (" + std::to_string(value) + ") does not fit the array's type");
    out[i] = static_cast<T>(value);
  }
}

// Fortran order -> C order, for any rank.
template <typename T>
std::vector<T> to_c_order(const std::vector<T>& f, const std::vector<int64_t>& shape) {
  std::vector<T> c(f.size());
  std::vector<int64_t> index(shape.size(), 0);
  for (size_t flat_f = 0; flat_f < f.size(); ++flat_f) {
    int64_t flat_c = 0;
    for (size_t d = 0; d < shape.size(); ++d) flat_c = flat_c * shape[d] + index[d];
    c[flat_c] = f[flat_f];
    for (size_t d = 0; d < shape.size(); ++d) {  // Fortran order: first index fastest
      if (++index[d] < shape[d]) break;
      index[d] = 0;
    }
  }
  return c;
}

std::string array_shape_string(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + (shape.size() == 1 ? ",)" : ")");
}

template <typename T>
const char* descr_of();
template <>
const char* descr_of<float>() { return "<f4"; }
template <>
const char* descr_of<int64_t>() { return "<i8"; }

}  // namespace

template <typename T>
std::string Array<T>::shape_string() const {
  return array_shape_string(shape);
}

template <typename T>
Array<T> parse_npy(const std::string& bytes, const std::string& path) {
  const Header h = parse_header(path, bytes);
  std::string type = h.descr;
  if (!type.empty() && (type[0] == '<' || type[0] == '|' || type[0] == '=')) type = type.substr(1);
  else if (!type.empty() && type[0] == '>') fail(path, "big-endian dtype '" + h.descr + "' is not supported");
  size_t item = 0;
  if (type == "f4" || type == "i4" || type == "u4") item = 4;
  else if (type == "f8" || type == "i8" || type == "u8") item = 8;
  else fail(path, "dtype '" + h.descr + "' is not supported (float32/64, int32/64, uint32/64)");
  // The element count, checked against the bytes present as it is multiplied up, so a
  // huge shape can neither overflow nor allocate.
  const size_t available = (bytes.size() - h.data_offset) / item;
  size_t count = 1;
  for (int64_t d : h.shape) {
    if (d != 0 && count > available / static_cast<size_t>(d)) count = available + 1;  // more than present
    else count *= static_cast<size_t>(d);
  }
  if (count > available)
    fail(path, "data truncated: shape " + array_shape_string(h.shape) + " needs more than the " +
                   std::to_string(bytes.size() - h.data_offset) + " bytes present");
  Array<T> array;
  array.shape = h.shape;
  const char* src = bytes.data() + h.data_offset;
  if (type == "f4") convert<float>(src, count, array.data, path);
  else if (type == "f8") convert<double>(src, count, array.data, path);
  else if (type == "i4") convert<int32_t>(src, count, array.data, path);
  else if (type == "u4") convert<uint32_t>(src, count, array.data, path);
  else if (type == "u8") convert<uint64_t>(src, count, array.data, path);
  else convert<int64_t>(src, count, array.data, path);
  if (h.fortran_order && h.shape.size() > 1) array.data = to_c_order(array.data, h.shape);
  return array;
}

template <typename T>
Array<T> read_npy(const std::filesystem::path& path) {
  return parse_npy<T>(read_file(path), path.string());
}

std::string parse_npy_string(const std::string& bytes, const std::string& path, bool* is_bytes) {
  const Header h = parse_header(path, bytes);
  std::smatch m;
  if (!std::regex_match(h.descr, m, std::regex(R"(([<|=]?)([US])(\d{1,9}))")))
    fail(path, "dtype '" + h.descr + "' is not a string (<U or |S)");
  for (int64_t d : h.shape)
    if (d != 1) fail(path, "expected one string, found shape " + array_shape_string(h.shape));
  const bool unicode = m[2] == "U";
  if (is_bytes) *is_bytes = !unicode;
  const size_t chars = std::stoul(m[3]);
  const size_t size = unicode ? 4 * chars : chars;
  if (bytes.size() - h.data_offset < size) fail(path, "data truncated");
  std::string out;
  for (size_t i = 0; i < chars; ++i) {
    uint32_t c = 0;
    if (unicode) std::memcpy(&c, bytes.data() + h.data_offset + 4 * i, 4);  // UTF-32LE
    else c = static_cast<unsigned char>(bytes[h.data_offset + i]);
    if (c == 0) break;  // NumPy pads with NULs
    if (c > 0x7f) fail(path, "the string has non-ASCII characters");
    out += static_cast<char>(c);
  }
  return out;
}

namespace {

// A version 1.0 header padded with spaces to at least `min_size` bytes and so the data
// starts on a 64-byte boundary, ending in '\n'.
std::string npy_header(const char* descr, const std::vector<int64_t>& shape, size_t min_size = 0) {
  std::string dims;
  for (size_t i = 0; i < shape.size(); ++i) {
    dims += std::to_string(shape[i]) + (shape.size() == 1 || i + 1 < shape.size() ? "," : "");
    if (i + 1 < shape.size()) dims += " ";
  }
  std::string dict = std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': (" + dims + "), }";
  size_t total = std::max(10 + dict.size() + 1, min_size);
  total += (64 - total % 64) % 64;
  dict.append(total - 10 - dict.size() - 1, ' ');
  dict += '\n';
  const uint16_t len = static_cast<uint16_t>(dict.size());
  return std::string("\x93NUMPY\x01\x00", 8) + static_cast<char>(len & 0xff) + static_cast<char>(len >> 8) + dict;
}

}  // namespace

template <typename T>
void write_npy(const std::filesystem::path& path, const std::vector<int64_t>& shape, const T* data) {
  size_t count = 1;
  for (int64_t d : shape) count *= static_cast<size_t>(d);
  const std::string header = npy_header(descr_of<T>(), shape);
  write_file_atomic(path, [&](std::ostream& out) {
    out << header;
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(count * sizeof(T)));
  });
}

NpyRowWriter::NpyRowWriter(const std::filesystem::path& path, std::vector<int64_t> row_shape)
    : file_(path), row_shape_(std::move(row_shape)) {
  for (int64_t d : row_shape_) row_size_ *= d;
  file_.append(header());
}

std::string NpyRowWriter::header() const {
  std::vector<int64_t> shape = {rows_};
  shape.insert(shape.end(), row_shape_.begin(), row_shape_.end());
  // Room for a row count of 19 digits whatever the count is now.
  std::vector<int64_t> widest = shape;
  widest[0] = std::numeric_limits<int64_t>::max();
  return npy_header(descr_of<float>(), shape, npy_header(descr_of<float>(), widest).size());
}

void NpyRowWriter::append(const float* rows, int64_t count) {
  file_.append(std::string(reinterpret_cast<const char*>(rows), static_cast<size_t>(count * row_size_) * sizeof(float)));
  rows_ += count;
}

void NpyRowWriter::flush() { file_.rewrite_header(header()); }

void NpyRowWriter::truncate(int64_t rows) {
  if (rows < 0 || rows > rows_) throw std::logic_error("NpyRowWriter::truncate: " + std::to_string(rows) + " rows of " + std::to_string(rows_));
  file_.truncate(header().size() + static_cast<uint64_t>(rows * row_size_) * sizeof(float));
  rows_ = rows;
  flush();
}

void NpyRowWriter::finish() {
  flush();
  file_.finish();
}

template struct Array<float>;
template struct Array<double>;
template struct Array<int64_t>;
template Array<float> read_npy<float>(const std::filesystem::path&);
template Array<double> read_npy<double>(const std::filesystem::path&);
template Array<int64_t> read_npy<int64_t>(const std::filesystem::path&);
template Array<float> parse_npy<float>(const std::string&, const std::string&);
template Array<double> parse_npy<double>(const std::string&, const std::string&);
template Array<int64_t> parse_npy<int64_t>(const std::string&, const std::string&);
template void write_npy<float>(const std::filesystem::path&, const std::vector<int64_t>&, const float*);
template void write_npy<int64_t>(const std::filesystem::path&, const std::vector<int64_t>&, const int64_t*);

}  // namespace ms
