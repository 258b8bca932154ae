// TensorBoard event files beside metrics.jsonl (log.tensorboard: true), so runs can be
// watched where researchers watch them. The format is TensorFlow's: a file of TFRecords
// (uint64 length, masked CRC-32C of the length, the bytes, masked CRC-32C of the bytes),
// each an `Event` protobuf (tensorflow/core/util/event.proto): the first one carries
// file_version "brain.Event:2", the others a `Summary` of scalar values (tag,
// simple_value) at a step. The protobuf wire format is written with libprotobuf's
// coded streams (no generated code is needed for three fields).
#pragma once
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "src/util/files.h"

namespace ms::train {

class EventFileWriter {
 public:
  // A new file dir/events.out.tfevents.<seconds>.<host>.<pid> (a resumed run adds one;
  // TensorBoard reads every file of the folder).
  explicit EventFileWriter(const std::filesystem::path& dir);
  void add_scalars(int64_t step, const std::vector<std::pair<std::string, double>>& scalars);
  const std::filesystem::path& path() const { return out_->path(); }

 private:
  void write_record(const std::string& data);
  std::unique_ptr<AppendFile> out_;
};

// CRC-32C (Castagnoli), as TFRecord frames use it, and its masked form.
uint32_t crc32c(const std::string& bytes);
uint32_t masked_crc32c(const std::string& bytes);

// The records of a TFRecord file, each checked against both CRCs (DataError naming the
// file and record otherwise): for tests and for reading event files back.
std::vector<std::string> read_tfrecords(const std::filesystem::path& file);

}  // namespace ms::train
