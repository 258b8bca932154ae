#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "src/data/babel.h"
#include "src/data/humanml3d.h"
#include "src/data/statistics.h"
#include "src/motion/features.h"
#include "src/synth/animator.h"
#include "src/synth/captions.h"
#include "src/synth/dataset_writer.h"
#include "src/synth/generator.h"
#include "src/synth/pose_math.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace ms::synth {
namespace {

namespace fsys = std::filesystem;
using motion::JointMatrix;
using Vec3 = Eigen::Vector3d;

constexpr int kHipLeft = 1, kHipRight = 2, kLeftAnkle = 7, kRightAnkle = 8, kLeftToe = 10, kRightToe = 11;

Vec3 at(const JointMatrix& joints, Eigen::Index frame, int joint) {
  return joints.block<1, 3>(frame, 3 * joint).transpose().cast<double>();
}

double lowest_foot(const JointMatrix& joints, Eigen::Index frame) {
  double lowest = 1e9;
  for (int j : {kLeftAnkle, kRightAnkle, kLeftToe, kRightToe}) lowest = std::min(lowest, at(joints, frame, j).y());
  return lowest;
}

// Facing angle (rad about +Y, 0 = +Z, + = turned left) from hips and shoulders, as
// HumanML3D defines facing.
double facing_angle(const JointMatrix& joints, Eigen::Index frame) {
  const Vec3 across = (at(joints, frame, kHipRight) - at(joints, frame, kHipLeft)) +
                      (at(joints, frame, joint::kRightShoulder) - at(joints, frame, joint::kLeftShoulder));
  const Vec3 forward = Vec3::UnitY().cross(across);
  return std::atan2(forward.x(), forward.z());
}

// Heading change from the first to the last frame, unwrapped through every frame.
double heading_change(const JointMatrix& joints) {
  double total = 0.0;
  for (Eigen::Index t = 1; t < joints.rows(); ++t)
    total += std::remainder(facing_angle(joints, t) - facing_angle(joints, t - 1), 2.0 * kPi);
  return total;
}

Vec3 root_travel(const JointMatrix& joints) { return at(joints, joints.rows() - 1, 0) - at(joints, 0, 0); }

double max_over_frames(const JointMatrix& joints, const std::function<double(Eigen::Index)>& value) {
  double best = -1e9;
  for (Eigen::Index t = 0; t < joints.rows(); ++t) best = std::max(best, value(t));
  return best;
}

// Per-frame movement extremes (m/frame): the fastest joint, the fastest pelvis, and
// the largest pelvis acceleration (second difference).
struct Movement {
  double fastest_joint = 0, fastest_root = 0, root_jolt = 0;
};

Movement movement(const JointMatrix& joints) {
  Movement m;
  for (Eigen::Index t = 1; t < joints.rows(); ++t) {
    for (int j = 0; j < motion::kJoints; ++j)
      m.fastest_joint = std::max(m.fastest_joint, (at(joints, t, j) - at(joints, t - 1, j)).norm());
    m.fastest_root = std::max(m.fastest_root, (at(joints, t, 0) - at(joints, t - 1, 0)).norm());
    if (t + 1 < joints.rows())
      m.root_jolt = std::max(m.root_jolt, (at(joints, t + 1, 0) - 2 * at(joints, t, 0) + at(joints, t - 1, 0)).norm());
  }
  return m;
}

// A pop (a bone flipping, the root teleporting, the supporting foot switching badly)
// moves joints tens of centimetres in one frame. Limits: a limb at 12 m/s, the pelvis
// at 6 m/s, the pelvis accelerating at 3 g, or 6 g where feet strike the floor hard
// (take-off, landing, running).
void expect_smooth(const JointMatrix& joints, bool impacts, const std::string& what) {
  constexpr double kG = 9.81 / (motion::kFps * motion::kFps);  // 1 g in m/frame^2
  const Movement m = movement(joints);
  EXPECT_LT(m.fastest_joint, 0.6) << what;
  EXPECT_LT(m.fastest_root, 0.3) << what;
  EXPECT_LT(m.root_jolt, (impacts ? 6 : 3) * kG) << what;
}

// Several random instances of a family, so a signature holds across its parameter
// ranges rather than for one lucky draw.
std::vector<GeneratedClip> instances(Family family, int count = 4) {
  std::vector<GeneratedClip> clips;
  for (int i = 0; i < count; ++i) clips.push_back(generate_clip(family, derive_seed(99, 7, static_cast<uint64_t>(i))));
  return clips;
}

// ---------------------------------------------------------------- captions

TEST(SynthCaptions, TagsLemmasAndPartsOfSpeechLikeHumanML3D) {
  EXPECT_EQ(tag_caption("a man waves his left hand above his head."),
            (std::vector<std::string>{"a/DET", "man/NOUN", "wave/VERB", "his/DET", "left/ADJ", "hand/NOUN",
                                      "above/ADP", "his/DET", "head/NOUN"}));
  EXPECT_EQ(tag_caption("someone turns left."), (std::vector<std::string>{"someone/PRON", "turn/VERB", "left/ADV"}));
  EXPECT_EQ(tag_caption("a person turns to the left.").back(), "left/NOUN");
  EXPECT_EQ(caption_line("a person jumps up."), "a person jumps up.#a/DET person/NOUN jump/VERB up/ADP#0.0#0.0");
  EXPECT_THROW(tag_caption("a person moonwalks."), std::invalid_argument);
}

TEST(SynthCaptions, EveryFamilyHasAtLeastFourTaggableParaphrases) {
  std::set<std::string> all;
  for (const FamilyInfo& f : families()) {
    const auto& list = captions(f.family);
    EXPECT_GE(list.size(), 4u) << f.name;
    for (const auto& caption : list) {
      EXPECT_EQ(caption.back(), '.') << caption;
      EXPECT_NO_THROW(tag_caption(caption)) << caption;
      EXPECT_TRUE(all.insert(caption).second) << "caption shared by two families: " << caption;
    }
  }
  EXPECT_GE(families().size(), 12u);
}

// ---------------------------------------------------------------- statistics

TEST(SynthStatistics, MeanPerDimensionStdAveragedWithinGroups) {
  motion::FeatureMatrix a = motion::FeatureMatrix::Zero(2, motion::kFeatureDim);
  motion::FeatureMatrix b = motion::FeatureMatrix::Zero(1, motion::kFeatureDim);
  // Root angular velocity 1, -1, 0; root XZ velocity x 0, 2, 4 with z constant 1.
  a(0, 0) = 1, a(1, 0) = -1, b(0, 0) = 0;
  a(0, 1) = 0, a(1, 1) = 2, b(0, 1) = 4;
  a(0, 2) = a(1, 2) = b(0, 2) = 1;
  // One position dimension varies: 3, 3, 6 (std sqrt(2)); the other 62 do not.
  a(0, 10) = 3, a(1, 10) = 3, b(0, 10) = 6;
  const data::FeatureStatistics s = data::compute_statistics({&a, &b});
  ASSERT_EQ(s.mean.size(), motion::kFeatureDim);
  EXPECT_NEAR(s.mean[0], 0.0, 1e-7);
  EXPECT_NEAR(s.mean[1], 2.0, 1e-6);
  EXPECT_NEAR(s.mean[2], 1.0, 1e-6);
  EXPECT_NEAR(s.mean[10], 4.0, 1e-6);
  EXPECT_NEAR(s.std[0], std::sqrt(2.0 / 3.0), 1e-6);
  // Group [1:3]: mean of sqrt(8/3) and 0, population std (numpy's default).
  EXPECT_NEAR(s.std[1], std::sqrt(8.0 / 3.0) / 2.0, 1e-6);
  EXPECT_EQ(s.std[1], s.std[2]);
  for (int d = 4; d < 67; ++d) EXPECT_NEAR(s.std[d], std::sqrt(2.0) / 63.0, 1e-7) << d;
  // Constant groups (root height, rotations, velocities, contacts here) are left
  // unscaled rather than divided by zero.
  EXPECT_EQ(s.std[3], 1.0f);
  EXPECT_EQ(s.std[262], 1.0f);
}

TEST(SynthStatistics, NoFramesIsADataError) {
  EXPECT_THROW(data::compute_statistics(std::vector<const motion::FeatureMatrix*>{}), DataError);
}

// ---------------------------------------------------------------- clips

TEST(SynthClips, SameSeedGivesSameMotionOtherSeedAnother) {
  const GeneratedClip a = generate_clip(Family::walk_forward, 5);
  const GeneratedClip b = generate_clip(Family::walk_forward, 5);
  const GeneratedClip c = generate_clip(Family::walk_forward, 6);
  EXPECT_EQ(a.captions, b.captions);
  ASSERT_EQ(a.motion.features.rows(), b.motion.features.rows());
  EXPECT_TRUE(a.motion.features == b.motion.features);
  EXPECT_FALSE(a.motion.features.rows() == c.motion.features.rows() && a.motion.features == c.motion.features);
}

TEST(SynthClips, EveryFamilyKeepsTargetBoneLengthsFeetOnFloorAndMovesSmoothly) {
  const auto& parents = motion::Skeleton::parents();
  const auto& lengths = motion::Skeleton::target_bone_lengths();
  for (const FamilyInfo& f : families()) {
    for (const GeneratedClip& clip : instances(f.family, 3)) {
      const JointMatrix& joints = clip.motion.joints;
      const Eigen::Index frames = joints.rows();
      EXPECT_GE(frames, kMinClipFrames) << f.name;
      EXPECT_LE(frames, kMaxClipFrames) << f.name;
      EXPECT_TRUE(joints.isApprox(motion::recover_joints(clip.motion.features))) << f.name;
      ASSERT_GE(clip.captions.size(), 1u);
      ASSERT_LE(clip.captions.size(), 3u);
      for (const auto& caption : clip.captions)
        EXPECT_NE(std::find(captions(f.family).begin(), captions(f.family).end(), caption), captions(f.family).end());

      double worst_bone = 0, lowest = 1e9, highest_lowest_foot = -1e9;
      for (Eigen::Index t = 0; t < frames; ++t) {
        for (int j = 1; j < motion::kJoints; ++j)
          worst_bone = std::max(worst_bone, std::abs((at(joints, t, j) - at(joints, t, parents[j])).norm() - lengths[j]));
        lowest = std::min(lowest, lowest_foot(joints, t));
        highest_lowest_foot = std::max(highest_lowest_foot, lowest_foot(joints, t));
      }
      EXPECT_LT(worst_bone, 1e-4) << f.name;
      EXPECT_GT(lowest, -1e-4) << f.name << ": a foot goes below the floor";
      EXPECT_LT(lowest, 1e-4) << f.name << ": the floor is the lowest foot";
      // Only jumps leave the floor with both feet; a run's bounce lifts a few cm.
      if (f.family != Family::jump) {
        EXPECT_LT(highest_lowest_foot, f.family == Family::run ? 0.08 : 0.01) << f.name << ": floating";
      }
      expect_smooth(joints, f.family == Family::jump || f.family == Family::run, f.name);
    }
  }
}

TEST(SynthFamilies, WalksTravelForwardOrBackwardAlongTheFacing) {
  for (const GeneratedClip& clip : instances(Family::walk_forward)) {
    const Vec3 travel = root_travel(clip.motion.joints);
    const double seconds = clip.motion.joints.rows() / motion::kFps;
    EXPECT_GT(travel.z() / seconds, 0.6) << "m/s forward";
    EXPECT_LT(travel.z() / seconds, 1.8);
  }
  for (const GeneratedClip& clip : instances(Family::walk_backward)) {
    const Vec3 travel = root_travel(clip.motion.joints);
    EXPECT_LT(travel.z() / (clip.motion.joints.rows() / motion::kFps), -0.25) << "m/s backward";
    EXPECT_LT(std::abs(travel.x()), std::abs(travel.z()));
  }
}

TEST(SynthFamilies, RunningIsFasterThanAnyWalk) {
  double fastest_walk = 0;
  for (const GeneratedClip& clip : instances(Family::walk_forward))
    fastest_walk = std::max(fastest_walk, root_travel(clip.motion.joints).norm() / clip.motion.joints.rows());
  for (const GeneratedClip& clip : instances(Family::run)) {
    const double speed = root_travel(clip.motion.joints).norm() / clip.motion.joints.rows();
    EXPECT_GT(speed, 1.3 * fastest_walk);
    EXPECT_GT(speed * motion::kFps, 1.8) << "m/s";
  }
}

TEST(SynthFamilies, SideStepsTravelToTheirSide) {
  for (auto [family, side] : {std::pair{Family::side_step_left, 1.0}, std::pair{Family::side_step_right, -1.0}})
    for (const GeneratedClip& clip : instances(family)) {
      const Vec3 travel = root_travel(clip.motion.joints);
      EXPECT_GT(side * travel.x(), 0.25) << info(family).name;
      EXPECT_LT(std::abs(travel.z()), 0.5 * std::abs(travel.x())) << info(family).name;
    }
}

TEST(SynthFamilies, TurnsChangeHeadingTheirWayWithoutTravelling) {
  for (auto [family, side] : {std::pair{Family::turn_left, 1.0}, std::pair{Family::turn_right, -1.0}})
    for (const GeneratedClip& clip : instances(family)) {
      const double turned = side * heading_change(clip.motion.joints);
      EXPECT_GT(turned, deg(55)) << info(family).name;
      EXPECT_LT(turned, deg(200)) << info(family).name;
      EXPECT_LT(root_travel(clip.motion.joints).norm(), 0.5) << info(family).name;
    }
  for (const GeneratedClip& clip : instances(Family::spin))
    EXPECT_GT(std::abs(heading_change(clip.motion.joints)), deg(290));
}

TEST(SynthFamilies, JumpLiftsTheWholeBody) {
  for (const GeneratedClip& clip : instances(Family::jump)) {
    const JointMatrix& j = clip.motion.joints;
    EXPECT_GT(max_over_frames(j, [&](Eigen::Index t) { return at(j, t, 0).y(); }) - at(j, 0, 0).y(), 0.1);
    EXPECT_GT(max_over_frames(j, [&](Eigen::Index t) { return lowest_foot(j, t); }), 0.08) << "both feet off";
  }
}

TEST(SynthFamilies, WaveRaisesOnlyTheNamedHandAboveTheHead) {
  for (auto [family, raised, other] : {std::tuple{Family::wave_right_hand, joint::kRightWrist, joint::kLeftWrist},
                                       std::tuple{Family::wave_left_hand, joint::kLeftWrist, joint::kRightWrist}})
    for (const GeneratedClip& clip : instances(family)) {
      const JointMatrix& j = clip.motion.joints;
      auto above_head = [&](int wrist) {
        return max_over_frames(j, [&](Eigen::Index t) { return at(j, t, wrist).y() - at(j, t, joint::kHead).y(); });
      };
      EXPECT_GT(above_head(raised), 0.05) << info(family).name;
      EXPECT_LT(above_head(other), -0.5) << info(family).name;
      // Waving is a side-to-side oscillation of the raised hand.
      double left_most = 1e9, right_most = -1e9;
      for (Eigen::Index t = 0; t < j.rows(); ++t)
        if (at(j, t, raised).y() > at(j, t, joint::kHead).y()) {
          const double x = (at(j, t, raised) - at(j, t, 0)).x();
          left_most = std::min(left_most, x), right_most = std::max(right_most, x);
        }
      EXPECT_GT(right_most - left_most, 0.08) << info(family).name;
    }
}

TEST(SynthFamilies, RaiseBothArmsLiftsBothHandsAboveTheHeadTogether) {
  for (const GeneratedClip& clip : instances(Family::raise_both_arms)) {
    const JointMatrix& j = clip.motion.joints;
    EXPECT_GT(max_over_frames(j,
                              [&](Eigen::Index t) {
                                return std::min(at(j, t, joint::kLeftWrist).y(), at(j, t, joint::kRightWrist).y()) -
                                       at(j, t, joint::kHead).y();
                              }),
              0.1);
  }
}

TEST(SynthFamilies, KickLiftsOnlyTheNamedFoot) {
  for (auto [family, kicking_joint, standing_joint] : {std::tuple{Family::kick_left, kLeftToe, kRightToe},
                                                       std::tuple{Family::kick_right, kRightToe, kLeftToe}})
    for (const GeneratedClip& clip : instances(family)) {
      const auto kicking = kicking_joint, standing = standing_joint;  // C++17 lambdas cannot capture bindings
      const JointMatrix& j = clip.motion.joints;
      EXPECT_GT(max_over_frames(j, [&](Eigen::Index t) { return at(j, t, kicking).y(); }), 0.3) << info(family).name;
      EXPECT_LT(max_over_frames(j, [&](Eigen::Index t) { return at(j, t, standing).y(); }), 0.03) << info(family).name;
      // The foot goes out in front of the body.
      EXPECT_GT(max_over_frames(j, [&](Eigen::Index t) { return at(j, t, kicking).z() - at(j, t, 0).z(); }), 0.35);
    }
}

TEST(SynthFamilies, SquatAndSitLowerTheRootAndComeBackUp) {
  for (Family family : {Family::squat, Family::sit_down_stand_up})
    for (const GeneratedClip& clip : instances(family)) {
      const JointMatrix& j = clip.motion.joints;
      const double start = at(j, 0, 0).y();
      const double lowest = -max_over_frames(j, [&](Eigen::Index t) { return -at(j, t, 0).y(); });
      EXPECT_GT(start - lowest, family == Family::squat ? 0.2 : 0.35) << info(family).name;
      EXPECT_NEAR(at(j, j.rows() - 1, 0).y(), start, 0.03) << info(family).name << ": stands up again";
      EXPECT_LT(std::abs(heading_change(j)), deg(10));
    }
}

TEST(SynthFamilies, StandIdleStaysInPlaceWithHandsDown) {
  for (const GeneratedClip& clip : instances(Family::stand_idle)) {
    const JointMatrix& j = clip.motion.joints;
    EXPECT_LT(root_travel(j).norm(), 0.15);
    EXPECT_LT(std::abs(heading_change(j)), deg(10));
    const double root_height_range = max_over_frames(j, [&](Eigen::Index t) { return at(j, t, 0).y(); }) +
                                     max_over_frames(j, [&](Eigen::Index t) { return -at(j, t, 0).y(); });
    EXPECT_LT(root_height_range, 0.03);
    EXPECT_LT(max_over_frames(j, [&](Eigen::Index t) { return at(j, t, joint::kRightWrist).y() - at(j, t, 0).y(); }),
              0.0);
  }
}

// ---------------------------------------------------------------- sequences

TEST(SynthSequences, SegmentsTileTheSequenceAndJoinWithoutJumps) {
  for (uint64_t seed = 0; seed < 6; ++seed) {
    const GeneratedSequence s = generate_sequence(seed);
    ASSERT_GE(s.segments.size(), static_cast<size_t>(kMinSegments));
    ASSERT_LE(s.segments.size(), static_cast<size_t>(kMaxSegments));
    EXPECT_EQ(s.segments.front().start_frame, 0);
    for (size_t i = 0; i < s.segments.size(); ++i) {
      const Segment& seg = s.segments[i];
      EXPECT_GE(seg.end_frame - seg.start_frame, kMinSegmentFrames);
      EXPECT_LE(seg.end_frame - seg.start_frame, kMaxSegmentFrames);
      if (i > 0) {
        EXPECT_EQ(seg.start_frame, s.segments[i - 1].end_frame);
        EXPECT_NE(seg.family, s.segments[i - 1].family);
      }
    }
    EXPECT_EQ(s.segments.back().end_frame, s.motion.features.rows());
    // Transitions blend over half a second: no joint or root jumps at the boundaries.
    expect_smooth(s.motion.joints, /*impacts=*/true, "sequence seed " + std::to_string(seed));
  }
}

// ---------------------------------------------------------------- dataset on disk

std::map<std::string, std::string> folder_bytes(const fsys::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fsys::recursive_directory_iterator(root))
    if (entry.is_regular_file()) files[fsys::relative(entry.path(), root).string()] = read_file(entry.path());
  return files;
}

