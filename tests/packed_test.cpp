#include "src/data/packed.h"

#include <cstring>

#include "src/data/hdf5_io.h"
#include "src/data/humanml3d.h"
#include "src/data/random_humanml3d.h"
#include "src/util/checksum.h"
#include "src/util/error.h"
#include "tests/expect_error.h"
#include "tests/humanml3d_fixture.h"

namespace ms::data {
namespace {

namespace fs = std::filesystem;

TEST(Packed, RealFolderAndPackedFileLoadIdentically) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("packed_real");
  test::write_real_sample_folder(dir / "HumanML3D");
  const MotionDataset from_folder = load_dataset(dir / "HumanML3D");
  pack_dataset(from_folder, dir / "out/humanml3d.h5");
  const MotionDataset from_packed = load_dataset(dir / "out/humanml3d.h5");

  EXPECT_EQ(first_difference(from_folder, from_packed), "");
  // The same, spelled out, so a lenient first_difference cannot hide a difference.
  ASSERT_EQ(from_packed.clips.size(), 2u);
  for (size_t c = 0; c < 2; ++c) {
    const Clip& a = from_folder.clips[c];
    const Clip& b = from_packed.clips[c];
    EXPECT_EQ(a.id, b.id);
    ASSERT_EQ(a.features.rows(), b.features.rows());
    EXPECT_EQ(std::memcmp(a.features.data(), b.features.data(), sizeof(float) * a.features.size()), 0);
    EXPECT_EQ(a.captions, b.captions);
  }
  EXPECT_EQ(from_packed.clips[1].captions[1].tokens[1], "stand/VERB");
  EXPECT_DOUBLE_EQ(from_packed.clips[0].captions[3].start_s, 1.03);
  EXPECT_EQ(from_packed.splits, from_folder.splits);
  EXPECT_EQ(from_packed.statistics.std(3), 0.15376593f);
  // The write went through a temporary file that is gone now.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir / "out"), fs::directory_iterator()), 1);
}

TEST(Packed, FirstDifferenceSeesOneFlippedBit) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("packed_diff");
  test::write_real_sample_folder(dir.path());
  const MotionDataset a = load_humanml3d(dir.path());
  MotionDataset b = load_humanml3d(dir.path());
  EXPECT_EQ(first_difference(a, b), "");
  uint32_t bits;
  std::memcpy(&bits, &b.clips[1].features(100, 200), 4);
  bits ^= 1u;
  std::memcpy(&b.clips[1].features(100, 200), &bits, 4);
  EXPECT_EQ(first_difference(a, b), "clip 1: clip '000000': features differ");
  b = a;
  b.clips[0].captions[2].text = "changed";
  EXPECT_EQ(first_difference(a, b), "clip 0: clip '012314': caption 2 'a person lunges and hits something, then "
                                    "backing up.' vs 'changed'");
  b = a;
  b.splits["val"].push_back("000000");
  EXPECT_EQ(first_difference(a, b), "splits differ");
}

TEST(Packed, RandomFolderWithSkippedClipsAndSplitSubsetsRoundTrips) {
  test::ScratchDir dir("packed_random");
  RandomFolderSpec spec;
  spec.clips = 40;
  const auto summary = write_random_humanml3d(dir / "HumanML3D", spec);
  EXPECT_EQ(summary.clips, 40);
  EXPECT_EQ(summary.captions, 120);
  test::write_text(dir / "HumanML3D/texts/000003.txt", "broken line\n");  // 000003 is in train
  DataOptions options;
  options.on_bad_clip = BadClipPolicy::skip;
  const MotionDataset from_folder = load_humanml3d(dir / "HumanML3D", options);
  ASSERT_EQ(from_folder.clips.size(), 39u);
  ASSERT_EQ(from_folder.skipped.size(), 1u);
  EXPECT_EQ(from_folder.caption_count(), 117u);
  EXPECT_EQ(from_folder.splits.at("val"), (std::vector<std::string>{"000016", "000036"}));

  pack_dataset(from_folder, dir / "random.h5");
  EXPECT_EQ(first_difference(from_folder, load_packed(dir / "random.h5", options)), "");

  DataOptions test_only;
  test_only.splits = {"test"};
  const MotionDataset packed_test = load_packed(dir / "random.h5", test_only);
  const MotionDataset folder_test = load_humanml3d(dir / "HumanML3D", test_only);
  ASSERT_EQ(packed_test.clips.size(), 6u);  // ids 17..19 and 37..39
  EXPECT_EQ(packed_test.clips[0].id, "000017");
  for (size_t c = 0; c < packed_test.clips.size(); ++c) {
    EXPECT_EQ(packed_test.clips[c].id, folder_test.clips[c].id);
    EXPECT_EQ(packed_test.clips[c].features, folder_test.clips[c].features);
  }
  test_only.splits = {"holdout"};
  EXPECT_EQ(test::error_of([&] { load_packed(dir / "random.h5", test_only); }),
            (dir / "random.h5").string() + ": /splits: no split 'holdout'");
}

