// Motion export: BVH written and read back, the HTML viewer.
#include "src/export/bvh.h"

#include <gtest/gtest.h>

#include <fstream>

#include "src/export/html_viewer.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"
#include "tests/browser_check.h"
#include "tests/expect_error.h"

namespace ms::exporter {
namespace {

constexpr const char* kDatasetJoints = "humanml3d/HumanML3D/new_joints/012314.npy";

motion::JointMatrix dataset_joints() {
  const auto array = read_npy<float>(test::sample_data_dir() / kDatasetJoints);
  return Eigen::Map<const motion::JointMatrix>(array.data.data(), array.shape[0], motion::kJoints * 3);
}

TEST(Bvh, ReadsBackTheJointPositions) {
  MS_SAMPLE_DATA_OR_SKIP(kDatasetJoints);
  test::ScratchDir dir("bvh");
  const motion::JointMatrix joints = dataset_joints();  // HumanML3D's retargeted, fixed-length skeleton
  write_bvh(dir / "m.bvh", joints, 20.0);
  const BvhMotion bvh = read_bvh(dir / "m.bvh");
  EXPECT_NEAR(bvh.frame_time, 0.05, 1e-9);
  ASSERT_EQ(bvh.positions.size(), static_cast<size_t>(joints.rows()));
  double worst = 0;
  for (int j = 0; j < motion::kJoints; ++j) {
    const auto it = std::find(bvh.names.begin(), bvh.names.end(), joint_names()[j]);
    ASSERT_NE(it, bvh.names.end()) << joint_names()[j];
    const size_t node = static_cast<size_t>(it - bvh.names.begin());
    for (Eigen::Index t = 0; t < joints.rows(); ++t) {
      const Eigen::Vector3d expected = joints.block<1, 3>(t, 3 * j).transpose().cast<double>();
      worst = std::max(worst, (bvh.positions[t][node] / 100.0 - expected).norm());
    }
  }
  EXPECT_LT(worst, 1e-3);  // metres
}

TEST(Bvh, NamesTheLineOfAMalformedFile) {
  test::ScratchDir dir("bvh_bad");
  std::ofstream(dir / "bad.bvh") << "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n";
  try {
    read_bvh(dir / "bad.bvh");
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.bvh:4: 'zero' is not a number"), std::string::npos) << e.what();
  }
}

// Inputs the fuzzer found (tests/fuzz/corpus/bvh/regression-*) and their relatives: a
// count far out of range was undefined behaviour, a deep nesting a stack overflow.
TEST(Bvh, OutOfRangeCountsUnknownChannelsAndDeepNestingAreRefused) {
  test::ScratchDir dir("bvh_limits");
  const std::string root = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS ";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {root + "366666666666666666666666666666666666666666666666 Xposition\n", "CHANNELS '3666"},
      {root + "7 Xposition\n", "is not a whole number from 0 to 6"},
      {root + "1 Wposition\n", "unknown channel 'Wposition' in joint Hips"},
      {root + "1 Xposition\n}\nMOTION\nFrames: -1\n", "Frames: '-1' is not a whole number"},
      {root + "1 Xposition\n}\nMOTION\nFrames: 1\nFrame Time: 0.05\nnan\n", "'nan' is not a finite number"},
  };
  for (const auto& [text, expected] : cases) {
    std::ofstream(dir / "bad.bvh") << text;
    const std::string message = test::error_of([&] { read_bvh(dir / "bad.bvh"); });
    EXPECT_NE(message.find(expected), std::string::npos) << message;
  }
  std::string deep = "HIERARCHY\nROOT j\n{\nOFFSET 0 0 0\nCHANNELS 0\n";
  for (int i = 0; i < 300; ++i) deep += "JOINT j\n{\nOFFSET 0 0 0\nCHANNELS 0\n";
  std::ofstream(dir / "deep.bvh") << deep;
  EXPECT_NE(test::error_of([&] { read_bvh(dir / "deep.bvh"); }).find("joints nested deeper than 256"), std::string::npos);
}

TEST(HtmlViewer, EmbedsTheMotionAndCaptionsSafely) {
  MS_SAMPLE_DATA_OR_SKIP(kDatasetJoints);
  test::ScratchDir dir("html");
  const motion::JointMatrix joints = dataset_joints().topRows(10);
  write_html_viewer(dir / "v.html", joints, 20.0, {{"walk </script><b>", 0, 5}, {"jump & turn", 5, 10}}, "a <test>");
  const std::string page = read_file(dir / "v.html");
  EXPECT_EQ(page.find("</script><b>"), std::string::npos);  // escaped inside the JSON
  EXPECT_NE(page.find(R"("caption":"walk <\/script><b>")"), std::string::npos);
  EXPECT_NE(page.find("<title>a &lt;test&gt;</title>"), std::string::npos);
  EXPECT_NE(page.find("\"first\":5"), std::string::npos);
  // Frame 0, joint 0 in millimetres.
  EXPECT_NE(page.find("[[" + std::to_string(std::lround(joints(0, 0) * 1000.0)) + ","), std::string::npos);
  EXPECT_EQ(page.find("http"), std::string::npos);  // no network resources
}


TEST(HtmlViewer, DrawsAndPlaysInABrowserWithoutErrors) {
  MS_SAMPLE_DATA_OR_SKIP(kDatasetJoints);
  // Skipped, naming what is absent, only where no browser could be installed:
  // scripts/setup.sh installs chromium and playwright-core, so CI always runs it.
  if (const std::string why = test::browser_missing(); !why.empty()) GTEST_SKIP() << why;
  test::ScratchDir dir("html_browser");
  const motion::JointMatrix joints = dataset_joints();  // 170 frames, 8.5 s
  write_html_viewer(dir / "v.html", joints, 20.0, {{"tennis serve", 0, 170}}, "viewer");
  const nlohmann::json seen = test::check_page((dir / "v.html").string(),
                                               {"--wait-ms", "800", "--interval-ms", "600", "--count", "canvas",
                                                "--screenshot", (dir / "v.png").string()});
  ASSERT_FALSE(seen.is_null());
  EXPECT_TRUE(seen["console_errors"].empty() && seen["page_errors"].empty()) << seen.dump();
  EXPECT_EQ(seen["counts"]["canvas"], 1);
  EXPECT_GT(seen["drawn_fraction"].get<double>(), 0.005) << seen.dump();     // grid, skeleton, caption on the fill
  EXPECT_GT(seen["changed_fraction"].get<double>(), 0.0005) << seen.dump();  // it plays: the skeleton moved
}

}  // namespace
}  // namespace ms::exporter
