// What every config-driven command starts with: the shared options (--config, --set
// repeatable, --run-dir as a shortcut for --set run_dir=...), the resolved config, and
// the process settings it names — device, CPU threads, seeds — applied once, here.
#pragma once
#include <c10/core/Device.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "src/cli/command.h"
#include "train/run_config.h"
#include "src/util/files.h"

namespace ms::pipeline {
class TextToMotion;
}

namespace ms::cli {

void add_config_options(cxxopts::Options& options);
// The config the shared options name, with `extra` overrides ("key=value") last.
train::ResolvedConfig load_config(const cxxopts::ParseResult& args, const std::vector<std::string>& extra = {});

// A benchmark's config: --config, or by default configs/humanml3d/paper.yaml (from the
// working directory) with the CLIP text tower's sizes as a small encoder of random
// weights (CLIP's cannot be downloaded everywhere; the work is the same). `scratch_run`
// ("run_dir=...") comes last: a benchmark never writes into a user's run directory.
train::ResolvedConfig load_benchmark_config(const cxxopts::ParseResult& args, const std::string& scratch_run);

// What a command sets up for the process from its config: the precision fitted to
// `device` (written back into `c`), the thread counts and libgomp's policy for them
// (OpenBLAS's pool sized `blas_threads`), and the CPU kernels (`kernels`).
void configure_process(train::RunConfig& c, const c10::Device& device, int64_t blas_threads);

class CommandContext {
 public:
  // Loads the config, resolves the device and the precision it can run (config() holds
  // the usable one), sets the thread counts (`threads`) and seeds every generator with
  // `seed`.
  explicit CommandContext(const cxxopts::ParseResult& args, const std::vector<std::string>& extra = {});

  const train::ResolvedConfig& resolved() const { return resolved_; }
  const train::RunConfig& config() const { return resolved_.config; }
  const c10::Device& device() const { return device_; }

 private:
  train::ResolvedConfig resolved_;
  c10::Device device_;
};

// The pipeline of a command that generates: the run's trained models, or with
// --random-weights (add_random_weights_option) every model at random weights of the
// config's sizes, its text artifacts in a scratch folder instead of a user's run
// directory (latency checks and soaks; the motion is noise).
void add_random_weights_option(cxxopts::Options& options);

class GeneratorContext {
 public:
  explicit GeneratorContext(const cxxopts::ParseResult& args);
  ~GeneratorContext();
  const CommandContext& context() const { return *context_; }
  const train::RunConfig& config() const { return context_->config(); }
  pipeline::TextToMotion& generator() { return *generator_; }

 private:
  std::optional<ScratchDirectory> scratch_;
  std::optional<CommandContext> context_;
  std::unique_ptr<pipeline::TextToMotion> generator_;
};

}  // namespace ms::cli