std::vector<std::string> read_lines(const fsys::path& path) {
  std::istringstream in(read_file(path));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(SynthDataset, WritesHumanML3DLayoutWithStatisticsAndBabelSequences) {
  test::ScratchDir dir("synth_layout");
  const int clips = 2 * static_cast<int>(families().size()) + 3;
  const SynthSummary summary = write_dataset(dir.path(), {clips, 10, 42});
  EXPECT_EQ(summary.clips, clips);
  EXPECT_EQ(summary.sequences, 10);

  std::set<std::string> ids;
  std::vector<motion::FeatureMatrix> train;
  std::map<std::string, std::vector<std::string>> splits;
  for (const char* split : {"train", "val", "test"}) splits[split] = read_lines(dir / (std::string(split) + ".txt"));
  for (const auto& [split, list] : splits)
    for (const auto& id : list) EXPECT_TRUE(ids.insert(id).second) << id << " in two splits";
  EXPECT_EQ(ids.size(), static_cast<size_t>(clips));
  // Ranks 0, 1 of every family and rank 2 (val) of the first three.
  EXPECT_EQ(splits["train"].size(), static_cast<size_t>(clips - 3));
  EXPECT_EQ(splits["val"].size(), 3u);
  EXPECT_EQ(splits["test"].size(), 0u);
  const std::set<std::string> train_ids(splits["train"].begin(), splits["train"].end());

  const auto manifest = nlohmann::json::parse(read_file(dir / "synth.json"));
  std::set<std::string> families_seen;
  for (const auto& id : ids) {
    const auto features = read_npy<float>(dir / "new_joint_vecs" / (id + ".npy"));
    const auto joints = read_npy<float>(dir / "new_joints" / (id + ".npy"));
    ASSERT_EQ(features.shape.size(), 2u);
    EXPECT_EQ(features.dim(1), motion::kFeatureDim);
    EXPECT_GE(features.dim(0), kMinClipFrames);
    EXPECT_LE(features.dim(0), kMaxClipFrames);
    EXPECT_EQ(joints.shape, (std::vector<int64_t>{features.dim(0), motion::kJoints, 3}));
    motion::FeatureMatrix matrix = Eigen::Map<const motion::FeatureMatrix>(features.data.data(), features.dim(0),
                                                                           motion::kFeatureDim);
    const JointMatrix recovered = motion::recover_joints(matrix);
    EXPECT_TRUE(std::equal(joints.data.begin(), joints.data.end(), recovered.data())) << id;
    if (train_ids.count(id)) train.push_back(matrix);

    const auto lines = read_lines(dir / "texts" / (id + ".txt"));
    ASSERT_GE(lines.size(), 1u);
    ASSERT_LE(lines.size(), 3u);
    const Family family = [&] {
      for (const auto& f : families())
        if (f.name == manifest["clip_families"][id].get<std::string>()) return f.family;
      ADD_FAILURE() << "no family for " << id;
      return Family::walk_forward;
    }();
    families_seen.insert(info(family).name);
    for (const auto& line : lines) {
      const std::string caption = line.substr(0, line.find('#'));
      EXPECT_EQ(line, caption_line(caption));
      EXPECT_NE(std::find(captions(family).begin(), captions(family).end(), caption), captions(family).end()) << line;
    }
  }
  EXPECT_EQ(families_seen.size(), families().size());

  const auto mean = read_npy<float>(dir / "Mean.npy");
  const auto std_ = read_npy<float>(dir / "Std.npy");
  ASSERT_EQ(mean.shape, (std::vector<int64_t>{motion::kFeatureDim}));
  ASSERT_EQ(std_.shape, (std::vector<int64_t>{motion::kFeatureDim}));
  std::vector<const motion::FeatureMatrix*> pointers;
  for (const auto& m : train) pointers.push_back(&m);
  const auto expected = data::compute_statistics(pointers);
  for (int d = 0; d < motion::kFeatureDim; ++d) {
    EXPECT_EQ(mean.data[d], expected.mean[d]) << d;
    EXPECT_EQ(std_.data[d], expected.std[d]) << d;
    EXPECT_GT(std_.data[d], 0.0f);
  }
  for (auto [begin, end] : {std::pair{4, 67}, std::pair{67, 193}, std::pair{193, 259}, std::pair{259, 263}})
    for (int d = begin; d < end; ++d) EXPECT_EQ(std_.data[d], std_.data[begin]) << d;
  EXPECT_NEAR(mean.data[3], standing_root_height(), 0.15) << "root height mean near standing";

  int sequences = 0;
  for (const char* split : {"train", "val", "test"}) {
    const auto entries = nlohmann::json::parse(read_file(dir / "sequences" / (std::string(split) + ".json")));
    for (const auto& [sid, entry] : entries.items()) {
      ++sequences;
      EXPECT_EQ(std::to_string(entry["babel_sid"].get<int>()), sid);
      const auto features = read_npy<float>(dir / "sequences" / entry["feat_p"].get<std::string>());
      EXPECT_EQ(features.dim(1), motion::kFeatureDim);
      const double duration = entry["dur"].get<double>();
      EXPECT_NEAR(duration * motion::kFps, features.dim(0), 1e-6);
      const auto& labels = entry["frame_ann"]["labels"];
      ASSERT_GE(labels.size(), 2u);
      double cursor = 0.0;
      for (const auto& label : labels) {
        EXPECT_NEAR(label["start_t"].get<double>(), cursor, 1e-9) << "segments tile the sequence";
        EXPECT_GT(label["end_t"].get<double>(), label["start_t"].get<double>());
        cursor = label["end_t"].get<double>();
        EXPECT_EQ(label["proc_label"].get<std::string>() + ".", label["raw_label"].get<std::string>());
        for (const char* key : {"seg_id", "act_cat"}) EXPECT_TRUE(label.contains(key)) << key;
      }
      EXPECT_NEAR(cursor, duration, 1e-9);
      EXPECT_GE(entry["seq_ann"]["labels"].size(), 1u);
      EXPECT_TRUE(entry["seq_ann"]["mul_act"].get<bool>());
    }
  }
  EXPECT_EQ(sequences, 10);
}

TEST(SynthDataset, TheRealDataReadersLoadItWithoutProblems) {
  test::ScratchDir dir("synth_readers");
  const int clips = 10 * static_cast<int>(families().size());  // every family in every split
  write_dataset(dir.path(), {clips, 10, 5});
  EXPECT_TRUE(data::check_humanml3d(dir.path()).empty());
  const data::MotionDataset dataset = data::load_humanml3d(dir.path());
  EXPECT_EQ(dataset.clips.size(), static_cast<size_t>(clips));
  EXPECT_EQ(dataset.splits.at("train").size(), static_cast<size_t>(8 * families().size()));
  EXPECT_EQ(dataset.splits.at("val").size(), families().size());
  EXPECT_EQ(dataset.splits.at("test").size(), families().size());

  data::BabelOptions options;
  options.features_dir = dir / "sequences" / "features";
  options.fps = motion::kFps;
  const data::BabelDataset babel = data::load_babel(dir / "sequences" / "train.json", options);
  ASSERT_EQ(babel.sequences.size(), 8u);
  EXPECT_TRUE(babel.missing_features.empty());
  for (const data::BabelSequence& sequence : babel.sequences) {
    const GeneratedSequence expected = generate_sequence(sequence_seed(5, sequence.sid));
    ASSERT_EQ(sequence.segments.size(), expected.segments.size()) << sequence.sid;
    for (size_t i = 0; i < expected.segments.size(); ++i) {
      EXPECT_EQ(sequence.segments[i].text + ".", expected.segments[i].caption);
      EXPECT_EQ(sequence.segments[i].start_frame, expected.segments[i].start_frame);
      EXPECT_EQ(sequence.segments[i].end_frame, expected.segments[i].end_frame);
    }
  }
}

TEST(SynthDataset, SameSeedWritesByteIdenticalFilesOtherSeedDifferent) {
  test::ScratchDir a("synth_a"), b("synth_b"), c("synth_c");
  const SynthOptions options{20, 3, 7};
  write_dataset(a.path(), options);
  write_dataset(b.path(), options);
  write_dataset(c.path(), {20, 3, 8});
  const auto bytes_a = folder_bytes(a.path());
  EXPECT_EQ(bytes_a.size(), 3u * 20 + 3 + 2 + 1 + 3 + 3);  // per clip 3, splits, Mean/Std, manifest, 3 json + 3 npy
  EXPECT_TRUE(bytes_a == folder_bytes(b.path()));
  const auto bytes_c = folder_bytes(c.path());
  EXPECT_NE(bytes_a.at("new_joint_vecs/000000.npy"), bytes_c.at("new_joint_vecs/000000.npy"));
  EXPECT_NE(bytes_a.at("sequences/features/0.npy"), bytes_c.at("sequences/features/0.npy"));
}

TEST(SynthDataset, ReplacesAnEarlierSyntheticDatasetButRefusesOtherFolders) {
  test::ScratchDir dir("synth_rerun");
  write_dataset(dir.path(), {20, 1, 1});
  write_dataset(dir.path(), {5, 0, 1});
  EXPECT_FALSE(fsys::exists(dir / "new_joint_vecs/000010.npy")) << "stale clip of the larger run";
  EXPECT_TRUE(fsys::exists(dir / "new_joint_vecs/000004.npy"));
  EXPECT_EQ(nlohmann::json::parse(read_file(dir / "sequences/train.json")).size(), 0u);

  test::ScratchDir foreign("synth_foreign");
  std::ofstream(foreign / "notes.txt") << "mine";
  EXPECT_THROW(write_dataset(foreign.path(), {5, 0, 1}), UsageError);
  EXPECT_THROW(write_dataset(dir.path(), {0, 0, 1}), UsageError);
}

TEST(SynthCli, WritesTheDatasetAndRejectsBadArguments) {
  test::ScratchDir dir("synth_cli");
  const std::string out = (dir / "data").string();
  auto ok = test::run_cli("synth --out " + out + " --clips 18 --sequences 2 --seed 3");
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("wrote 18 clips"), std::string::npos) << ok.output;
  EXPECT_EQ(read_lines(fsys::path(out) / "train.txt").size() + read_lines(fsys::path(out) / "val.txt").size() +
                read_lines(fsys::path(out) / "test.txt").size(),
            18u);
  EXPECT_TRUE(fsys::exists(fsys::path(out) / "sequences/features/1.npy"));

  for (const char* bad : {"--clips 0", "--clips abc", "--sequences -1", "--seed -5", "--frobnicate 1"}) {
    auto r = test::run_cli("synth --out " + out + " " + std::string(bad));
    EXPECT_EQ(r.exit_code, kExitUsage) << bad << ": " << r.output;
    EXPECT_NE(r.output.find("error"), std::string::npos) << r.output;
  }
  auto missing = test::run_cli("synth --clips 3");
  EXPECT_EQ(missing.exit_code, kExitUsage);
  EXPECT_NE(missing.output.find("--out"), std::string::npos) << missing.output;
}

}  // namespace
}  // namespace ms::synth
