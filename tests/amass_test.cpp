// AMASS -> HumanML3D and BABEL features (src/data/amass.h): each step against
// HumanML3D's own code run on the real AMASS sample with the fixture body model
// (scripts/make_amass_fixture.py, tests/fixtures/amass), the conversions end to end,
// and bad input.
#include "src/data/amass.h"

#include <fstream>

#include "src/data/babel.h"
#include "src/data/humanml3d.h"
#include "src/motion/features.h"
#include "src/util/error.h"
#include "tests/expect_error.h"
#include "src/util/npy.h"
#include "tests/humanml3d_fixture.h"
#include "tests/npz_writer.h"

namespace ms::data {
namespace {

namespace fs = std::filesystem;

fs::path fixtures() { return test::source_dir() / "tests" / "fixtures" / "amass"; }
constexpr const char* kAmassSample = "amass/support_data/github_data/amass_sample.npz";

fs::path sample() { return test::sample_data_dir() / kAmassSample; }

// The reference row of scripts/make_amass_fixture.py (no dataset trim applies).
const IndexRow kRow{"./pose_data/FIXTURE/amass_sample_poses.npy", 10, 80, "fixture.npy"};

template <typename Matrix>
double max_difference(const Matrix& ours, const Array<double>& reference) {
  EXPECT_EQ(static_cast<int64_t>(ours.size()), static_cast<int64_t>(reference.data.size()));
  double worst = 0;
  for (Eigen::Index i = 0; i < ours.size() && i < static_cast<Eigen::Index>(reference.data.size()); ++i)
    worst = std::max(worst, std::abs(static_cast<double>(ours.data()[i]) - reference.data[static_cast<size_t>(i)]));
  return worst;
}

JointFrames pose_data() {
  BodyModels models(fixtures() / "smplh");
  return amass_joints(read_amass_sequence(sample()), models, 20.0, GenderRule::humanml3d);
}

TEST(Amass, CropFlipAndMirrorMatchHumanML3D) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  const JointFrames joints = humanml3d_crop(pose_data(), kRow);
  EXPECT_EQ(joints.rows(), 70);
  EXPECT_LT(max_difference(joints, read_npy<double>(fixtures() / "reference_joints.npy")), 1e-7);
  EXPECT_LT(max_difference(mirror_left_right(joints), read_npy<double>(fixtures() / "reference_joints_M.npy")), 1e-7);
}

TEST(Amass, FeaturesMatchHumanML3DsMotionRepresentation) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  const JointFrames joints = humanml3d_crop(pose_data(), kRow);
  const motion::JointMatrix body = joints.leftCols(motion::kJoints * 3).cast<float>();
  const motion::FeatureMatrix features = motion::joints_to_features(body).features;
  const double vecs = max_difference(features, read_npy<double>(fixtures() / "reference_new_joint_vecs.npy"));
  const double recovered =
      max_difference(motion::recover_joints(features), read_npy<double>(fixtures() / "reference_new_joints.npy"));
  std::cout << "[ amass ] max |ours - HumanML3D|: new_joint_vecs " << vecs << ", new_joints " << recovered << "\n";
  // HumanML3D computes these in float32, as we do: differences are float32 rounding.
  EXPECT_LT(vecs, 1e-4);
  EXPECT_LT(recovered, 1e-4);
}

