// Checkpoint files: torch archives written atomically, module tensors checked name by
// name and shape by shape on load, and the run directory's retention rules. Training
// writes them; generation, streaming and evaluation read them.
//
// Layout of a trainer checkpoint (keys of the top-level archive):
//   format, step, [best_score]            scalars
//   model                                 Dict "module.param" -> tensor (parameters, buffers)
//   optimizer, scheduler, sampler, stage  nested archives
// After the archive's bytes, a trailer holds their CRC-32 and length, verified on load.
#pragma once
#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <memory>

namespace ms::runtime {

// Modules by name; the names prefix their tensors in checkpoints ("tokenizer.encoder...").
using NamedModules = std::vector<std::pair<std::string, std::shared_ptr<torch::nn::Module>>>;

constexpr int64_t kCheckpointFormat = 1;

// Parameters then buffers of every module, as "module.path.to.tensor", in registration order.
std::vector<std::pair<std::string, torch::Tensor>> module_tensors(const NamedModules& modules);

void write_module_tensors(torch::serialize::OutputArchive& archive, const NamedModules& modules);
// Copies the checkpoint's tensors into the modules. A missing, unexpected or differently
// shaped (or typed) tensor is a DataError naming `source`, the tensor and both shapes;
// nothing is copied unless every tensor matches.
void read_module_tensors(torch::serialize::InputArchive& archive, const NamedModules& modules,
                         const std::string& source);

// Serialises `archive` to `path` atomically (temporary file beside it, fsync, rename).
void write_archive(const std::filesystem::path& path, torch::serialize::OutputArchive& archive);
// Reads a checkpoint with its tensors mapped to `device`; a file that is not a readable
// checkpoint (truncated, damaged: a checksum mismatch, foreign) is a DataError naming it,
// and so is a file without the trailer (written before it existed), naming `checkpoint
// seal`: LibTorch's reader can crash on damaged bytes, so it only ever sees checked ones.
torch::serialize::InputArchive read_archive(const std::filesystem::path& path, const c10::Device& device);

// Adds the trailer to a checkpoint written before it existed, after loading it in a child
// process (a crash there is a DataError naming the file, which stays as it was); the
// rewrite is atomic. False if the file already has a trailer (then verified).
bool seal_checkpoint(const std::filesystem::path& path);

// For a later stage consuming an earlier run: only the module weights of a checkpoint.
void load_module_weights(const std::filesystem::path& path, const NamedModules& modules,
                         const c10::Device& device);

// The checkpoint a later stage should use from a stage's run directory: best.pt, else
// the newest step checkpoint; a UsageError naming the folder (and the command that
// makes one) when there is none.
std::filesystem::path trained_checkpoint(const std::filesystem::path& stage_dir, const std::string& stage);

// RUN_DIR/checkpoints: step_00001000.pt files (the newest `keep` survive) and best.pt.
class CheckpointDirectory {
 public:
  explicit CheckpointDirectory(std::filesystem::path dir) : dir_(std::move(dir)) {}
  const std::filesystem::path& path() const { return dir_; }
  std::filesystem::path step_path(int64_t step) const;
  std::filesystem::path best_path() const { return dir_ / "best.pt"; }
  // Step checkpoints present, oldest first.
  std::vector<std::pair<int64_t, std::filesystem::path>> step_checkpoints() const;
  std::optional<std::filesystem::path> latest() const;
  // Deletes all but the newest `keep` step checkpoints (best.pt is never touched).
  void prune(int64_t keep) const;
  // Temporary files a killed writer left behind.
  void remove_stale_temporaries() const;

 private:
  std::filesystem::path dir_;
};

}  // namespace ms::runtime
