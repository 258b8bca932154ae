#include "src/data/babel.h"

#include "src/util/error.h"
#include "src/util/npy.h"
#include "tests/expect_error.h"
#include "tests/humanml3d_fixture.h"

namespace ms::data {
namespace {

namespace fs = std::filesystem;

constexpr const char* kBabelValJson = "priormdm_babel_teach/data_loaders/babel-teach/val.json";

fs::path babel_val_json() { return test::sample_data_dir() / kBabelValJson; }

void write_features(const fs::path& path, int64_t frames, int64_t width = 263) {
  std::vector<float> values(static_cast<size_t>(frames * width));
  for (size_t i = 0; i < values.size(); ++i) values[i] = static_cast<float>(i % 97) * 0.01f;
  write_npy(path, {frames, width}, values.data());
}

std::vector<std::tuple<std::string, int, int>> as_tuples(const std::vector<TextSegment>& segments) {
  std::vector<std::tuple<std::string, int, int>> out;
  for (const auto& s : segments) out.emplace_back(s.text, s.start_frame, s.end_frame);
  return out;
}

TEST(Babel, LaterStartedLabelOwnsOverlapsAndEqualNeighboursMerge) {
  const std::vector<BabelLabel> labels = {
      {"walk", 0.0, 10.0}, {"wave", 3.0, 5.0}, {"sit", 9.5, 12.0}, {"jump", 20.0, 21.0}, {"wave", 5.0, 6.0}};
  // 300 frames at 30 fps: sit is clamped to the end, jump lies beyond it.
  EXPECT_EQ(as_tuples(segments_from_frame_labels(labels, 300, 30.0)),
            (std::vector<std::tuple<std::string, int, int>>{
                {"walk", 0, 90}, {"wave", 90, 180}, {"walk", 180, 285}, {"sit", 285, 300}}));
  // Same start: the later label in the JSON wins; uncovered frames are a gap.
  EXPECT_EQ(as_tuples(segments_from_frame_labels({{"a", 0.0, 1.0}, {"b", 0.0, 0.5}, {"c", 2.0, 3.0}}, 100, 30.0)),
            (std::vector<std::tuple<std::string, int, int>>{{"b", 0, 15}, {"a", 15, 30}, {"c", 60, 90}}));
}

TEST(Babel, RealValAnnotationsJoinWithFeatureFiles) {
  MS_SAMPLE_DATA_OR_SKIP(kBabelValJson);
  test::ScratchDir dir("babel_val");
  write_features(dir / "8778.npy", 750);    // dur 25.0 s at 30 fps
  write_features(dir / "11364.npy", 162);   // dur 5.4 s
  write_features(dir / "000536.npy", 274);  // frame_ann null, zero-padded name
  BabelOptions options;
  options.features_dir = dir.path();
  const BabelDataset babel = load_babel(babel_val_json(), options);

  ASSERT_EQ(babel.sequences.size(), 3u);
  EXPECT_EQ(babel.missing_features.size(), 2191u - 3u);
  EXPECT_TRUE(babel.skipped.empty());
  EXPECT_TRUE(babel.unlabelled.empty());

  const BabelSequence& dance = babel.sequences[0];
  EXPECT_EQ(dance.sid, 536);
  EXPECT_FALSE(dance.frame_labelled);
  EXPECT_EQ(as_tuples(dance.segments), (std::vector<std::tuple<std::string, int, int>>{{"dance", 0, 274}}));

  const BabelSequence& volley = babel.sequences[1];
  EXPECT_EQ(volley.sid, 8778);
  EXPECT_TRUE(volley.frame_labelled);
  EXPECT_DOUBLE_EQ(volley.duration_s, 25.0);
  EXPECT_EQ(volley.features.rows(), 750);
  // Expected values computed from val.json with the documented rule (python, numpy).
  EXPECT_EQ(as_tuples(volley.segments),
            (std::vector<std::tuple<std::string, int, int>>{
                {"tpose", 0, 76}, {"transition", 76, 116}, {"spread legs", 116, 175},
                {"transition", 175, 178}, {"stand with legs spread", 178, 200}, {"prepare serve", 200, 282},
                {"transition", 282, 293}, {"stand with legs spread", 293, 320}, {"serve volley ball", 320, 404},
                {"transition", 404, 421}, {"back up", 421, 426}, {"stand with legs spread", 426, 456},
                {"back up", 456, 461}, {"stand with legs spread", 461, 473}, {"transition", 473, 510},
                {"prepare serve", 510, 592}, {"transition", 592, 619}, {"serve volley ball", 619, 711},
                {"transition", 711, 750}}));

  const BabelSequence& lifting = babel.sequences[2];
  EXPECT_EQ(lifting.sid, 11364);
  EXPECT_EQ(lifting.feat_p, "BMLrub/BioMotionLab_NTroje/rub018/0017_lifting_light1_poses.npz");
  EXPECT_EQ(as_tuples(lifting.segments),
            (std::vector<std::tuple<std::string, int, int>>{{"walk forward", 0, 21}, {"transition", 21, 37},
                                                            {"lift", 37, 85}, {"transition", 85, 121},
                                                            {"walk back", 121, 162}}));
}

TEST(Babel, DroppingTransitionsLeavesGapsOrGivesFramesToEnclosingLabels) {
  MS_SAMPLE_DATA_OR_SKIP(kBabelValJson);
  test::ScratchDir dir("babel_notrans");
  write_features(dir / "8778.npy", 750);
  BabelOptions options;
  options.features_dir = dir.path();
  options.keep_transitions = false;
  const BabelDataset babel = load_babel(babel_val_json(), options);
  ASSERT_EQ(babel.sequences.size(), 1u);
  const auto& segments = babel.sequences[0].segments;
  ASSERT_EQ(segments.size(), 12u);
  EXPECT_EQ(as_tuples({segments[1]}), (std::vector<std::tuple<std::string, int, int>>{{"spread legs", 116, 175}}));
  EXPECT_EQ(as_tuples({segments[9]}),
            (std::vector<std::tuple<std::string, int, int>>{{"stand with legs spread", 461, 510}}));
}

TEST(Babel, BadFeatureFilesFollowThePolicy) {
  MS_SAMPLE_DATA_OR_SKIP(kBabelValJson);
  test::ScratchDir dir("babel_bad");
  write_features(dir / "11364.npy", 162, 251);
  BabelOptions options;
  options.features_dir = dir.path();
  try {
    load_babel(babel_val_json(), options);
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "11364.npy").string() + ": expected shape (T, 263), found (162, 251)");
  }
  options.on_bad_features = BadClipPolicy::skip;
  const BabelDataset babel = load_babel(babel_val_json(), options);
  EXPECT_TRUE(babel.sequences.empty());
  ASSERT_EQ(babel.skipped.size(), 1u);
  EXPECT_EQ(babel.skipped[0].id, "11364");
}