TEST(Amass, DatasetTrimsSlicesAndFrameSteps) {
  JointFrames frames(100, 3);
  for (int t = 0; t < 100; ++t) frames.row(t) << t, 1.0, 2.0;
  // Eyes_Japan_Dataset drops its first 3 s (60 frames at 20 fps) before the crop.
  const JointFrames eyes = humanml3d_crop(frames, {"./pose_data/Eyes_Japan_Dataset/a/b_poses.npy", 0, 10, "x.npy"});
  ASSERT_EQ(eyes.rows(), 10);
  EXPECT_EQ(eyes(0, 0), -60.0);  // x negated
  EXPECT_EQ(eyes(0, 1), 1.0);
  EXPECT_EQ(humanml3d_crop(frames, {"./pose_data/Transitions_mocap/a_poses.npy", 0, 5, "x.npy"})(0, 0), -10.0);
  // Python slices: a negative end counts from the end; past the end is clamped.
  EXPECT_EQ(humanml3d_crop(frames, {"./pose_data/KIT/1/a_poses.npy", 95, -1, "x.npy"}).rows(), 4);
  EXPECT_EQ(humanml3d_crop(frames, {"./pose_data/KIT/1/a_poses.npy", 90, 500, "x.npy"}).rows(), 10);
  EXPECT_EQ(humanml3d_crop(frames, {"./pose_data/KIT/1/a_poses.npy", 50, 40, "x.npy"}).rows(), 0);
  // humanact12 rows are taken whole and unflipped.
  EXPECT_EQ(humanml3d_crop(frames, {"./pose_data/humanact12/humanact12/P1.npy", 0, -1, "y.npy"}), frames);
  EXPECT_EQ(resample_step(120, 20, "f"), 6);
  EXPECT_EQ(resample_step(59.94, 20, "f"), 2);  // HumanML3D's int(): 30 fps, not 20
  EXPECT_NE(test::error_of([] { resample_step(15, 20, "seq.npz"); }).find("seq.npz: recorded at 15"), std::string::npos);
  EXPECT_EQ(amass_relative_path(kRow), fs::path("FIXTURE/amass_sample_poses.npz"));
}

TEST(Amass, GenderRules) {
  AmassSequence s;
  s.gender = "male";
  EXPECT_EQ(body_model_gender(s, GenderRule::humanml3d), "male");
  s.gender_is_bytes = true;  // HumanML3D compares with a str: bytes never equal it
  EXPECT_EQ(body_model_gender(s, GenderRule::humanml3d), "female");
  EXPECT_EQ(body_model_gender(s, GenderRule::sequence), "male");
  s.gender = "neutral";
  EXPECT_EQ(body_model_gender(s, GenderRule::humanml3d), "female");
  EXPECT_EQ(body_model_gender(s, GenderRule::sequence), "neutral");
}

TEST(Amass, IndexFileErrorsNameTheLine) {
  test::ScratchDir dir("amass_index");
  test::write_text(dir / "a.csv", "source_path,start_frame,end_frame,new_name\n./pose_data/KIT/1/a_poses.npy,0,x,000000.npy\n");
  EXPECT_NE(test::error_of([&] { read_humanml3d_index(dir / "a.csv"); }).find("a.csv:2: start_frame and end_frame must be integers"),
            std::string::npos);
  test::write_text(dir / "b.csv", "path,start,end,name\n");
  EXPECT_NE(test::error_of([&] { read_humanml3d_index(dir / "b.csv"); }).find("b.csv:1: expected the header"), std::string::npos);
  // The real index: 14,616 rows, the first one KIT's kick.
  MS_SAMPLE_DATA_OR_SKIP("humanml3d/index.csv");
  const auto rows = read_humanml3d_index(test::sample_data_dir() / "humanml3d/index.csv");
  ASSERT_EQ(rows.size(), 14616u);
  EXPECT_EQ(rows[0].source_path, "./pose_data/KIT/3/kick_high_left02_poses.npy");
  EXPECT_EQ(rows[0].end_frame, 117);
  EXPECT_TRUE(is_humanact12(rows[1]));
}

TEST(Amass, BadSequencesNameTheFileAndKey) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  test::ScratchDir dir("amass_bad");
  auto members = test::npz_members(sample());
  members.erase("trans");
  test::write_npz(dir / "no_trans.npz", members, false);
  EXPECT_NE(test::error_of([&] { read_amass_sequence(dir / "no_trans.npz"); }).find("no_trans.npz: not an AMASS sequence: no 'trans'"),
            std::string::npos);
  Array<double> poses = read_npy<double>([&] {
    test::write_text(dir / "p.npy", test::npz_members(sample()).at("poses"));
    return dir / "p.npy";
  }());
  poses.data[1000] = std::nan("");
  std::vector<float> as_float(poses.data.begin(), poses.data.end());
  write_npy(dir / "p2.npy", poses.shape, as_float.data());
  members = test::npz_members(sample());
  members["poses"] = read_file(dir / "p2.npy");
  test::write_npz(dir / "nan.npz", members, true);
  EXPECT_NE(test::error_of([&] { read_amass_sequence(dir / "nan.npz"); }).find("nan.npz:poses: has non-finite values"),
            std::string::npos);
}

