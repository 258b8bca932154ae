// src/util/files.h and src/util/checksum.h: atomic replacement, append-only logs, growing
// outputs and checksum trailers, including what a failing write leaves behind. The write
// errors are the kernel's own: a file size limit (RLIMIT_FSIZE, with SIGXFSZ ignored)
// makes write(2) fail with EFBIG, as a full disk makes it fail with ENOSPC (the CLI runs
// under a full and a read-only file system are in disk_faults_test.cpp).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>

#include <fstream>

#include "src/util/checksum.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"
#include "tests/expect_error.h"
#include "tests/test_support.h"

namespace ms {
namespace {

namespace fs = std::filesystem;

// While it lives, files may not grow past `bytes`: writes beyond fail with EFBIG.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    previous_signal_ = ::signal(SIGXFSZ, SIG_IGN);
    ::getrlimit(RLIMIT_FSIZE, &previous_);
    rlimit limit = previous_;
    limit.rlim_cur = bytes;
    EXPECT_EQ(::setrlimit(RLIMIT_FSIZE, &limit), 0);
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &previous_);
    ::signal(SIGXFSZ, previous_signal_);
  }

 private:
  rlimit previous_{};
  sighandler_t previous_signal_;
};

// `f` throws a DataError whose message holds every one of `parts`.
void expect_data_error(const std::function<void()>& f, const std::vector<std::string>& parts) {
  const std::string message = test::error_of(f);
  ASSERT_FALSE(message.empty()) << "no DataError";
  for (const auto& part : parts) EXPECT_NE(message.find(part), std::string::npos) << message;
}

std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

TEST(Files, AFailedAtomicWriteKeepsThePreviousFileAndSaysWhy) {
  test::ScratchDir dir("atomic_fail");
  const fs::path file = dir / "step_00000010.pt";
  write_file_atomic(file, [](std::ostream& out) { out << "previous contents"; });
  {
    const FileSizeLimit limit(4096);
    expect_data_error([&] { write_file_atomic(file, [](std::ostream& out) { out << std::string(1 << 16, 'x'); }); },
                            {file.string() + ": cannot write: File too large (the previous file is unchanged)"});
    expect_data_error(
        [&] { write_file_atomic(dir / "new.json", [](std::ostream& out) { out << std::string(1 << 16, 'y'); }); },
        {(dir / "new.json").string() + ": cannot write: File too large (nothing was written)"});
  }
  EXPECT_EQ(read_file(file), "previous contents");
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"step_00000010.pt"});  // no temporary left
}

TEST(Files, AppendFileKeepsEveryEarlierRecordWhenAnAppendFails) {
  test::ScratchDir dir("append_fail");
  const fs::path log = dir / "metrics.jsonl";
  AppendFile out(log);
  out.append("{\"step\":1}\n");
  out.append("{\"step\":2}\n");
  {
    const FileSizeLimit limit(30);
    expect_data_error([&] { out.append(std::string(100, 'z')); },
                            {log.string() + ": cannot append: File too large (the earlier records are kept)"});
  }
  // The failed record is cut at the limit; the records before it are whole.
  const std::string text = read_file(log);
  EXPECT_EQ(text.substr(0, 22), "{\"step\":1}\n{\"step\":2}\n");
  EXPECT_EQ(text.size(), 30u);
}

TEST(Files, AGrowingFileIsCompleteAfterEveryHeaderRewriteAndMovesIntoPlaceWhenFinished) {
  test::ScratchDir dir("growing");
  const fs::path path = dir / "joints.npy";
  std::vector<float> rows(5 * 6);
  for (size_t i = 0; i < rows.size(); ++i) rows[i] = static_cast<float>(i) * 0.5f;
  NpyRowWriter writer(path, {2, 3});
  writer.append(rows.data(), 2);
  writer.flush();
  // A reader (or a killed writer) sees the rows flushed so far as a valid array.
  const fs::path partial = path.string() + ".partial";
  EXPECT_FALSE(fs::exists(path));
  auto so_far = read_npy<float>(partial);
  EXPECT_EQ(so_far.shape, (std::vector<int64_t>{2, 2, 3}));
  EXPECT_EQ(so_far.data, std::vector<float>(rows.begin(), rows.begin() + 12));
  writer.append(rows.data() + 12, 3);
  writer.finish();
  EXPECT_FALSE(fs::exists(partial));
  const auto whole = read_npy<float>(path);
  EXPECT_EQ(whole.shape, (std::vector<int64_t>{5, 2, 3}));
  EXPECT_EQ(whole.data, rows);
  // The header has room for any row count and ends on a 64-byte boundary, as NumPy's do.
  const size_t header = fs::file_size(path) - rows.size() * sizeof(float);
  EXPECT_EQ(header % 64, 0u);
  EXPECT_GE(header, 10 + std::string("{'descr': '<f4', 'fortran_order': False, 'shape': (9223372036854775807, 2, 3), }").size());
}

TEST(Files, AGrowingFileThatCannotGrowSaysSoAndKeepsWhatItHad) {
  test::ScratchDir dir("growing_fail");
  const fs::path path = dir / "motion.npy";
  std::vector<float> row(263, 1.0f);
  NpyRowWriter writer(path, {263});
  writer.append(row.data(), 1);
  writer.flush();
  const FileSizeLimit limit(fs::file_size(path.string() + ".partial") + 100);
  expect_data_error([&] { writer.append(row.data(), 1); },
                          {path.string() + ".partial: cannot write: File too large (what it held before is kept)"});
}

TEST(Checksum, TrailersRoundTripInMemoryAndOnDiskAndCatchOneFlippedByte) {
  test::ScratchDir dir("checksum");
  const std::string contents = "some archive bytes\n" + std::string(3000000, 'q');
  std::string with_trailer = contents + checksum_trailer(contents);
  EXPECT_EQ(with_trailer.size(), contents.size() + kChecksumTrailerSize);
  // zlib's CRC-32 of "123456789" is the standard check value cbf43926.
  EXPECT_EQ(checksum_trailer("123456789"), "\nmotionstream-crc32 cbf43926 size 0000000000000009\n");

  const fs::path file = dir / "data.h5";
  { std::ofstream(file, std::ios::binary) << contents; }
  EXPECT_FALSE(verify_checksum_trailer(file));
  append_checksum_trailer(file);
  EXPECT_EQ(read_file(file), with_trailer);
  EXPECT_TRUE(verify_checksum_trailer(file));

  std::string copy = with_trailer;
  EXPECT_TRUE(strip_checksum_trailer(copy, "mem"));
  EXPECT_EQ(copy, contents);
  std::string plain = contents;
  EXPECT_FALSE(strip_checksum_trailer(plain, "mem"));
  EXPECT_EQ(plain, contents);

  with_trailer[1500000] ^= 0x01;
  { std::ofstream(file, std::ios::binary | std::ios::trunc) << with_trailer; }
  expect_data_error([&] { verify_checksum_trailer(file); },
                          {file.string() + ": checksum mismatch, the file is damaged", "contents differ"});
  expect_data_error([&] { strip_checksum_trailer(with_trailer, "mem"); }, {"mem: checksum mismatch"});
}

}  // namespace
}  // namespace ms
