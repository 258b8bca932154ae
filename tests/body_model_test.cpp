// SMPL-H body models (src/motion/body_model.h) on the fixture models in AMASS's layout
// (scripts/make_amass_fixture.py), posed with the real AMASS sample, against
// human_body_prior's BodyModel run on the same files (tests/fixtures/amass).
#include "src/motion/body_model.h"

#include "src/data/amass.h"
#include "src/util/error.h"
#include "tests/expect_error.h"
#include "src/util/npy.h"
#include "tests/npz_writer.h"
#include "tests/humanml3d_fixture.h"

namespace ms::motion {
namespace {

namespace fs = std::filesystem;

fs::path fixtures() { return test::source_dir() / "tests" / "fixtures" / "amass"; }
constexpr const char* kAmassSample = "amass/support_data/github_data/amass_sample.npz";

fs::path sample() { return test::sample_data_dir() / kAmassSample; }

// Max |a - b| of a T x 3J frame matrix and a (T, J, 3) reference, the reference's
// axes taken in `axes` order.
double max_difference(const data::JointFrames& ours, const Array<double>& reference, std::array<int, 3> axes = {0, 1, 2}) {
  EXPECT_EQ(ours.rows(), reference.dim(0));
  EXPECT_EQ(ours.cols(), reference.dim(1) * 3);
  double worst = 0;
  for (int64_t t = 0; t < ours.rows(); ++t)
    for (int64_t j = 0; j < reference.dim(1); ++j)
      for (int a = 0; a < 3; ++a)
        worst = std::max(worst, std::abs(ours(t, 3 * j + a) - reference.data[static_cast<size_t>((t * reference.dim(1) + j) * 3 + axes[a])]));
  return worst;
}

TEST(BodyModel, ReadsTheModelInAmassLayout) {
  const BodyModel model = load_body_model(fixtures() / "smplh/male/model.npz");
  EXPECT_EQ(model.joints(), 52);
  EXPECT_EQ(model.shape_components(), 16);
  // SMPL-H's tree; kintree_table stores the root's parent as 2^32 - 1.
  const std::vector<int> parents = {-1, 0,  0,  0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  9,  9,  12, 13, 14,
                                    16, 17, 18, 19, 20, 22, 23, 20, 25, 26, 20, 28, 29, 20, 31, 32, 20, 34,
                                    35, 21, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50};
  EXPECT_EQ(model.parents, parents);
  const Eigen::MatrixXd rest = model.rest_joints({});
  EXPECT_NEAR(rest(0, 0), 0.0, 1e-12);
  EXPECT_NEAR(rest(0, 1), 0.9846, 1e-4);  // the pelvis height of HumanML3D's target skeleton
}

TEST(BodyModel, PosedJointsMatchHumanBodyPriorOnTheRealSample) {
  MS_SAMPLE_DATA_OR_SKIP(kAmassSample);
  data::BodyModels models(fixtures() / "smplh");
  const data::AmassSequence sequence = data::read_amass_sequence(sample());
  EXPECT_EQ(sequence.gender, "male");
  EXPECT_EQ(sequence.fps, 120.0);
  // amass_joints is Y up ((x, y, z) -> (x, z, y)); the reference is the model's frame.
  const data::JointFrames at20 = data::amass_joints(sequence, models, 20.0, data::GenderRule::sequence);
  const double fk20 = max_difference(at20, read_npy<double>(fixtures() / "reference_fk.npy"), {0, 2, 1});
  EXPECT_LT(fk20, 1e-7) << "every 6th frame of 601: 101 frames";
  const data::JointFrames at30 = data::amass_joints(sequence, models, 30.0, data::GenderRule::sequence);
  EXPECT_LT(max_difference(at30, read_npy<double>(fixtures() / "reference_fk_30fps.npy"), {0, 2, 1}), 1e-7);
  std::cout << "[ body model ] max |ours - human_body_prior| at 20 fps: " << fk20 << " m\n";

  // What would be wrong: all 16 betas (HumanML3D uses 10), or the female model.
  const data::JointFrames sixteen = data::amass_joints(sequence, models, 20.0, data::GenderRule::sequence, 16);
  EXPECT_GT((sixteen - at20).cwiseAbs().maxCoeff(), 0.01);
  data::AmassSequence female = sequence;
  female.gender = "female";
  EXPECT_GT((data::amass_joints(female, models, 20.0, data::GenderRule::sequence) - at20).cwiseAbs().maxCoeff(), 0.1);
}

TEST(BodyModel, AxisAngleIsRodrigues) {
  const Eigen::Matrix3d r = axis_angle_to_matrix(Eigen::Vector3d(0, 0, M_PI / 2));
  EXPECT_TRUE((r * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE(axis_angle_to_matrix(Eigen::Vector3d::Zero()).isIdentity());
}

TEST(BodyModel, BrokenModelsNameTheFileAndKey) {
  test::ScratchDir dir("body_model");
  const auto members = test::npz_members(fixtures() / "smplh/male/model.npz");
  const auto write_without = [&](const std::string& key, const std::string& name) {
    auto copy = members;
    copy.erase(key);
    test::write_npz(dir / name, copy);
    return dir / name;
  };
  EXPECT_NE(test::error_of([&] { load_body_model(write_without("J_regressor", "a.npz")); })
                .find("a.npz: not an SMPL-H body model: no 'J_regressor'"),
            std::string::npos);
  auto wrong = members;
  wrong["v_template"] = members.at("J");  // (52, 3): not the (104, 3) the others expect
  test::write_npz(dir / "b.npz", wrong);
  EXPECT_NE(test::error_of([&] { load_body_model(dir / "b.npz"); }).find("b.npz:shapedirs: expected (52, 3, B)"),
            std::string::npos);
  // A parent after its child.
  auto table = read_npy<int64_t>([&] {
    test::write_text(dir / "k.npy", members.at("kintree_table"));
    return dir / "k.npy";
  }());
  table.data[5] = 7;  // joint 5's parent := 7
  write_npy(dir / "k2.npy", table);
  auto bad_tree = members;
  bad_tree["kintree_table"] = read_file(dir / "k2.npy");
  test::write_npz(dir / "c.npz", bad_tree);
  EXPECT_NE(test::error_of([&] { load_body_model(dir / "c.npz"); })
                .find("c.npz:kintree_table: joint 5 has parent 7 (a parent must come before its child)"),
            std::string::npos);
  data::BodyModels models(dir.path());
  EXPECT_NE(test::error_of([&] { models.for_gender("neutral"); }).find("neutral/model.npz: no SMPL-H body model"),
            std::string::npos);
}

}  // namespace
}  // namespace ms::motion
