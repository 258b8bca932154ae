// `motionstream motion joints|features`: HumanML3D features <-> joint positions on
// .npy files (src/motion/features.h).
#include <algorithm>
#include <string>
#include <vector>

#include "src/cli/command.h"
#include "src/motion/features.h"
#include "src/util/error.h"
#include "src/util/npy.h"

namespace {

using ms::motion::kFeatureDim;
using ms::motion::kJoints;

// The array at `path`, which must have `expected_tail` as its trailing dimensions and
// at least `min_frames` frames in front of them.
ms::Array<float> read_frames(const std::string& path, const std::vector<int64_t>& expected_tail,
                             int64_t min_frames, const std::string& expected_text) {
  ms::Array<float> array = ms::read_npy<float>(path);
  const bool shape_ok = array.shape.size() == expected_tail.size() + 1 &&
                        std::equal(expected_tail.begin(), expected_tail.end(), array.shape.begin() + 1) &&
                        array.shape[0] >= min_frames;
  if (!shape_ok)
    throw ms::DataError(path + ": shape " + array.shape_string() + ", expected " + expected_text);
  return array;
}

int motion_joints(int argc, char** argv) {
  cxxopts::Options options(argv[0], "HumanML3D features (T,263) -> joint positions (T,22,3), float32");
  options.add_options()("in", "features .npy (T,263)", cxxopts::value<std::string>())(
      "out", "joints .npy to write (T,22,3)", cxxopts::value<std::string>());
  auto args = ms::cli::parse_or_throw(options, argc, argv);
  const std::string in = ms::cli::required(args, "in"), out = ms::cli::required(args, "out");

  ms::Array<float> array = read_frames(in, {kFeatureDim}, 1, "(T, 263) HumanML3D features with T >= 1");
  const auto features = Eigen::Map<const ms::motion::FeatureMatrix>(array.data.data(), array.shape[0], kFeatureDim);
  ms::motion::JointMatrix joints;
  try {
    joints = ms::motion::recover_joints(features);
  } catch (const ms::DataError& e) {
    throw ms::DataError(in + ": " + e.what());
  }
  ms::write_npy<float>(out, {joints.rows(), kJoints, 3}, joints.data());
  return 0;
}

int motion_features(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "joint positions (T,22,3) -> HumanML3D features (T-1,263), float32, as the "
                           "official process_file computes them (retargeted to HumanML3D's skeleton)");
  options.add_options()("in", "joints .npy (T,22,3), Y up", cxxopts::value<std::string>())(
      "out", "features .npy to write (T-1,263)", cxxopts::value<std::string>());
  auto args = ms::cli::parse_or_throw(options, argc, argv);
  const std::string in = ms::cli::required(args, "in"), out = ms::cli::required(args, "out");

  ms::Array<float> array = read_frames(in, {kJoints, 3}, 2, "(T, 22, 3) joint positions with T >= 2");
  const auto joints = Eigen::Map<const ms::motion::JointMatrix>(array.data.data(), array.shape[0], kJoints * 3);
  ms::motion::FeatureMatrix features;
  try {
    features = ms::motion::joints_to_features(joints).features;
  } catch (const ms::DataError& e) {
    throw ms::DataError(in + ": " + e.what());
  }
  ms::write_npy<float>(out, {features.rows(), kFeatureDim}, features.data());
  return 0;
}

ms::cli::CommandRegistration joints_registration("motion joints",
                                                 "HumanML3D features (T,263) -> joints (T,22,3)", motion_joints);
ms::cli::CommandRegistration features_registration("motion features",
                                                   "joints (T,22,3) -> HumanML3D features (T-1,263)",
                                                   motion_features);

}  // namespace
