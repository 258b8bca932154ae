// HumanML3D skeleton, features <-> joints, checked against the dataset's own files
// (the sample data, docs/install.md) and against properties the official pipeline has.
#include "src/motion/features.h"

#include <cmath>
#include <limits>
#include <string>

#include "src/motion/facing.h"
#include "src/util/error.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace ms::motion {
namespace {

namespace fs = feature_slice;
using std::filesystem::path;

// (T, J, 3) with J >= 22: the first 22 joints, as the original's `[:, :joints_num]`.
JointMatrix load_joints(const path& file) {
  Array<float> a = read_npy<float>(file);
  JointMatrix joints(a.dim(0), kJoints * 3);
  for (int64_t t = 0; t < a.dim(0); ++t)
    for (int k = 0; k < kJoints * 3; ++k) joints(t, k) = a.data[t * a.dim(1) * 3 + k];
  return joints;
}

FeatureMatrix load_features(const path& file) {
  Array<float> a = read_npy<float>(file);
  return Eigen::Map<FeatureMatrix>(a.data.data(), a.dim(0), kFeatureDim);
}

template <typename A, typename B>
double max_abs_diff(const A& a, const B& b) {
  return (a.template cast<double>() - b.template cast<double>()).cwiseAbs().maxCoeff();
}

struct DatasetClip {
  std::string features;  // new_joint_vecs, (T, 263)
  std::string joints;    // new_joints, (T, 22, 3) = recover_from_ric of the features
};

std::vector<DatasetClip> dataset_clips() {
  return {{"humanml3d/HumanML3D/new_joint_vecs/012314.npy", "humanml3d/HumanML3D/new_joints/012314.npy"},
          {"humanml3d_ericguoict/HumanML3D/new_joint_vecs/000000.npy",
           "humanml3d_ericguoict/HumanML3D/new_joints/000000.npy"}};
}

// Every file of dataset_clips().
std::vector<std::string> dataset_clip_files() {
  std::vector<std::string> files;
  for (const auto& clip : dataset_clips()) files.insert(files.end(), {clip.features, clip.joints});
  return files;
}

// Raw pre-processing joints of HumanML3D clip 000021 (180 frames, AMASS skeleton, not
// grounded, not facing +Z): input the official process_file would take.
constexpr const char* kRawJoints000021 = "humanml3d_mikittt/joints/000021.npy";
JointMatrix raw_joints_000021() { return load_joints(test::sample_data_dir() / kRawJoints000021); }

std::array<double, kJoints> bone_lengths(const JointPositions& frame) {
  std::array<double, kJoints> lengths{};
  for (int j = 1; j < kJoints; ++j) lengths[j] = (frame[j] - frame[Skeleton::parents()[j]]).norm();
  return lengths;
}

// Frame 0 of 000021 *is* HumanML3D's target skeleton, so to exercise retargeting this
// makes a person of other proportions (each bone 0.8x..1.2x) do the same motion: the
// same bone directions (IK then FK), the root path scaled by their leg-length ratio.
JointMatrix with_other_proportions(const JointMatrix& joints) {
  const auto& L = Skeleton::target_bone_lengths();
  std::array<double, kJoints> lengths{};
  for (int j = 1; j < kJoints; ++j) lengths[j] = L[j] * (0.8 + 0.04 * ((7 * j) % 11));
  const double leg_ratio = (lengths[5] + lengths[8]) / (L[5] + L[8]);
  const auto frames = to_joint_positions(joints);
  std::vector<Eigen::Vector3d> roots;
  for (const auto& f : frames) roots.push_back(f[0] * leg_ratio);
  return to_joint_matrix(forward_kinematics_positions(inverse_kinematics(frames, false), roots, lengths));
}

TEST(MotionSkeleton, TargetBoneLengthsAreThoseOfTheDatasetJoints) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clips()[0].joints);
  const auto frames = to_joint_positions(load_joints(test::sample_data_dir() / dataset_clips()[0].joints));
  double worst = 0;
  for (const auto& frame : frames) {
    const auto lengths = bone_lengths(frame);
    for (int j = 1; j < kJoints; ++j) worst = std::max(worst, std::abs(lengths[j] - Skeleton::target_bone_lengths()[j]));
  }
  EXPECT_LT(worst, 2e-6);  // measured 1.1e-6 (float32 storage)
  EXPECT_EQ(Skeleton::target_bone_lengths()[0], 0.0);
}

