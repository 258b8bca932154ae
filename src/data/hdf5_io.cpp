#include "src/data/hdf5_io.h"

#include <fcntl.h>
#include <unistd.h>

#include "src/util/checksum.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::data::hdf5 {
namespace {

// Once per process, before the first HDF5 call: the default handler prints the whole
// error stack to stderr, on top of the DataError we throw.
void silence_hdf5_errors() {
  static const bool silenced = [] {
    H5::Exception::dontPrint();
    return true;
  }();
  (void)silenced;
}

std::string describe(const H5::Exception& e) {
  std::string detail = e.getDetailMsg();
  return detail.empty() ? e.getFuncName() : detail;
}

const H5::StrType& variable_string() {
  static const H5::StrType type = [] {
    H5::StrType t(H5::PredType::C_S1, H5T_VARIABLE);
    t.setCset(H5T_CSET_UTF8);
    return t;
  }();
  return type;
}

H5::DataSpace vector_space(size_t size) {
  const hsize_t dims[1] = {static_cast<hsize_t>(size)};
  return H5::DataSpace(1, dims);
}

H5::DataSpace row_block(const H5::DataSet& dataset, int64_t first_row, int64_t rows, int64_t cols,
                        H5::DataSpace& memory) {
  H5::DataSpace file_space = dataset.getSpace();
  const hsize_t offset[2] = {static_cast<hsize_t>(first_row), 0};
  const hsize_t count[2] = {static_cast<hsize_t>(rows), static_cast<hsize_t>(cols)};
  file_space.selectHyperslab(H5S_SELECT_SET, count, offset);
  memory = H5::DataSpace(2, count);
  return file_space;
}

// Creates (H5F_ACC_TRUNC) or opens read-only (H5F_ACC_RDONLY) an HDF5 file.
H5::H5File open_file(const std::filesystem::path& path, unsigned mode) {
  silence_hdf5_errors();
  if (mode == H5F_ACC_RDONLY) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw DataError(path.string() + ": missing file");
    bool is_hdf5 = false;
    try {
      is_hdf5 = H5::H5File::isHdf5(path.string());
    } catch (const H5::Exception&) {
    }
    if (!is_hdf5) throw DataError(path.string() + ": not an HDF5 file");
    // libhdf5 can loop forever on a damaged file: the checksum is checked first.
    if (!verify_checksum_trailer(path))
      throw DataError(path.string() + ": no checksum trailer (cut short, or written before motionstream added "
                                      "them): make the file again (`motionstream data pack` for a packed dataset)");
  }
  try {
    return H5::H5File(path.string(), mode);
  } catch (const H5::Exception& e) {
    throw DataError(path.string() + ": cannot " + (mode == H5F_ACC_RDONLY ? "open" : "create") + " file: " +
                    describe(e));
  }
}

template <typename T>
void write_numbers(H5::H5File& file, const std::string& name, const std::vector<T>& values,
                   const H5::PredType& file_type, const H5::PredType& memory_type) {
  H5::DataSet dataset = file.createDataSet(name, file_type, vector_space(values.size()));
  if (!values.empty()) dataset.write(values.data(), memory_type);
}

}  // namespace

// ---- Writer ---------------------------------------------------------------------

template <typename Body>
void Writer::guarded(const std::string& object, Body&& body) {
  try {
    body();
  } catch (const H5::Exception& e) {
    throw DataError(path_.string() + ": cannot write " + object + ": " + describe(e));
  }
}

Writer::Writer(const std::filesystem::path& path) : path_(path), file_(open_file(path, H5F_ACC_TRUNC)) {}

void Writer::attribute(const std::string& name, const std::string& value) {
  guarded("attribute " + name, [&] {
    H5::Group root = file_.openGroup("/");
    H5::Attribute attribute = root.createAttribute(name, variable_string(), H5::DataSpace(H5S_SCALAR));
    const char* text = value.c_str();
    attribute.write(variable_string(), &text);
  });
}