// An AMASS folder holding the sample as FIXTURE/amass_sample_poses.npz.
fs::path make_amass_root(const test::ScratchDir& dir) {
  fs::create_directories(dir / "amass" / "FIXTURE");
  fs::copy_file(sample(), dir / "amass" / "FIXTURE" / "amass_sample_poses.npz");
  return dir / "amass";
}

// `source` reading that folder with the fixture models, writing to `out`.
void set_source(ConversionSource& source, const test::ScratchDir& dir, const fs::path& out) {
  source.amass = make_amass_root(dir);
  source.body_models = fixtures() / "smplh";
  source.out = out;
}

TEST(Amass, FromAmassWithTheIndexWritesHumanML3DAndContinuesWhereItStopped) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample, "humanml3d_ericguoict/HumanML3D/texts/000000.txt");
  test::ScratchDir dir("amass_convert");
  AmassConversion c;
  set_source(c.source, dir, dir / "HumanML3D");
  c.index = dir / "index.csv";
  c.mirror = true;
  c.source.on_bad_clip = BadClipPolicy::skip;
  test::write_text(c.index, "source_path,start_frame,end_frame,new_name\n"
                            "./pose_data/FIXTURE/amass_sample_poses.npy,10,80,000000.npy\n"
                            "./pose_data/humanact12/humanact12/P11G01R02F1812T1847A0402.npy,0,-1,000001.npy\n"
                            "./pose_data/FIXTURE/absent_poses.npy,0,50,000002.npy\n");
  std::vector<int64_t> seen;
  const ConversionCounts counts = convert_amass(c, [&](const ConversionProgress& p) { seen.push_back(p.done); });
  EXPECT_EQ(counts.written, 1);
  EXPECT_EQ(counts.frames, 2 * 69);  // the clip and its mirror
  EXPECT_EQ(counts.skipped_absent, 1);
  ASSERT_EQ(counts.skipped_bad, 1);
  EXPECT_NE(counts.problems[0].find("FIXTURE/absent_poses.npz: no such file"), std::string::npos) << counts.problems[0];
  EXPECT_EQ(seen, (std::vector<int64_t>{0, 1, 2}));
  const Array<float> vecs = read_npy<float>(c.source.out / "new_joint_vecs" / "000000.npy");
  EXPECT_EQ(vecs.shape, (std::vector<int64_t>{69, 263}));
  EXPECT_LT(max_difference(Eigen::Map<const Eigen::VectorXf>(vecs.data.data(), vecs.data.size()),
                           read_npy<double>(fixtures() / "reference_new_joint_vecs.npy")),
            1e-4);
  EXPECT_EQ(read_npy<float>(c.source.out / "joints" / "000000.npy").shape, (std::vector<int64_t>{70, 52, 3}));
  EXPECT_EQ(read_npy<float>(c.source.out / "new_joints" / "M000000.npy").shape, (std::vector<int64_t>{69, 22, 3}));
  // Mean.npy is the mean over both clips, not over one (the mirror differs from it).
  const Array<float> mean = read_npy<float>(c.source.out / "Mean.npy");
  const Array<float> mirrored = read_npy<float>(c.source.out / "new_joint_vecs" / "M000000.npy");
  double worst_both = 0, largest_one = 0;
  for (size_t d = 0; d < 263; ++d) {
    double one = 0, both = 0;
    for (size_t t = 0; t < 69; ++t) {
      one += vecs.data[t * 263 + d];
      both += vecs.data[t * 263 + d] + mirrored.data[t * 263 + d];
    }
    worst_both = std::max(worst_both, std::abs(mean.data[d] - both / 138.0));
    largest_one = std::max(largest_one, std::abs(mean.data[d] - one / 69.0));
  }
  EXPECT_LT(worst_both, 1e-6);
  EXPECT_GT(largest_one, 1e-3);
  EXPECT_EQ(read_npy<float>(c.source.out / "Std.npy").shape, std::vector<int64_t>{263});

  // Started again: nothing redone.
  const ConversionCounts again = convert_amass(c);
  EXPECT_EQ(again.written, 0);
  EXPECT_EQ(again.already_done, 1);
  // With the default policy the absent source stops the run, naming it.
  c.source.on_bad_clip = BadClipPolicy::fail;
  EXPECT_NE(test::error_of([&] { convert_amass(c); }).find("absent_poses.npz: no such file"), std::string::npos);

  // The folder passes data check once captions and splits are beside it.
  const fs::path data = test::sample_data_dir();
  fs::create_directories(c.source.out / "texts");
  for (const char* id : {"000000", "M000000"})
    fs::copy_file(data / "humanml3d_ericguoict/HumanML3D/texts/000000.txt", c.source.out / "texts" / (std::string(id) + ".txt"));
  test::write_text(c.source.out / "train.txt", "000000\nM000000\n");
  test::write_text(c.source.out / "val.txt", "");
  test::write_text(c.source.out / "test.txt", "");
  EXPECT_TRUE(check_humanml3d(c.source.out).empty());
}

