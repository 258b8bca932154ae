// Packed HDF5 datasets (`data pack`): the file as `load_dataset` meets it.
// MS_FUZZ_WRITE_SEED=FILE packs a one-clip dataset to FILE and exits (how
// tests/fuzz/corpus/packed was made).
#include "src/data/packed.h"
#include "tests/fuzz/fuzz_input.h"

namespace {

void write_seed(const std::filesystem::path& seed) {
  ms::data::MotionDataset dataset;
  ms::data::Clip clip{"000001", ms::motion::FeatureMatrix::Random(4, ms::motion::kFeatureDim), {}};
  clip.captions.push_back({"a person waves", {"a/DET", "person/NOUN", "wave/VERB"}, 0.0, 0.0});
  clip.captions.push_back({"then sits", {"then/ADV", "sit/VERB"}, 0.05, 0.2});
  dataset.clips.push_back(clip);
  for (const char* split : {"train", "val", "test"}) dataset.splits[split] = {"000001"};
  dataset.statistics.mean = Eigen::VectorXf::Zero(ms::motion::kFeatureDim);
  dataset.statistics.std = Eigen::VectorXf::Ones(ms::motion::kFeatureDim);
  dataset.skipped.push_back({"000002", "too short"});
  ms::data::pack_dataset(dataset, seed);
}
const ms::fuzz::Registration seed_registration("packed", &write_seed);

}  // namespace

MS_FUZZ_TARGET(packed) {
  const auto file = ms::fuzz::as_file(data, size, "dataset.h5");
  return ms::fuzz::refused_cleanly([&] { ms::data::load_packed(file); });
}