TEST(MotionSkeleton, ForwardKinematicsOfIdentityRotationsIsTheRestPose) {
  PoseRotations identity;
  identity.fill(Eigen::Quaterniond::Identity());
  const Eigen::Vector3d root(1, 2, 3);
  const JointPositions rest = forward_kinematics_positions({identity}, {root})[0];
  const auto& L = Skeleton::target_bone_lengths();
  // Spine straight up, head forward (+Z); left arm (13,16,18,20) out to +X then down;
  // right leg (2,5,8,11) out to -X, down, toes forward.
  EXPECT_LT((rest[15] - (root + Eigen::Vector3d(0, L[3] + L[6] + L[9] + L[12], L[15]))).norm(), 1e-12);
  const Eigen::Vector3d spine3 = root + Eigen::Vector3d(0, L[3] + L[6] + L[9], 0);
  EXPECT_LT((rest[20] - (spine3 + Eigen::Vector3d(L[13], -(L[16] + L[18] + L[20]), 0))).norm(), 1e-12);
  EXPECT_LT((rest[11] - (root + Eigen::Vector3d(-L[2], -(L[5] + L[8]), L[11]))).norm(), 1e-12);
  const auto lengths = bone_lengths(rest);
  for (int j = 1; j < kJoints; ++j) EXPECT_NEAR(lengths[j], L[j], 1e-12) << "bone " << j;

  // A root turn of +90 deg about Y takes +X (left hip direction) to -Z, for every chain.
  PoseRotations turned = identity;
  turned[0] = Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()));
  const JointPositions pose = forward_kinematics_positions({turned}, {root})[0];
  EXPECT_LT((pose[1] - (root + Eigen::Vector3d(0, 0, -L[1]))).norm(), 1e-12);
  EXPECT_LT((pose[20] - pose[9] - Eigen::Vector3d(0, -(L[16] + L[18] + L[20]), -L[13])).norm(), 1e-12);
}

TEST(MotionSkeleton, InverseThenForwardKinematicsGivesTheJointsBack) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clips()[0].joints);
  const auto frames = to_joint_positions(load_joints(test::sample_data_dir() / dataset_clips()[0].joints));
  std::vector<Eigen::Vector3d> roots;
  for (const auto& f : frames) roots.push_back(f[0]);
  for (bool smooth : {false, true}) {
    const auto back = forward_kinematics_positions(inverse_kinematics(frames, smooth), roots);
    double worst = 0;
    for (size_t t = 0; t < frames.size(); ++t)
      for (int j = 0; j < kJoints; ++j) worst = std::max(worst, (back[t][j] - frames[t][j]).norm());
    // Only the 1e-6 bone-length difference of the float32 file remains.
    EXPECT_LT(worst, 1e-5) << "smooth_forward " << smooth;
  }
}

TEST(MotionFeatures, RecoversTheDatasetsJointsFromItsFeatures) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clip_files());
  for (const auto& clip : dataset_clips()) {
    const JointMatrix expected = load_joints(test::sample_data_dir() / clip.joints);
    const JointMatrix recovered = recover_joints(load_features(test::sample_data_dir() / clip.features));
    ASSERT_EQ(recovered.rows(), expected.rows()) << clip.features;
    EXPECT_LT(max_abs_diff(recovered, expected), 1e-4) << clip.features;  // measured 2.4e-7, 1.2e-7
  }
}

TEST(MotionFeatures, RecoveringChunkByChunkEqualsTheWholeSequence) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clips().front().features);
  const FeatureMatrix features = load_features(test::sample_data_dir() / dataset_clips().front().features);
  const JointMatrix whole = recover_joints(features);
  RootState state;
  JointMatrix chunked(features.rows(), kJoints * 3);
  for (Eigen::Index first = 0, n = 1; first < features.rows(); first += n, n = n % 7 + 3) {
    n = std::min<Eigen::Index>(n, features.rows() - first);
    chunked.middleRows(first, n) = recover_joints(features.middleRows(first, n), state);
  }
  EXPECT_EQ(max_abs_diff(chunked, whole), 0.0);
}

