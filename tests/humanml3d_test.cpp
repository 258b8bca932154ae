#include "src/data/humanml3d.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "src/util/error.h"
#include "src/util/npy.h"
#include "tests/humanml3d_fixture.h"

namespace ms::data {
namespace {

std::vector<std::string> problem_lines(const DataProblems& problems, const std::filesystem::path& root) {
  std::vector<std::string> lines;
  for (const auto& p : problems) {
    std::string line = p.to_string();
    const std::string prefix = root.string() + "/";
    if (line.rfind(prefix, 0) == 0) line = line.substr(prefix.size());
    lines.push_back(line);
  }
  std::sort(lines.begin(), lines.end());
  return lines;
}

void write_features(const std::filesystem::path& path, int64_t frames, int64_t width, float fill = 0.5f) {
  std::vector<float> values(static_cast<size_t>(frames * width), fill);
  write_npy(path, {frames, width}, values.data());
}

TEST(HumanML3D, LoadsRealClipsWithCaptionsTokensAndStatistics) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_load");
  test::write_real_sample_folder(dir.path());
  const MotionDataset dataset = load_humanml3d(dir.path());

  ASSERT_EQ(dataset.clips.size(), 2u);
  // Split order train, val, test: 012314 first.
  const Clip& tennis = dataset.clips[0];
  const Clip& kick = dataset.clips[1];
  EXPECT_EQ(tennis.id, "012314");
  EXPECT_EQ(kick.id, "000000");
  EXPECT_EQ(tennis.features.rows(), 170);
  EXPECT_EQ(kick.features.rows(), 116);
  // Values read with numpy: float32 exactly, float64 cast to float.
  EXPECT_EQ(tennis.features(0, 3), 0.8369993f);
  EXPECT_EQ(tennis.features(20, 4), 0.06273859f);
  EXPECT_EQ(kick.features(5, 100), static_cast<float>(0.1519211381673813));

  ASSERT_EQ(kick.captions.size(), 4u);
  EXPECT_EQ(kick.captions[0].text, "a man kicks something or someone with his left leg.");
  EXPECT_EQ(kick.captions[3].text, "he is flying kick with his left leg");
  EXPECT_EQ(kick.captions[0].tokens.size(), 10u);
  EXPECT_EQ(kick.captions[1].tokens.size(), 15u);
  EXPECT_EQ(kick.captions[1].tokens[1], "stand/VERB");
  EXPECT_EQ(kick.captions[3].tokens.back(), "leg/NOUN");
  EXPECT_TRUE(kick.captions[2].whole_clip());

  ASSERT_EQ(tennis.captions.size(), 6u);  // 3 real + 3 sub-clip lines
  EXPECT_EQ(tennis.captions[1].text, "walking sideways and almost falling.");
  EXPECT_EQ(tennis.captions[0].tokens.size(), 18u);
  EXPECT_EQ(tennis.captions[2].tokens[2], "lunge/VERB");
  EXPECT_DOUBLE_EQ(tennis.captions[3].start_s, 1.03);
  EXPECT_DOUBLE_EQ(tennis.captions[3].end_s, 4.5);
  EXPECT_FALSE(tennis.captions[3].whole_clip());

  EXPECT_EQ(dataset.caption_count(), 10u);
  EXPECT_EQ(dataset.frame_count(), 286u);
  EXPECT_EQ(dataset.splits.at("train"), std::vector<std::string>{"012314"});
  EXPECT_TRUE(dataset.splits.at("val").empty());
  EXPECT_EQ(dataset.splits.at("test"), std::vector<std::string>{"000000"});
  EXPECT_EQ(dataset.statistics.mean(3), 0.9385506f);
  EXPECT_EQ(dataset.statistics.std(3), 0.15376593f);
  EXPECT_TRUE(dataset.skipped.empty());
}

TEST(HumanML3D, TrainingItemsCropSubClipsAndFilterLengthsLikeTheOfficialLoader) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_items");
  test::write_real_sample_folder(dir.path());
  const MotionDataset dataset = load_humanml3d(dir.path());
  const DataOptions options;

