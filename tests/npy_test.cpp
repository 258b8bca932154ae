#include "src/util/npy.h"

#include <cmath>
#include <cstring>
#include <fstream>

#include "src/util/error.h"
#include "tests/expect_error.h"
#include "tests/test_support.h"

namespace ms {
namespace {

TEST(Npy, ReadsRealFloat64AndFloat32Files) {
  MS_SAMPLE_DATA_OR_SKIP("humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy",
                         "humanml3d/HumanML3D/new_joints/012314.npy", "humanml3d/HumanML3D/Mean.npy");
  auto data = test::sample_data_dir();
  auto f64 = read_npy<float>(data / "humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy");
  EXPECT_EQ(f64.shape, (std::vector<int64_t>{116, 263}));
  auto f32 = read_npy<float>(data / "humanml3d/HumanML3D/new_joints/012314.npy");
  EXPECT_EQ(f32.shape, (std::vector<int64_t>{170, 22, 3}));
  auto mean = read_npy<double>(data / "humanml3d/HumanML3D/Mean.npy");
  ASSERT_EQ(mean.shape, (std::vector<int64_t>{263}));
  // Root height mean of HumanML3D is about 0.95 m: a wrong decode would not be.
  EXPECT_NEAR(mean.data[3], 0.95, 0.1);
}

TEST(Npy, WriteReadRoundTripKeepsShapeAndValues) {
  test::ScratchDir dir("npy");
  std::vector<float> values{1.5f, -2.25f, 3.f, 4.f, 5.f, 6.f};
  write_npy(dir / "a.npy", {2, 3}, values.data());
  auto back = read_npy<float>(dir / "a.npy");
  EXPECT_EQ(back.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(back.data, values);
  std::vector<int64_t> ids{7, -1, 1LL << 40};
  write_npy(dir / "b.npy", {3}, ids.data());
  EXPECT_EQ(read_npy<int64_t>(dir / "b.npy").data, ids);
  EXPECT_EQ(read_npy<int64_t>(dir / "b.npy").shape_string(), "(3,)");
}

std::string header_v(int major, const std::string& dict) {
  std::string h = std::string("\x93NUMPY", 6) + char(major) + '\0';
  if (major == 1) h += std::string{char(dict.size() & 0xff), char(dict.size() >> 8)};
  else h += std::string{char(dict.size() & 0xff), char((dict.size() >> 8) & 0xff), 0, 0};
  return h + dict;
}

TEST(Npy, ReadsVersion2And3AndFortranOrder) {
  test::ScratchDir dir("npy");
  const double values[6] = {1, 4, 2, 5, 3, 6};  // Fortran order of [[1,2,3],[4,5,6]]
  for (int major : {2, 3}) {
    auto path = dir / ("v" + std::to_string(major) + ".npy");
    std::ofstream(path, std::ios::binary)
        << header_v(major, "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }\n")
        << std::string(reinterpret_cast<const char*>(values), sizeof values);
    auto a = read_npy<float>(path);
    EXPECT_EQ(a.data, (std::vector<float>{1, 2, 3, 4, 5, 6}));
  }
}

TEST(Npy, RejectsBadFilesNamingThem) {
  test::ScratchDir dir("npy");
  auto bad_dtype = dir / "int16.npy";
  std::ofstream(bad_dtype, std::ios::binary)
      << header_v(1, "{'descr': '<i2', 'fortran_order': False, 'shape': (2,), }\n") << std::string(4, '\0');
  auto truncated = dir / "short.npy";
  std::ofstream(truncated, std::ios::binary)
      << header_v(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (10,), }\n") << std::string(8, '\0');
  auto garbage = dir / "text.npy";
  std::ofstream(garbage) << "hello";
  for (const auto& path : {bad_dtype, truncated, garbage, dir / "missing.npy"}) {
    try {
      read_npy<float>(path);
      ADD_FAILURE() << "accepted " << path;
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(path.filename().string()), std::string::npos) << e.what();
    }
  }
}

// Inputs the fuzzer found (tests/fuzz/corpus/npy/regression-*): each is a DataError, where
// they were undefined behaviour or a read past the buffer.
TEST(Npy, ValuesThatDoNotFitTheArraysTypeAndShapesLargerThanTheDataAreRefused) {
  const auto bytes_of = [](const std::string& dict, const std::string& payload) {
    return header_v(1, dict + "\n") + payload;
  };
  const double nan = std::nan("");
  const double big = 1e300;
  std::string doubles(16, '\0');
  std::memcpy(doubles.data(), &nan, 8);
  std::memcpy(doubles.data() + 8, &big, 8);
  const std::string file = bytes_of("{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }", doubles);
  EXPECT_NE(test::error_of([&] { parse_npy<int64_t>(file, "a.npy"); }).find("a.npy: not a valid .npy file: element 0"),
            std::string::npos);
  EXPECT_NE(test::error_of([&] { parse_npy<float>(file, "a.npy"); }).find("element 1"), std::string::npos);
  EXPECT_EQ(parse_npy<double>(file, "a.npy").data[1], big);
  // A scalar, and a shape whose element count overflows 64 bits, with no data behind them.
  for (const std::string shape : {"()", "(4294967296, 4294967296, 16)", "(99999999999999999999,)"}) {
    const std::string bad = bytes_of("{'descr': '<f8', 'fortran_order': False, 'shape': " + shape + ", }", "");
    const std::string message = test::error_of([&] { parse_npy<float>(bad, "b.npy"); });
    EXPECT_EQ(message.rfind("b.npy: not a valid .npy file: ", 0), 0u) << shape << ": " << message;
  }
}

}  // namespace
}  // namespace ms