// The dataset's features come from T+1 raw frames; new_joints keeps T of them, so
// process_file on new_joints sees the same canonical joints minus the last frame:
//  * the facing is Gaussian-smoothed over +-80 frames with edge clamping, so r_rot[s]
//    is identical only while s + 80 <= T - 1. Feature frame t uses r_rot[t] and
//    r_rot[t + 1]: every dim is comparable for t <= T - 82. Measured max 7.7e-6
//    (012314) and 1.2e-6 (000000), the float32 arithmetic of the original, largest in
//    the 6D rotations. 012314's facing changes fast at its end, so its later frames
//    differ by up to 1.3e-2 in the facing-dependent dims.
//  * dims that do not depend on the facing are comparable on every frame we produce
//    (0..T-2): root height, the Y of ric positions and of velocities (rotations about
//    Y keep Y), the 6D rotations of bones that are not the first of their chain (they
//    are relative to the previous bone, not to the root), foot contacts. Measured max
//    7.7e-6 (012314), 1.2e-6 (000000); contacts identical.
//  * the floor would differ if the clip's lowest joint were in the dropped frame; in
//    both clips it is not (root height matches to 1.2e-7).
//  * the dataset's last row needs joint frame T, which new_joints lacks.
bool depends_on_facing(int dim) {
  if (dim < fs::kRootHeight) return true;  // root angular and linear velocity
  if (dim == fs::kRootHeight) return false;
  if (dim < fs::kRotations) return (dim - fs::kPositions) % 3 != 1;  // ric X, Z
  if (dim < fs::kVelocities) {
    const int joint = 1 + (dim - fs::kRotations) / 6;
    const int parent = Skeleton::parents()[joint];
    const bool first_of_chain = parent == 0 || ((joint == 13 || joint == 14) && parent == 9);
    return first_of_chain;
  }
  if (dim < fs::kFootContacts) return (dim - fs::kVelocities) % 3 != 1;  // velocity X, Z
  return false;
}

TEST(MotionFeatures, ReproducesTheDatasetsFeaturesFromItsJoints) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clip_files());
  for (const auto& clip : dataset_clips()) {
    const FeatureMatrix expected = load_features(test::sample_data_dir() / clip.features);
    const JointMatrix joints = load_joints(test::sample_data_dir() / clip.joints);
    const FeatureMatrix features = joints_to_features(joints).features;
    const Eigen::Index T = joints.rows();
    ASSERT_EQ(features.rows(), T - 1);
    double facing_window_worst = 0, facing_free_worst = 0;
    int facing_free_dims = 0;
    for (int d = 0; d < kFeatureDim; ++d) {
      facing_window_worst = std::max(facing_window_worst,
                                     max_abs_diff(features.col(d).head(T - 81), expected.col(d).head(T - 81)));
      if (depends_on_facing(d)) continue;
      ++facing_free_dims;
      facing_free_worst = std::max(facing_free_worst,
                                   max_abs_diff(features.col(d).head(T - 1), expected.col(d).head(T - 1)));
    }
    EXPECT_EQ(facing_free_dims, 1 + 21 + 16 * 6 + 22 + 4);
    EXPECT_LT(facing_window_worst, 1e-4) << clip.features << ", frames 0.." << T - 82 << ", all dims";
    EXPECT_LT(facing_free_worst, 1e-4) << clip.features << ", frames 0.." << T - 2 << ", facing-free dims";
    // Contacts are thresholds: a wrong displacement or threshold flips whole values.
    EXPECT_EQ(features.block(0, fs::kFootContacts, T - 1, 4), expected.block(0, fs::kFootContacts, T - 1, 4));
  }
}

TEST(MotionFeatures, CanonicalJointsAreTheInputRetargetedGroundedAndFacingZ) {
  MS_SAMPLE_DATA_OR_SKIP(kRawJoints000021);
  const JointMatrix input = with_other_proportions(raw_joints_000021());
  const FeatureExtraction extraction = joints_to_features(input);
  const auto canonical = to_joint_positions(extraction.canonical_joints);
  const auto raw = to_joint_positions(input);
  ASSERT_EQ(canonical.size(), raw.size());

  // Retargeted: the target skeleton's bones, with the input's angle between each bone
  // and its parent bone (the pose), in every frame.
  double length_error = 0, angle_error = 0, lowest = std::numeric_limits<double>::max();
  auto bone = [](const JointPositions& f, int j) { return (f[j] - f[Skeleton::parents()[j]]).normalized(); };
  for (size_t t = 0; t < raw.size(); ++t) {
    const auto lengths = bone_lengths(canonical[t]);
    for (int j = 1; j < kJoints; ++j) {
      length_error = std::max(length_error, std::abs(lengths[j] - Skeleton::target_bone_lengths()[j]));
      lowest = std::min(lowest, canonical[t][j].y());
      const int parent = Skeleton::parents()[j];
      if (parent == 0) continue;
      angle_error = std::max(angle_error, std::abs(bone(canonical[t], j).dot(bone(canonical[t], parent)) -
                                                   bone(raw[t], j).dot(bone(raw[t], parent))));
    }
  }
  EXPECT_LT(length_error, 1e-5);
  EXPECT_LT(angle_error, 1e-5);
  EXPECT_NEAR(lowest, 0.0, 1e-6);  // on the floor
  // Root path scaled by the ratio of leg lengths (right thigh + shin).
  const auto& L = Skeleton::target_bone_lengths();
  const auto source_L = bone_lengths(raw[0]);
  const double scale = (L[5] + L[8]) / (source_L[5] + source_L[8]);
  auto horizontal = [](const Eigen::Vector3d& v) { return Eigen::Vector2d(v.x(), v.z()).norm(); };
  EXPECT_NEAR(horizontal(canonical.back()[0] - canonical[0][0]), scale * horizontal(raw.back()[0] - raw[0][0]), 1e-5);
  // Frame 0: root above the origin, the across vector pointing to -X (facing +Z).
  EXPECT_NEAR(canonical[0][0].x(), 0.0, 1e-6);
  EXPECT_NEAR(canonical[0][0].z(), 0.0, 1e-6);
  const Eigen::Vector3d across = across_for_alignment(canonical[0]);
  EXPECT_NEAR(across.z() / across.norm(), 0.0, 1e-6);
  EXPECT_LT(across.x(), 0.0);
}