  const auto train = training_items(dataset, "train", options);
  ASSERT_EQ(train.size(), 3u);  // whole clip, [20, 90), [100, 170); [40, 70) is too short
  EXPECT_EQ(train[0].start_frame, 0);
  EXPECT_EQ(train[0].end_frame, 170);
  ASSERT_EQ(train[0].captions.size(), 3u);
  EXPECT_EQ(train[0].captions[1].text, "walking sideways and almost falling.");
  EXPECT_EQ(train[1].start_frame, 20);  // int(1.03 * 20) = int(20.6)
  EXPECT_EQ(train[1].end_frame, 90);
  ASSERT_EQ(train[1].captions.size(), 1u);
  EXPECT_EQ(train[1].captions[0].text, "the person serves the ball.");
  EXPECT_EQ(train[2].start_frame, 100);
  EXPECT_EQ(train[2].end_frame, 170);  // int(9.9 * 20) = 198 clamped to the clip
  EXPECT_EQ(train[2].length(), 70);

  const auto crop = item_features(dataset, train[1]);
  ASSERT_EQ(crop.rows(), 70);
  EXPECT_EQ(crop(0, 4), dataset.clips[0].features(20, 4));

  const auto test_items = training_items(dataset, "test", options);
  ASSERT_EQ(test_items.size(), 1u);
  EXPECT_EQ(test_items[0].clip_index, 1u);
  EXPECT_EQ(test_items[0].length(), 116);
  EXPECT_EQ(test_items[0].captions.size(), 4u);

  // Inclusive bounds: a 116-frame clip passes with min_frames = 116, not with 117.
  DataOptions tight;
  tight.min_frames = 116;
  tight.max_frames = 150;
  tight.max_source_frames = 160;
  EXPECT_EQ(training_items(dataset, "test", tight).size(), 1u);
  tight.min_frames = 117;
  tight.max_frames = 117;
  tight.max_source_frames = 117;
  EXPECT_TRUE(training_items(dataset, "test", tight).empty());
  // A clip longer than max_source_frames gives no items at all, crops included.
  tight.min_frames = 40;
  tight.max_frames = 100;
  tight.max_source_frames = 169;
  EXPECT_TRUE(training_items(dataset, "train", tight).empty());

  EXPECT_THROW(training_items(dataset, "nosuch", options), UsageError);
}

TEST(HumanML3D, ItemWindowClampsTheOffset) {
  TrainingItem item{0, 10, 209, {}};  // 199 frames
  EXPECT_EQ(item_window(item, 196, 0).start_frame, 10);
  EXPECT_EQ(item_window(item, 196, 2).end_frame, 208);
  EXPECT_EQ(item_window(item, 196, 50).start_frame, 13);  // slack is 3
  EXPECT_EQ(item_window(item, 196, 50).length(), 196);
  EXPECT_EQ(item_window(item, 500, 7).length(), 199);
}

TEST(HumanML3D, ParseCaptionLineReportsTheProblemWithItsLine) {
  DataProblems problems;
  auto ok = parse_caption_line("a man walks.#a/DET man/NOUN walk/VERB#nan#0.0\r", "t.txt", 1, problems);
  ASSERT_TRUE(ok);
  EXPECT_TRUE(ok->whole_clip());  // nan reads as 0, as in the official loader
  EXPECT_EQ(ok->tokens, (std::vector<std::string>{"a/DET", "man/NOUN", "walk/VERB"}));
  EXPECT_TRUE(problems.empty());

  EXPECT_FALSE(parse_caption_line("a man walks#a/DET#0.0", "t.txt", 7, problems));
  EXPECT_FALSE(parse_caption_line("a man#a/DET man#0.0#0.0", "t.txt", 8, problems));
  EXPECT_FALSE(parse_caption_line("a man#a/DET#zero#0.0", "t.txt", 9, problems));
  EXPECT_FALSE(parse_caption_line("a man#a/DET#3.0#1.0", "t.txt", 10, problems));
  EXPECT_FALSE(parse_caption_line("a man#a/DET#-1#1.0", "t.txt", 11, problems));
  EXPECT_FALSE(parse_caption_line(" #a/DET#0#0", "t.txt", 12, problems));
  ASSERT_EQ(problems.size(), 6u);
  EXPECT_EQ(problems[0].to_string(),
            "t.txt:7: expected 4 '#'-separated fields (text#tokens#start#end), found 3");
  EXPECT_EQ(problems[1].to_string(), "t.txt:8: token 'man' is not word/POS");
  EXPECT_EQ(problems[2].to_string(), "t.txt:9: start time 'zero' is not a number");
  EXPECT_EQ(problems[3].to_string(), "t.txt:10: end time 1.0 is not after start time 3.0");
  EXPECT_EQ(problems[4].to_string(), "t.txt:11: start time -1 must be finite and >= 0");
  EXPECT_EQ(problems[5].to_string(), "t.txt:12: empty caption text");
}

