// `motionstream data check / data pack / bench data` run through the binary.
#include <nlohmann/json.hpp>

#include "src/data/humanml3d.h"
#include "src/data/packed.h"
#include "tests/humanml3d_fixture.h"

namespace ms {
namespace {

TEST(DataCli, CheckPrintsEveryProblemAndExitsOne) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("cli_check");
  test::write_real_sample_folder(dir.path());
  test::write_text(dir / "texts/000000.txt",
                   test::read_text(dir / "texts/000000.txt") + "a kick without tokens\n");
  test::write_text(dir / "train.txt", "012314\n424242\n");
  const auto result = test::run_cli("data check --root " + dir.path().string());
  EXPECT_EQ(result.exit_code, 1) << result.output;
  const std::string root = dir.path().string();
  EXPECT_EQ(result.output, root + "/new_joint_vecs/424242.npy: missing (id listed in train.txt:2)\n" + root +
                               "/texts/424242.txt: missing (id listed in train.txt:2)\n" + root +
                               "/texts/000000.txt:5: expected 4 '#'-separated fields (text#tokens#start#end), "
                               "found 1\n"
                               "data check: 3 problem(s) in " +
                               root + "\n");
}

TEST(DataCli, CheckOfACleanFolderExitsZero) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("cli_clean");
  test::write_real_sample_folder(dir.path());
  const auto result = test::run_cli("data check --root " + dir.path().string());
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_EQ(result.output, "data check: no problems in " + dir.path().string() + "\n");
  EXPECT_EQ(test::run_cli("data check").exit_code, 2);  // --root is required
}

TEST(DataCli, PackWritesALoadableFileAndReportsCounts) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("cli_pack");
  test::write_real_sample_folder(dir / "HumanML3D");
  const auto result =
      test::run_cli("data pack --root " + (dir / "HumanML3D").string() + " --out " + (dir / "h.h5").string());
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("packed 2 clips, 286 frames, 10 captions (0 skipped)"), std::string::npos)
      << result.output;
  EXPECT_EQ(data::first_difference(data::load_dataset(dir / "HumanML3D"), data::load_dataset(dir / "h.h5")), "");

  test::write_text(dir / "HumanML3D/train.txt", "012314\n777777\n");
  const auto failed =
      test::run_cli("data pack --root " + (dir / "HumanML3D").string() + " --out " + (dir / "bad.h5").string());
  EXPECT_EQ(failed.exit_code, 1);
  EXPECT_NE(failed.output.find("777777.npy: missing (id listed in train.txt:2)"), std::string::npos) << failed.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "bad.h5"));
}

TEST(DataCli, BenchReportsBothLoadTimesAsJson) {
  test::ScratchDir dir("cli_bench");
  const auto result = test::run_cli("bench data --clips 25 --captions-per-clip 2 --json " + (dir / "b.json").string());
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("load packed"), std::string::npos) << result.output;
  const auto json = nlohmann::json::parse(test::read_text(dir / "b.json"));
  EXPECT_EQ(json.at("clips"), 25);
  EXPECT_EQ(json.at("captions"), 50);
  EXPECT_GT(json.at("load_folder_s").get<double>(), 0.0);
  EXPECT_GT(json.at("load_packed_s").get<double>(), 0.0);
  EXPECT_NEAR(json.at("folder_over_packed").get<double>(),
              json.at("load_folder_s").get<double>() / json.at("load_packed_s").get<double>(), 1e-9);
  EXPECT_TRUE(json.at("build").contains("libtorch"));  // as every bench command's JSON
  EXPECT_EQ(test::run_cli("bench data --clips 0").exit_code, 2);
}

}  // namespace
}  // namespace ms