// 000021 walks a full circle. Its root rotations come from qbetween, whose w is never
// negative; once the facing passes half a turn from frame 0's, the product
// r_rot[t+1] * inv(r_rot[t]) has w < 0, and the official arcsin(y) of it (no qfix on
// this path) stores a yaw step of the wrong sign. The dataset has this in every clip
// that turns that far, so it is kept; the round trip is exact up to that frame.
TEST(MotionFeatures, JointsToFeaturesToJointsGivesTheCanonicalJointsUntilAHalfTurn) {
  MS_SAMPLE_DATA_OR_SKIP(kRawJoints000021);
  const FeatureExtraction extraction = joints_to_features(raw_joints_000021());
  const JointMatrix recovered = recover_joints(extraction.features);
  ASSERT_EQ(recovered.rows(), extraction.canonical_joints.rows() - 1);

  const auto rotations = inverse_kinematics(to_joint_positions(extraction.canonical_joints), true);
  Eigen::Index half_turn = 0;
  while (half_turn < recovered.rows() && (rotations[half_turn + 1][0] * rotations[half_turn][0].conjugate()).w() >= 0)
    ++half_turn;
  ASSERT_EQ(half_turn, 98);  // 4.9 s into the circle
  // Frame 0's root rotation is the identity, so recover_from_ric (which starts facing
  // +Z at the origin) lands on the canonical joints, not on the raw input.
  const Eigen::Index exact = half_turn + 1;
  EXPECT_LT(max_abs_diff(recovered.topRows(exact), extraction.canonical_joints.topRows(exact)), 1e-4);
  const Eigen::Index rest = recovered.rows() - exact;
  EXPECT_GT(max_abs_diff(recovered.bottomRows(rest), extraction.canonical_joints.middleRows(exact, rest)), 1e-2);
}

// Scales every coordinate about the origin, turns about the vertical and translates.
JointMatrix scaled_turned_moved(const JointMatrix& joints, double scale, double yaw, const Eigen::Vector3d& shift) {
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
  auto frames = to_joint_positions(joints);
  for (auto& frame : frames)
    for (auto& joint : frame) joint = turn * (scale * joint) + shift;
  return to_joint_matrix(frames);
}

TEST(MotionFeatures, ScaledTurnedMovedSkeletonGivesTheSameFeatures) {
  MS_SAMPLE_DATA_OR_SKIP(kRawJoints000021);
  const JointMatrix joints = raw_joints_000021();
  const JointMatrix other = scaled_turned_moved(joints, 1.3, 1.2, Eigen::Vector3d(5, 0.4, -3));
  // Retargeting rescales the root path by the leg-length ratio, the floor and origin
  // steps remove the shift and the frame-0 alignment removes the turn: all 263 dims
  // are invariant, contacts included.
  const FeatureMatrix a = joints_to_features(joints).features, b = joints_to_features(other).features;
  EXPECT_LT(max_abs_diff(a, b), 1e-4);

  // Without retargeting only the lengths scale: root XZ velocity, root height, ric
  // positions and joint velocities by exactly 1.3; root angular velocity and the 6D
  // rotations stay. (Contacts threshold a squared distance and are not compared.)
  FeatureOptions keep_skeleton;
  keep_skeleton.retarget_to_target_skeleton = false;
  const FeatureMatrix c = joints_to_features(joints, keep_skeleton).features;
  const FeatureMatrix d = joints_to_features(other, keep_skeleton).features;
  EXPECT_LT(max_abs_diff(d.col(fs::kRootAngularVelocity), c.col(fs::kRootAngularVelocity)), 1e-4);
  EXPECT_LT(max_abs_diff(d.middleCols(fs::kRotations, 126), c.middleCols(fs::kRotations, 126)), 1e-4);
  EXPECT_LT(max_abs_diff(d.middleCols(fs::kRootLinearVelocity, 3), 1.3 * c.middleCols(fs::kRootLinearVelocity, 3)), 1e-4);
  EXPECT_LT(max_abs_diff(d.middleCols(fs::kPositions, 63), 1.3 * c.middleCols(fs::kPositions, 63)), 1e-4);
  EXPECT_LT(max_abs_diff(d.middleCols(fs::kVelocities, 66), 1.3 * c.middleCols(fs::kVelocities, 66)), 1e-4);
}

