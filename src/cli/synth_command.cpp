// motionstream synth: write the procedural synthetic dataset (src/synth/).
#include <chrono>
#include <cstdio>
#include <iostream>

#include "src/cli/command.h"
#include "src/synth/dataset_writer.h"
#include "src/synth/families.h"
#include "src/util/error.h"

namespace ms::cli {
namespace {

constexpr int64_t kMaxClips = 999999;  // ids are six digits, like HumanML3D's
constexpr int64_t kMaxSequences = 1000000;

int64_t in_range(const cxxopts::ParseResult& args, const std::string& name, int64_t low, int64_t high) {
  const int64_t value = args[name].as<int64_t>();
  if (value < low || value > high)
    throw UsageError("--" + name + " must be between " + std::to_string(low) + " and " + std::to_string(high) +
                     ", got " + std::to_string(value));
  return value;
}

int run_synth(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Write a synthetic text-motion dataset in HumanML3D layout (clips, captions, splits, "
                           "Mean/Std) plus BABEL-style composition sequences.");
  options.add_options()("out", "Output folder (empty, new, or a previous synthetic dataset)",
                        cxxopts::value<std::string>())
      ("clips", "Number of single-action clips", cxxopts::value<int64_t>()->default_value("600"))
      ("sequences", "Number of multi-segment composition sequences", cxxopts::value<int64_t>()->default_value("60"))
      ("seed", "Random seed; the same seed writes byte-identical files",
       cxxopts::value<int64_t>()->default_value("1234"));
  auto args = parse_or_throw(options, argc, argv);
  synth::SynthOptions synth_options;
  const std::string out = required(args, "out");
  synth_options.clips = static_cast<int>(in_range(args, "clips", 1, kMaxClips));
  synth_options.sequences = static_cast<int>(in_range(args, "sequences", 0, kMaxSequences));
  synth_options.seed = static_cast<uint64_t>(in_range(args, "seed", 0, INT64_MAX));

  const auto start = std::chrono::steady_clock::now();
  const synth::SynthSummary summary = synth::write_dataset(out, synth_options);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("wrote %d clips (%d captions, %d frames, %zu families) and %d sequences (%d segments, %d frames) "
              "to %s in %.1f s\n",
              summary.clips, summary.captions, summary.clip_frames, synth::families().size(), summary.sequences,
              summary.segments, summary.sequence_frames, out.c_str(), seconds);
  return 0;
}

const CommandRegistration registration("synth", "Write the procedural synthetic dataset (HumanML3D + BABEL layout)",
                                       run_synth);

}  // namespace
}  // namespace ms::cli