void Writer::attribute(const std::string& name, int64_t value) {
  guarded("attribute " + name, [&] {
    H5::Group root = file_.openGroup("/");
    H5::Attribute attribute = root.createAttribute(name, H5::PredType::STD_I64LE, H5::DataSpace(H5S_SCALAR));
    attribute.write(H5::PredType::NATIVE_INT64, &value);
  });
}

void Writer::group(const std::string& name) {
  guarded(name, [&] { file_.createGroup(name); });
}

void Writer::strings(const std::string& name, const std::vector<std::string>& values) {
  guarded(name, [&] {
    std::vector<const char*> pointers;
    pointers.reserve(values.size());
    for (const auto& value : values) pointers.push_back(value.c_str());
    H5::DataSet dataset = file_.createDataSet(name, variable_string(), vector_space(values.size()));
    if (!values.empty()) dataset.write(pointers.data(), variable_string());
  });
}

void Writer::int64s(const std::string& name, const std::vector<int64_t>& values) {
  guarded(name, [&] { write_numbers(file_, name, values, H5::PredType::STD_I64LE, H5::PredType::NATIVE_INT64); });
}

void Writer::doubles(const std::string& name, const std::vector<double>& values) {
  guarded(name, [&] { write_numbers(file_, name, values, H5::PredType::IEEE_F64LE, H5::PredType::NATIVE_DOUBLE); });
}

void Writer::floats(const std::string& name, const std::vector<float>& values) {
  guarded(name, [&] { write_numbers(file_, name, values, H5::PredType::IEEE_F32LE, H5::PredType::NATIVE_FLOAT); });
}

void Writer::create_matrix(const std::string& name, int64_t rows, int64_t cols) {
  guarded(name, [&] {
    const hsize_t dims[2] = {static_cast<hsize_t>(rows), static_cast<hsize_t>(cols)};
    file_.createDataSet(name, H5::PredType::IEEE_F32LE, H5::DataSpace(2, dims));
  });
}

void Writer::write_rows(const std::string& name, int64_t first_row, int64_t rows, int64_t cols, const float* data) {
  if (rows == 0) return;
  guarded(name, [&] {
    if (matrix_name_ != name) {
      matrix_ = file_.openDataSet(name);
      matrix_name_ = name;
    }
    H5::DataSpace memory;
    H5::DataSpace file_space = row_block(matrix_, first_row, rows, cols, memory);
    matrix_.write(data, H5::PredType::NATIVE_FLOAT, memory, file_space);
  });
}

void Writer::close() {
  guarded("file", [&] {
    matrix_.close();
    file_.close();
  });
}

// ---- Reader ---------------------------------------------------------------------

template <typename Body>
auto Reader::guarded(const std::string& object, Body&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const H5::Exception& e) {
    fail(object + ": " + describe(e));
  }
}

Reader::Reader(const std::filesystem::path& path) : path_(path), file_(open_file(path, H5F_ACC_RDONLY)) {}

void Reader::fail(const std::string& what) const { throw DataError(path_.string() + ": " + what); }

std::string Reader::string_attribute(const std::string& name) {
  return guarded("attribute " + name, [&] {
    H5::Attribute attribute = file_.openGroup("/").openAttribute(name);
    if (attribute.getTypeClass() != H5T_STRING) fail("attribute " + name + ": not a string");
    std::string value;
    attribute.read(attribute.getStrType(), value);
    return value;
  });
}

int64_t Reader::int64_attribute(const std::string& name) {
  return guarded("attribute " + name, [&] {
    H5::Attribute attribute = file_.openGroup("/").openAttribute(name);
    if (attribute.getTypeClass() != H5T_INTEGER || attribute.getSpace().getSimpleExtentNpoints() != 1)
      fail("attribute " + name + ": not an integer");
    int64_t value = 0;
    attribute.read(H5::PredType::NATIVE_INT64, &value);
    return value;
  });
}

std::vector<std::string> Reader::member_names(const std::string& group) {
  return guarded(group, [&] {
    H5::Group g = file_.openGroup(group);
    std::vector<std::string> names;
    for (hsize_t i = 0; i < g.getNumObjs(); ++i) names.push_back(g.getObjnameByIdx(i));
    return names;
  });
}