// A folder with one of every kind of problem, each in its own clip.
void write_broken_folder(const std::filesystem::path& root) {
  test::write_real_sample_folder(root);
  // 000000.txt line 3 loses its fields.
  std::string kick = test::read_text(root / "texts/000000.txt");
  const size_t line3 = kick.find('\n', kick.find('\n') + 1) + 1;
  kick.replace(line3, kick.find('\n', line3) - line3, "a man kicks with something");
  test::write_text(root / "texts/000000.txt", kick);
  write_features(root / "new_joint_vecs/100001.npy", 50, 251);  // wrong width
  test::write_text(root / "texts/100001.txt", "a man.#a/DET man/NOUN#0.0#0.0\n");
  std::vector<float> nan_values(60 * 263, 0.1f);
  nan_values[7 * 263 + 100] = std::numeric_limits<float>::quiet_NaN();
  write_npy(root / "new_joint_vecs/100002.npy", {60, 263}, nan_values.data());
  test::write_text(root / "texts/100002.txt", "a man.#a/DET man/NOUN#0.0#0.0\n");
  write_features(root / "new_joint_vecs/100003.npy", 1, 263);  // too short
  test::write_text(root / "texts/100003.txt", "a man.#a/DET man/NOUN#0.0#0.0\n");
  test::write_text(root / "new_joint_vecs/100004.npy", "this is not an npy file");
  test::write_text(root / "texts/100004.txt", "a man.#a/DET man/NOUN#0.0#0.0\n");
  write_features(root / "new_joint_vecs/100005.npy", 50, 263);
  test::write_text(root / "texts/100005.txt", "\n");  // no captions
  // 999999 has no files at all; ../x is not an id.
  test::write_text(root / "train.txt", "012314\n999999\n100001\n100002\n../x\n");
  test::write_text(root / "val.txt", "100003\n100004\n100005\n");
  std::vector<float> short_mean(100, 0.0f);
  write_npy(root / "Mean.npy", {100}, short_mean.data());
}

TEST(HumanML3D, CheckReportsEveryKindOfProblemWithFileAndLine) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_check");
  write_broken_folder(dir.path());
  const auto lines = problem_lines(check_humanml3d(dir.path()), dir.path());
  const std::vector<std::string> expected = {
      "Mean.npy: expected shape (263,), found (100,)",
      "new_joint_vecs/100001.npy: expected shape (T, 263), found (50, 251)",
      "new_joint_vecs/100002.npy: NaN or Inf value at frame 7, dimension 100",
      "new_joint_vecs/100003.npy: too short: 1 frame(s), need at least 2",
      "new_joint_vecs/100004.npy: not a valid .npy file: missing magic",
      "new_joint_vecs/999999.npy: missing (id listed in train.txt:2)",
      "texts/000000.txt:3: expected 4 '#'-separated fields (text#tokens#start#end), found 1",
      "texts/100005.txt: no captions",
      "texts/999999.txt: missing (id listed in train.txt:2)",
      "train.txt:5: invalid clip id '../x' (letters, digits, '_', '-')",
  };
  EXPECT_EQ(lines, expected);
}