TEST(Amass, FromAmassWithoutAnIndexTakesEverySequenceWhole) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  test::ScratchDir dir("amass_whole");
  AmassConversion c;
  set_source(c.source, dir, dir / "out");
  const ConversionCounts counts = convert_amass(c);
  EXPECT_EQ(counts.written, 1);
  EXPECT_EQ(read_npy<float>(c.source.out / "new_joint_vecs" / "FIXTURE_amass_sample_poses.npy").shape,
            (std::vector<int64_t>{100, 263}));  // 101 frames at 20 fps
}

TEST(Amass, BabelFeaturesAtThirtyFpsInTheLayoutDataSequencesReads) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  test::ScratchDir dir("amass_babel");
  BabelConversion c;
  set_source(c.source, dir, dir / "babel");
  EXPECT_EQ(c.source.fps, 30.0);
  c.annotations = {dir / "val.json"};
  test::write_text(dir / "val.json", R"({"7": {"babel_sid": 7, "url": "", "feat_p": "FIXTURE/amass_sample_poses.npz",
    "dur": 5.0, "seq_ann": {"labels": [{"proc_label": "stand", "raw_label": "stand", "act_cat": ["stand"], "seg_id": "a"}]},
    "frame_ann": null}})");
  const ConversionCounts counts = convert_babel(c);
  EXPECT_EQ(counts.written, 1);
  EXPECT_EQ(read_npy<float>(c.source.out / "features" / "7.npy").shape, (std::vector<int64_t>{150, 263}));  // 151 frames
  BabelOptions options;
  options.features_dir = c.source.out / "features";
  const BabelDataset babel = load_babel(dir / "val.json", options);
  ASSERT_EQ(babel.sequences.size(), 1u);
  EXPECT_EQ(babel.sequences[0].segments.at(0).text, "stand");
  EXPECT_EQ(babel.sequences[0].segments.at(0).end_frame, 150);
}

TEST(AmassCli, FromAmassReportsCountsAndBadArgumentsExitNonZero) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  test::ScratchDir dir("amass_cli");
  const fs::path amass = make_amass_root(dir);
  const std::string common = "--amass " + amass.string() + " --body-models " + (fixtures() / "smplh").string();
  const auto result = test::run_cli("data from-amass " + common + " --out " + (dir / "out").string() + " --mirror");
  EXPECT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("wrote 1 clip(s) (200 feature frames)"), std::string::npos) << result.output;
  const auto no_models = test::run_cli("data from-amass --amass " + amass.string() + " --body-models " +
                                       (dir / "none").string() + " --out " + (dir / "o2").string());
  EXPECT_NE(no_models.exit_code, 0);
  EXPECT_NE(no_models.output.find("none/male/model.npz: no SMPL-H body model for gender 'male'"), std::string::npos)
      << no_models.output;
  const auto babel = test::run_cli("data babel " + common + " --out " + (dir / "b").string());
  EXPECT_EQ(babel.exit_code, 2) << babel.output;  // --babel missing
}

}  // namespace
}  // namespace ms::data
