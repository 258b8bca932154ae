#include "train/tensorboard.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstring>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::train {

namespace {

namespace fs = std::filesystem;
using google::protobuf::io::CodedOutputStream;
using google::protobuf::io::StringOutputStream;

// Protobuf wire types.
constexpr uint32_t kVarint = 0, kFixed64 = 1, kLengthDelimited = 2, kFixed32 = 5;
constexpr uint32_t tag(uint32_t field, uint32_t wire_type) { return field << 3 | wire_type; }

double wall_time() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Event { double wall_time = 1; int64 step = 2; string file_version = 3 | Summary summary = 5; }
std::string event(int64_t step, uint32_t field, const std::string& payload) {
  std::string bytes;
  {
    StringOutputStream raw(&bytes);
    CodedOutputStream out(&raw);
    double time = wall_time();
    uint64_t bits;
    std::memcpy(&bits, &time, sizeof bits);
    out.WriteTag(tag(1, kFixed64));
    out.WriteLittleEndian64(bits);
    out.WriteTag(tag(2, kVarint));
    out.WriteVarint64(static_cast<uint64_t>(step));
    out.WriteTag(tag(field, kLengthDelimited));
    out.WriteVarint32(static_cast<uint32_t>(payload.size()));
    out.WriteString(payload);
  }
  return bytes;
}

// Summary { repeated Value value = 1; }, Value { string tag = 1; float simple_value = 2; }
std::string summary(const std::vector<std::pair<std::string, double>>& scalars) {
  std::string bytes;
  {
    StringOutputStream raw(&bytes);
    CodedOutputStream out(&raw);
    for (const auto& [name, value] : scalars) {
      std::string entry;
      {
        StringOutputStream entry_raw(&entry);
        CodedOutputStream e(&entry_raw);
        e.WriteTag(tag(1, kLengthDelimited));
        e.WriteVarint32(static_cast<uint32_t>(name.size()));
        e.WriteString(name);
        const float v = static_cast<float>(value);
        uint32_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        e.WriteTag(tag(2, kFixed32));
        e.WriteLittleEndian32(bits);
      }
      out.WriteTag(tag(1, kLengthDelimited));
      out.WriteVarint32(static_cast<uint32_t>(entry.size()));
      out.WriteString(entry);
    }
  }
  return bytes;
}

std::string little_endian(uint64_t value, int bytes) {
  std::string out;
  for (int i = 0; i < bytes; ++i) out.push_back(static_cast<char>(value >> (8 * i) & 0xff));
  return out;
}

uint64_t read_little_endian(const std::string& bytes, size_t at, int count) {
  uint64_t value = 0;
  for (int i = 0; i < count; ++i) value |= static_cast<uint64_t>(static_cast<unsigned char>(bytes[at + i])) << (8 * i);
  return value;
}

}  // namespace

uint32_t crc32c(const std::string& bytes) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = c & 1 ? 0x82F63B78u ^ (c >> 1) : c >> 1;  // reflected Castagnoli polynomial
      t[i] = c;
    }
    return t;
  }();
  uint32_t crc = 0xFFFFFFFFu;
  for (unsigned char b : bytes) crc = table[(crc ^ b) & 0xff] ^ (crc >> 8);
  return crc ^ 0xFFFFFFFFu;
}

uint32_t masked_crc32c(const std::string& bytes) {
  const uint32_t crc = crc32c(bytes);
  return ((crc >> 15) | (crc << 17)) + 0xa282ead8u;
}

EventFileWriter::EventFileWriter(const fs::path& dir) {
  fs::create_directories(dir);
  char host[256] = "localhost";
  gethostname(host, sizeof host - 1);
  out_ = std::make_unique<AppendFile>(dir / ("events.out.tfevents." + std::to_string(static_cast<int64_t>(wall_time())) +
                                              "." + host + "." + std::to_string(getpid())));
  write_record(event(0, 3, "brain.Event:2"));
}

void EventFileWriter::add_scalars(int64_t step, const std::vector<std::pair<std::string, double>>& scalars) {
  write_record(event(step, 5, summary(scalars)));
}

void EventFileWriter::write_record(const std::string& data) {
  const std::string length = little_endian(data.size(), 8);
  out_->append(length + little_endian(masked_crc32c(length), 4) + data + little_endian(masked_crc32c(data), 4));
}

std::vector<std::string> read_tfrecords(const fs::path& file) {
  const std::string bytes = read_file(file);
  std::vector<std::string> records;
  size_t at = 0;
  while (at < bytes.size()) {
    const std::string where = file.string() + ": record " + std::to_string(records.size());
    if (bytes.size() - at < 12) throw DataError(where + ": truncated header");
    const std::string length = bytes.substr(at, 8);
    const uint64_t n = read_little_endian(bytes, at, 8);
    if (read_little_endian(bytes, at + 8, 4) != masked_crc32c(length)) throw DataError(where + ": bad length CRC");
    if (bytes.size() - at - 12 < n + 4) throw DataError(where + ": truncated data");
    std::string data = bytes.substr(at + 12, n);
    if (read_little_endian(bytes, at + 12 + n, 4) != masked_crc32c(data)) throw DataError(where + ": bad data CRC");
    records.push_back(std::move(data));
    at += 12 + n + 4;
  }
  return records;
}

}  // namespace ms::train