TEST(HumanML3D, CleanFolderHasNoProblemsAndMissingSplitFileIsOne) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_clean");
  test::write_real_sample_folder(dir.path());
  EXPECT_TRUE(check_humanml3d(dir.path()).empty());
  std::filesystem::remove(dir / "val.txt");
  EXPECT_EQ(problem_lines(check_humanml3d(dir.path()), dir.path()), std::vector<std::string>{"val.txt: missing file"});
  EXPECT_EQ(problem_lines(check_humanml3d(dir / "nosuch"), dir.path()), std::vector<std::string>{"nosuch: not a directory"});
}

TEST(HumanML3D, FailPolicyThrowsNamingTheFirstBadFile) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_fail");
  test::write_real_sample_folder(dir.path());
  write_features(dir / "new_joint_vecs/100001.npy", 50, 251);
  test::write_text(dir / "texts/100001.txt", "a man.#a/DET man/NOUN#0.0#0.0\n");
  test::write_text(dir / "train.txt", "012314\n100001\n");
  try {
    load_humanml3d(dir.path());
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "new_joint_vecs/100001.npy").string() +
                                         ": expected shape (T, 263), found (50, 251)");
  }
}

TEST(HumanML3D, SkipPolicyLeavesBadClipsOutAndCountsThem) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_skip");
  write_broken_folder(dir.path());
  std::filesystem::copy_file(test::sample_data_dir() / "humanml3d/HumanML3D/Mean.npy", dir / "Mean.npy",
                             std::filesystem::copy_options::overwrite_existing);
  test::write_text(dir / "train.txt", "012314\n999999\n100001\n100002\n");
  DataOptions options;
  options.on_bad_clip = BadClipPolicy::skip;
  const MotionDataset dataset = load_humanml3d(dir.path(), options);
  ASSERT_EQ(dataset.clips.size(), 1u);
  EXPECT_EQ(dataset.clips[0].id, "012314");
  // 999999, 100001, 100002 (train); 100003..5 (val); 000000 (test, malformed line).
  ASSERT_EQ(dataset.skipped.size(), 7u);
  EXPECT_EQ(dataset.skipped[0].id, "999999");
  EXPECT_NE(dataset.skipped[0].reason.find("999999.npy: missing (id listed in train.txt:2)"), std::string::npos);
  EXPECT_EQ(dataset.skipped[6].id, "000000");
  EXPECT_NE(dataset.skipped[6].reason.find("000000.txt:3:"), std::string::npos);
  EXPECT_EQ(dataset.splits.at("train"), std::vector<std::string>{"012314"});
  EXPECT_TRUE(dataset.splits.at("val").empty());
  EXPECT_TRUE(dataset.splits.at("test").empty());
}

TEST(HumanML3D, FolderLevelProblemsAreErrorsEvenWhenSkipping) {
  MS_SAMPLE_DATA_OR_SKIP(test::kRealSampleFolderFiles);
  test::ScratchDir dir("h3d_folder");
  test::write_real_sample_folder(dir.path());
  std::vector<float> std_values(263, 1.0f);
  std_values[10] = 0.0f;
  write_npy(dir / "Std.npy", {263}, std_values.data());
  DataOptions options;
  options.on_bad_clip = BadClipPolicy::skip;
  try {
    load_humanml3d(dir.path(), options);
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "Std.npy").string() + ": dimension 10 is 0.000000, must be finite and > 0");
  }
  EXPECT_THROW(load_humanml3d(dir / "nosuch"), DataError);
}

TEST(HumanML3D, OptionsAreValidated) {
  test::ScratchDir dir("h3d_options");
  DataOptions options;
  options.max_frames = 10;
  EXPECT_THROW(load_humanml3d(dir.path(), options), UsageError);
  options = DataOptions{};
  options.splits = {"../train"};
  EXPECT_THROW(check_humanml3d(dir.path(), options), UsageError);
  EXPECT_EQ(parse_bad_clip_policy("skip", "k"), BadClipPolicy::skip);
  EXPECT_THROW(parse_bad_clip_policy("ignore", "k"), UsageError);
}

}  // namespace
}  // namespace ms::data
