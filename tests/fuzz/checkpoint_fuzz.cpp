// Checkpoint files as every stage reads them: the CRC-32 trailer, the archive, then the
// model tensors by name and shape. Bytes without a trailer are refused before LibTorch's
// reader sees them (it crashed on them: regression-libtorch-segv-without-trailer), so the
// fuzzer reaches LibTorch only through a valid trailer; `checkpoint seal` checks such
// files in a child process instead.
// MS_FUZZ_WRITE_SEED=FILE writes a valid checkpoint of the harness's model to FILE and
// exits (how tests/fuzz/corpus/checkpoint was made).
#include "src/runtime/checkpoint.h"
#include "tests/fuzz/fuzz_input.h"

namespace {

const ms::runtime::NamedModules& model() {
  static const ms::runtime::NamedModules modules = {
      {"net", std::make_shared<torch::nn::LinearImpl>(torch::nn::LinearOptions(3, 2))}};
  return modules;
}

void write_seed(const std::filesystem::path& seed) {
  torch::serialize::OutputArchive archive;
  ms::runtime::write_module_tensors(archive, model());
  archive.write("format", c10::IValue(ms::runtime::kCheckpointFormat));
  archive.write("step", c10::IValue(int64_t{10}));
  ms::runtime::write_archive(seed, archive);
}
const ms::fuzz::Registration seed_registration("checkpoint", &write_seed);

}  // namespace

MS_FUZZ_TARGET(checkpoint) {
  const auto file = ms::fuzz::as_file(data, size, "step_00000010.pt");
  return ms::fuzz::refused_cleanly([&] {
    auto archive = ms::runtime::read_archive(file, torch::kCPU);
    ms::runtime::read_module_tensors(archive, model(), file.string());
  });
}