TEST(MotionFeatures, OtherBodyProportionsGiveTheSameFeatures) {
  MS_SAMPLE_DATA_OR_SKIP(kRawJoints000021);
  const JointMatrix joints = raw_joints_000021();
  const JointMatrix other = with_other_proportions(joints);
  const FeatureMatrix a = joints_to_features(joints).features, b = joints_to_features(other).features;
  EXPECT_LT(max_abs_diff(a, b), 1e-4);
  // Without retargeting the positions would differ: the proportions did change.
  FeatureOptions keep_skeleton;
  keep_skeleton.retarget_to_target_skeleton = false;
  const FeatureMatrix c = joints_to_features(other, keep_skeleton).features;
  EXPECT_GT(max_abs_diff(c.middleCols(fs::kPositions, 63), a.middleCols(fs::kPositions, 63)), 1e-2);
}

TEST(MotionFeatures, RejectsTooFewFramesAndNonFiniteValues) {
  MS_SAMPLE_DATA_OR_SKIP(kRawJoints000021);
  const JointMatrix joints = raw_joints_000021();
  EXPECT_THROW(joints_to_features(joints.topRows(1)), DataError);
  JointMatrix broken = joints;
  broken(3, 7) = std::numeric_limits<float>::quiet_NaN();
  try {
    joints_to_features(broken);
    ADD_FAILURE() << "NaN input accepted";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("frame 3"), std::string::npos) << e.what();
  }
  // All joints in one point: no bone direction, no facing.
  JointMatrix collapsed = JointMatrix::Zero(4, kJoints * 3);
  EXPECT_THROW(joints_to_features(collapsed), DataError);
  FeatureMatrix features = joints_to_features(joints).features;
  features(2, 100) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(recover_joints(features), DataError);
}

TEST(MotionCli, ConvertsRealFilesBothWays) {
  MS_SAMPLE_DATA_OR_SKIP(dataset_clips()[0].features, dataset_clips()[0].joints);
  const path data = test::sample_data_dir();
  const DatasetClip clip = dataset_clips()[0];
  test::ScratchDir dir("motion_cli");

  auto r = test::run_cli("motion joints --in '" + (data / clip.features).string() + "' --out '" +
                         (dir / "joints.npy").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Array<float> joints = read_npy<float>(dir / "joints.npy");
  EXPECT_EQ(joints.shape, (std::vector<int64_t>{170, 22, 3}));
  EXPECT_LT(max_abs_diff(load_joints(dir / "joints.npy"), load_joints(data / clip.joints)), 1e-4);

  r = test::run_cli("motion features --in '" + (data / clip.joints).string() + "' --out '" +
                    (dir / "features.npy").string() + "'");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(read_npy<float>(dir / "features.npy").shape, (std::vector<int64_t>{169, 263}));
  const FeatureMatrix written = load_features(dir / "features.npy");
  EXPECT_EQ(written, joints_to_features(load_joints(data / clip.joints)).features);
  EXPECT_LT(max_abs_diff(written.topRows(10), load_features(data / clip.features).topRows(10)), 1e-4);
}

TEST(MotionCli, WrongShapeFailsNamingTheFileAndShape) {
  test::ScratchDir dir("motion_cli_bad");
  const path file = dir / "features_not_joints.npy";
  const std::vector<float> values(5 * 263, 0.f);
  write_npy(file, {5, 263}, values.data());
  const auto r = test::run_cli("motion features --in '" + file.string() + "' --out '" + (dir / "x.npy").string() + "'");
  EXPECT_EQ(r.exit_code, kExitData) << r.output;
  EXPECT_NE(r.output.find(file.string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(5, 263)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(T, 22, 3)"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.npy"));
}

}  // namespace
}  // namespace ms::motion