TEST(Babel, MalformedJsonNamesFileAndKey) {
  test::ScratchDir dir("babel_json");
  BabelOptions options;
  options.features_dir = dir.path();
  test::write_text(dir / "broken.json", "{\"1\": {\"babel_sid\": 1,\n");
  try {
    load_babel(dir / "broken.json", options);
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind((dir / "broken.json").string() + ": invalid JSON: ", 0), 0u) << message;
    EXPECT_NE(message.find("line 2"), std::string::npos) << message;
  }
  test::write_text(dir / "entry.json",
                   R"({"5": {"babel_sid": 5, "feat_p": "x.npz", "dur": 1.0, "seq_ann": null,
                     "frame_ann": {"labels": [{"proc_label": "walk", "start_t": 0}]}}})");
  try {
    load_babel(dir / "entry.json", options);
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "entry.json").string() + ": sequence '5': frame_ann.labels[0].end_t: missing");
  }
  EXPECT_THROW(load_babel(dir / "nosuch.json", options), DataError);
  // A number too large for a double is nlohmann's out_of_range, not a parse_error: it
  // escaped as a crash until the fuzzer found it (tests/fuzz/corpus/babel_json/regression-*).
  test::write_text(dir / "huge.json", R"({"1": {"babel_sid": 1, "dur": 8808898888898889888888888888988888888E88968}})");
  const std::string huge = test::error_of([&] { load_babel(dir / "huge.json", options); });
  EXPECT_EQ(huge.rfind((dir / "huge.json").string() + ": invalid JSON: ", 0), 0u) << huge;
}

}  // namespace
}  // namespace ms::data