std::vector<int64_t> Reader::shape(const std::string& name) {
  return guarded(name, [&] {
    H5::DataSpace space = file_.openDataSet(name).getSpace();
    std::vector<hsize_t> dims(static_cast<size_t>(space.getSimpleExtentNdims()));
    space.getSimpleExtentDims(dims.data());
    return std::vector<int64_t>(dims.begin(), dims.end());
  });
}

std::vector<std::string> Reader::strings(const std::string& name) {
  return guarded(name, [&] {
    H5::DataSet dataset = file_.openDataSet(name);
    if (dataset.getTypeClass() != H5T_STRING || !dataset.getStrType().isVariableStr())
      fail(name + ": not a variable-length string dataset");
    H5::DataSpace space = dataset.getSpace();
    if (space.getSimpleExtentNdims() != 1) fail(name + ": not one-dimensional");
    std::vector<char*> pointers(static_cast<size_t>(space.getSimpleExtentNpoints()), nullptr);
    if (pointers.empty()) return std::vector<std::string>{};
    dataset.read(pointers.data(), variable_string());
    std::vector<std::string> values;
    values.reserve(pointers.size());
    for (const char* p : pointers) values.emplace_back(p ? p : "");
    H5::DataSet::vlenReclaim(pointers.data(), variable_string(), space);
    return values;
  });
}

template <typename T>
std::vector<T> Reader::numbers(const std::string& name, const H5::PredType& memory_type) {
  return guarded(name, [&] {
    H5::DataSet dataset = file_.openDataSet(name);
    const H5T_class_t type_class = dataset.getTypeClass();
    if (type_class != H5T_INTEGER && type_class != H5T_FLOAT) fail(name + ": not a numeric dataset");
    H5::DataSpace space = dataset.getSpace();
    if (space.getSimpleExtentNdims() != 1) fail(name + ": not one-dimensional");
    std::vector<T> values(static_cast<size_t>(space.getSimpleExtentNpoints()));
    if (!values.empty()) dataset.read(values.data(), memory_type);
    return values;
  });
}

std::vector<int64_t> Reader::int64s(const std::string& name) {
  return numbers<int64_t>(name, H5::PredType::NATIVE_INT64);
}
std::vector<double> Reader::doubles(const std::string& name) {
  return numbers<double>(name, H5::PredType::NATIVE_DOUBLE);
}
std::vector<float> Reader::floats(const std::string& name) {
  return numbers<float>(name, H5::PredType::NATIVE_FLOAT);
}

void Reader::read_rows(const std::string& name, int64_t first_row, int64_t rows, int64_t cols, float* data) {
  if (rows == 0) return;
  guarded(name, [&] {
    if (matrix_name_ != name) {
      matrix_ = file_.openDataSet(name);
      matrix_name_ = name;
    }
    H5::DataSpace memory;
    H5::DataSpace file_space = row_block(matrix_, first_row, rows, cols, memory);
    matrix_.read(data, H5::PredType::NATIVE_FLOAT, memory, file_space);
  });
}

void write_atomic(const std::filesystem::path& path, const std::function<void(Writer&)>& fill) {
  namespace fs = std::filesystem;
  const fs::path parent = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw DataError(path.string() + ": cannot create directory: " + ec.message());
  const fs::path temporary = parent / ("." + path.filename().string() + ".tmp" + std::to_string(::getpid()));
  try {
    Writer out(temporary);
    fill(out);
    out.close();
    append_checksum_trailer(temporary);
  } catch (const DataError& e) {
    fs::remove(temporary, ec);
    std::string message = e.what();
    if (message.rfind(temporary.string(), 0) == 0) message = path.string() + message.substr(temporary.string().size());
    throw DataError(message + unchanged_note(path));
  }
  if (const int fd = ::open(temporary.c_str(), O_RDONLY); fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  fs::rename(temporary, path, ec);
  if (ec) {
    fs::remove(temporary, ec);
    throw DataError(path.string() + ": cannot replace: " + ec.message() + unchanged_note(path));
  }
}

}  // namespace ms::data::hdf5