TEST(Packed, PackingReplacesAnExistingFile) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("packed_replace");
  test::write_real_sample_folder(dir / "HumanML3D");
  test::write_text(dir / "humanml3d.h5", "old contents");
  pack_dataset(load_humanml3d(dir / "HumanML3D"), dir / "humanml3d.h5");
  EXPECT_EQ(load_packed(dir / "humanml3d.h5").clips.size(), 2u);
  test::write_text(dir / "not_a_dir", "x");
  EXPECT_NE(test::error_of([&] { pack_dataset(MotionDataset{}, dir / "not_a_dir/x.h5"); })
                .find((dir / "not_a_dir/x.h5").string()),
            std::string::npos);
}

TEST(Packed, CorruptOrForeignFilesAreDataErrorsNamingTheFile) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("packed_corrupt");
  test::write_real_sample_folder(dir / "HumanML3D");
  pack_dataset(load_humanml3d(dir / "HumanML3D"), dir / "good.h5");
  const std::string bytes = test::read_text(dir / "good.h5");
  test::write_text(dir / "truncated.h5", bytes.substr(0, bytes.size() / 2));
  test::write_text(dir / "text.h5", "hello, I am not HDF5");
  {
    hdf5::Writer foreign(dir / "foreign.h5");
    foreign.floats("/something", {1.0f, 2.0f});
    foreign.close();
    hdf5::Writer future(dir / "future.h5");
    future.attribute("format", std::string("motionstream-dataset"));
    future.attribute("format_version", int64_t{2});
    future.close();
  }
  // Files the project writes end in a checksum trailer (hdf5::write_atomic); these were
  // written without one, so they get theirs here.
  append_checksum_trailer(dir / "foreign.h5");
  append_checksum_trailer(dir / "future.h5");
  std::string damaged = bytes;
  damaged[damaged.size() / 3] ^= 0x20;
  test::write_text(dir / "damaged.h5", damaged);
  test::write_text(dir / "untrailed.h5", bytes.substr(0, bytes.size() - kChecksumTrailerSize));
  const auto error_for = [&](const std::string& name) {
    return test::error_of([&] { load_dataset(dir / name); });
  };
  testing::internal::CaptureStderr();
  const std::string truncated = error_for("truncated.h5");
  const std::string foreign = error_for("foreign.h5");
  const std::string future = error_for("future.h5");
  const std::string damaged_error = error_for("damaged.h5");
  const std::string untrailed = error_for("untrailed.h5");
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");  // HDF5's error stack is not printed
  EXPECT_EQ(truncated.rfind((dir / "truncated.h5").string() + ": ", 0), 0u) << truncated;
  EXPECT_EQ(error_for("text.h5"), (dir / "text.h5").string() + ": not an HDF5 file");
  EXPECT_EQ(foreign.rfind((dir / "foreign.h5").string() + ": attribute format: ", 0), 0u) << foreign;
  EXPECT_EQ(future, (dir / "future.h5").string() + ": format_version 2 is not supported (this build reads 1)");
  // A damaged or trailer-less file never reaches libhdf5 (which can hang on one).
  EXPECT_EQ(damaged_error.rfind((dir / "damaged.h5").string() + ": checksum mismatch, the file is damaged", 0), 0u)
      << damaged_error;
  EXPECT_EQ(untrailed.rfind((dir / "untrailed.h5").string() + ": no checksum trailer", 0), 0u) << untrailed;
  EXPECT_NE(untrailed.find("motionstream data pack"), std::string::npos) << untrailed;
  EXPECT_EQ(error_for("missing.h5"), (dir / "missing.h5").string() + ": no such dataset folder or packed file");
}

TEST(Packed, InconsistentTablesAreDataErrors) {
  test::ScratchDir dir("packed_tables");
  hdf5::Writer out(dir / "bad.h5");
  out.attribute("format", std::string("motionstream-dataset"));
  out.attribute("format_version", int64_t{1});
  out.create_matrix("/features", 10, 263);
  out.group("/clips");
  out.strings("/clips/id", {"a", "b"});
  out.int64s("/clips/offset", {0, 5});
  out.int64s("/clips/length", {5, 6});  // 11 rows claimed, 10 stored
  out.close();
  append_checksum_trailer(dir / "bad.h5");
  EXPECT_EQ(test::error_of([&] { load_packed(dir / "bad.h5"); }),
            (dir / "bad.h5").string() + ": /features: 10 rows, clips cover 11");
}

}  // namespace
}  // namespace ms::data
