#include "src/data/normalization.h"

#include <random>

#include "src/data/feature_file.h"
#include "src/util/error.h"
#include "src/util/npy.h"
#include "tests/test_support.h"

namespace ms::data {
namespace {

namespace fs = std::filesystem;

fs::path dataset_dir() { return test::sample_data_dir() / "humanml3d/HumanML3D"; }
fs::path evaluator_dir() { return test::sample_data_dir() / "mdm/dataset"; }

bool is_biased_dim(int d) { return d < 4 || d >= 259; }

TEST(Normalization, EvaluatorStdIsDatasetStdWithFeatBias25) {
  MS_SAMPLE_DATA_OR_SKIP("humanml3d/HumanML3D/Mean.npy", "humanml3d/HumanML3D/Std.npy", "mdm/dataset/t2m_mean.npy",
                         "mdm/dataset/t2m_std.npy");
  const Normalizer dataset = load_normalizer(dataset_dir() / "Mean.npy", dataset_dir() / "Std.npy");
  const Normalizer evaluator = load_normalizer(evaluator_dir() / "t2m_mean.npy", evaluator_dir() / "t2m_std.npy");
  for (int d = 0; d < motion::kFeatureDim; ++d) {
    const double ratio = evaluator.std()(d) / dataset.std()(d);
    EXPECT_NEAR(ratio, is_biased_dim(d) ? 0.04 : 1.0, is_biased_dim(d) ? 0.0015 : 0.005) << "dimension " << d;
  }
  // with_feat_bias reproduces the evaluator std to within the ~1% the two releases differ by.
  const Normalizer biased = dataset.with_feat_bias(25.0);
  for (int d = 0; d < motion::kFeatureDim; ++d)
    EXPECT_NEAR(biased.std()(d) / evaluator.std()(d), 1.0, 0.011) << "dimension " << d;
  EXPECT_EQ(biased.std()(100), dataset.std()(100));
  EXPECT_FLOAT_EQ(biased.std()(3), dataset.std()(3) / 25.0f);
  EXPECT_FLOAT_EQ(biased.std()(262), dataset.std()(262) / 25.0f);
  EXPECT_EQ(biased.mean(), dataset.mean());
}

TEST(Normalization, NormalizeThenDenormalizeIsIdentity) {
  MS_SAMPLE_DATA_OR_SKIP("humanml3d/HumanML3D/Mean.npy", "humanml3d/HumanML3D/Std.npy",
                         "humanml3d/HumanML3D/new_joint_vecs/012314.npy");
  const Normalizer normalizer = load_normalizer(dataset_dir() / "Mean.npy", dataset_dir() / "Std.npy").with_feat_bias(5);
  DataProblems problems;
  const auto features = read_feature_file(dataset_dir() / "new_joint_vecs/012314.npy", problems);
  ASSERT_TRUE(features);
  const motion::FeatureMatrix normalized = normalizer.normalize(*features);
  // Root height frame 0: (0.8369993 - 0.9385506) / (0.15376593 / 5).
  EXPECT_NEAR(normalized(0, 3), (0.8369993 - 0.9385506) / (0.15376593 / 5), 1e-4);
  const motion::FeatureMatrix back = normalizer.denormalize(normalized);
  EXPECT_LT((back - *features).cwiseAbs().maxCoeff(), 1e-5f);
  EXPECT_GT((normalized - *features).cwiseAbs().maxCoeff(), 0.1f);  // normalisation did something
}

TEST(Normalization, WrongLengthOrMissingFileIsDataErrorNamingIt) {
  MS_SAMPLE_DATA_OR_SKIP("humanml3d/HumanML3D/Mean.npy", "humanml3d/HumanML3D/Std.npy");
  test::ScratchDir dir("norm");
  std::vector<float> short_std(251, 1.0f);
  write_npy(dir / "kit_std.npy", {251}, short_std.data());
  try {
    load_normalizer(dataset_dir() / "Mean.npy", dir / "kit_std.npy");
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "kit_std.npy").string() + ": expected shape (263,), found (251,)");
  }
  try {
    load_normalizer(dir / "nosuch.npy", dataset_dir() / "Std.npy");
    FAIL() << "expected a DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()), (dir / "nosuch.npy").string() + ": missing file");
  }
  EXPECT_THROW(Normalizer(Eigen::VectorXf::Zero(263), Eigen::VectorXf::Zero(263)), DataError);
  EXPECT_THROW(Normalizer(Eigen::VectorXf::Zero(10), Eigen::VectorXf::Ones(10)), DataError);
  EXPECT_THROW(Normalizer(Eigen::VectorXf::Zero(263), Eigen::VectorXf::Ones(263)).with_feat_bias(0.0), UsageError);
}

}  // namespace
}  // namespace ms::data
