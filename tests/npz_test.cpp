// NumPy .npz archives (src/util/npz.h): the real AMASS sample (stored members), the
// SMPL-H fixture models (deflated and stored), and damaged archives.
#include "src/util/npz.h"

#include <fstream>

#include "src/util/error.h"
#include "tests/expect_error.h"
#include "tests/npz_writer.h"
#include "tests/humanml3d_fixture.h"

namespace ms {
namespace {

namespace fs = std::filesystem;

const fs::path kModels = "tests/fixtures/amass/smplh";

TEST(Npz, ReadsTheRealAmassSample) {
  const char* const sample = "amass/support_data/github_data/amass_sample.npz";
  MS_SAMPLE_DATA_OR_SKIP(sample);
  const NpzFile npz(test::sample_data_dir() / sample);
  for (const char* key : {"poses", "trans", "betas", "gender", "mocap_framerate"}) EXPECT_TRUE(npz.contains(key)) << key;
  const Array<double> poses = npz.array<double>("poses");
  EXPECT_EQ(poses.shape, (std::vector<int64_t>{601, 156}));
  EXPECT_EQ(npz.string("gender"), "male");  // a 0-d '<U4' array
  EXPECT_EQ(npz.array<double>("mocap_framerate").data, std::vector<double>{120.0});
  EXPECT_EQ(npz.array<double>("betas").shape, std::vector<int64_t>{16});
  EXPECT_NEAR(npz.array<double>("betas").data[0], 2.21400991, 1e-8);
}

TEST(Npz, ReadsDeflatedAndStoredMembersAlike) {
  const fs::path root = test::source_dir() / kModels;
  const NpzFile deflated(root / "male" / "model.npz");  // np.savez_compressed
  const NpzFile stored(root / "female" / "model.npz");  // np.savez
  for (const NpzFile* npz : {&deflated, &stored}) {
    const Array<double> v = npz->array<double>("v_template");
    ASSERT_EQ(v.shape.size(), 2u);
    EXPECT_EQ(v.dim(1), 3);
    EXPECT_EQ(npz->array<double>("J_regressor").dim(0), 52);
  }
}

TEST(Npz, DamagedOrWrongFilesNameTheFileAndKey) {
  test::ScratchDir dir("npz");
  test::write_text(dir / "text.npz", "not a zip archive");
  EXPECT_NE(test::error_of([&] { NpzFile{dir / "text.npz"}; }).find("text.npz: cannot open as an .npz"), std::string::npos);
  EXPECT_NE(test::error_of([&] { NpzFile{dir / "absent.npz"}; }).find("absent.npz"), std::string::npos);

  std::vector<float> values(1000);
  for (size_t i = 0; i < values.size(); ++i) values[i] = static_cast<float>(i % 7);
  write_npy(dir / "a.npy", {10, 100}, values.data());
  test::write_npz(dir / "good.npz", {{"a", read_file(dir / "a.npy")}});
  const NpzFile good(dir / "good.npz");
  EXPECT_EQ(good.keys(), std::vector<std::string>{"a"});
  EXPECT_EQ(good.array<float>("a").data, values);
  EXPECT_NE(test::error_of([&] { good.array<float>("b"); }).find("good.npz: no array 'b'"), std::string::npos);
  EXPECT_NE(test::error_of([&] { good.string("a"); }).find("good.npz:a: not a valid .npy file: dtype '<f4' is not a string"),
            std::string::npos);

  // One byte of the deflated data changed: the CRC (or the inflater) catches it.
  std::string bytes = read_file(dir / "good.npz");
  const size_t data_start = bytes.find("a.npy") + 5;
  bytes[data_start + 20] = static_cast<char>(bytes[data_start + 20] ^ 0x5a);
  test::write_text(dir / "damaged.npz", bytes);
  const NpzFile damaged(dir / "damaged.npz");
  EXPECT_NE(test::error_of([&] { damaged.array<float>("a"); }).find("damaged.npz"), std::string::npos);
  // Cut short: the central directory at the end is gone.
  test::write_text(dir / "short.npz", read_file(dir / "good.npz").substr(0, 200));
  EXPECT_NE(test::error_of([&] { NpzFile{dir / "short.npz"}; }).find("short.npz: cannot open as an .npz"), std::string::npos);
}

TEST(Npz, StringsInUnicodeAndBytesForm) {
  test::ScratchDir dir("npz_strings");
  const auto npy = [](const std::string& descr, const std::string& data) {
    std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': (), }";
    dict.append(64 - (10 + dict.size() + 1) % 64, ' ');
    dict += '\n';
    return std::string("\x93NUMPY\x01\x00", 8) + char(dict.size() & 0xff) + char(dict.size() >> 8) + dict + data;
  };
  std::string utf32;
  for (char c : std::string("female")) utf32 += std::string{c, 0, 0, 0};
  test::write_npz(dir / "s.npz", {{"u", npy("<U6", utf32)}, {"s", npy("|S8", std::string("neutral\0", 8))}}, false);
  const NpzFile npz(dir / "s.npz");
  EXPECT_EQ(npz.string("u"), "female");
  EXPECT_EQ(npz.string("s"), "neutral");
}

}  // namespace
}  // namespace ms
