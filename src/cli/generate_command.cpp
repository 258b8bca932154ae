// motionstream generate: one caption -> motion, from a trained run directory.
#include <cmath>
#include <iostream>

#include "src/cli/command_context.h"
#include "src/export/bvh.h"
#include "src/export/html_viewer.h"
#include "src/motion/features.h"
#include "src/pipeline/text_to_motion.h"
#include "src/util/error.h"
#include "src/util/npy.h"

namespace ms::cli {
namespace {

// x.npy -> x_joints.npy beside it.
std::filesystem::path joints_path(const std::filesystem::path& out) {
  return out.parent_path() / (out.stem().string() + "_joints.npy");
}

int run_generate(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Generate a motion for a caption. OUT.npy: features (T,263), de-normalised, HumanML3D "
                           "layout, and OUT_joints.npy (T,22,3); OUT.bvh: BVH; OUT.html: a viewer.");
  add_config_options(options);
  options.add_options()("text", "The caption", cxxopts::value<std::string>())(
      "seconds", "Length in seconds (default: the length estimator's choice)", cxxopts::value<double>())(
      "seed", "Seed of the sampling", cxxopts::value<int64_t>()->default_value("0"))(
      "out", "Output: .npy, .bvh or .html", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  const std::string text = required(args, "text");
  const std::filesystem::path out = required(args, "out");
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) throw UsageError("--text: the caption is empty");
  const std::string format = out.extension().string();
  if (format != ".npy" && format != ".bvh" && format != ".html")
    throw UsageError("--out: '" + out.string() + "' must end in .npy, .bvh or .html");
  const CommandContext context(args, {"seed=" + std::to_string(args["seed"].as<int64_t>())});
  const train::RunConfig& c = context.config();
  const bool fixed_length = args.count("seconds") > 0;
  const int64_t per_token = c.tokenizer.frames_per_token();
  if (fixed_length) {
    const double seconds = args["seconds"].as<double>();
    const double shortest = static_cast<double>(2 * per_token) / c.data.fps;
    const double longest = static_cast<double>(c.data.max_frames / per_token * per_token) / c.data.fps;
    if (!(seconds >= shortest && seconds <= longest))
      throw UsageError("--seconds: " + std::to_string(seconds) + " is outside [" + std::to_string(shortest) + ", " +
                       std::to_string(longest) + "] (2 tokens .. data.max_frames at data.fps)");
  }
  pipeline::TextToMotion generator(train::text_to_motion_options(c), context.device());
  const torch::Tensor lengths = fixed_length
                                    ? torch::full({1}, generator.tokens_for(args["seconds"].as<double>()), torch::kInt64)
                                    : generator.estimate_tokens({text});
  const motion::FeatureMatrix features = generator.generate({text}, lengths).front();
  const motion::JointMatrix joints = motion::recover_joints(features);
  if (format == ".npy") {
    write_npy<float>(out, {features.rows(), motion::kFeatureDim}, features.data());
    write_npy<float>(joints_path(out), {joints.rows(), motion::kJoints, 3}, joints.data());
  } else if (format == ".bvh") {
    exporter::write_bvh(out, joints, c.data.fps);
  } else {
    exporter::write_html_viewer(out, joints, c.data.fps, {{text, 0, joints.rows()}}, text);
  }
  std::cout << "wrote " << out.string() << (format == ".npy" ? " and " + joints_path(out).string() : "") << " ("
            << features.rows() << " frames, " << static_cast<double>(features.rows()) / c.data.fps << " s)\n";
  return 0;
}

const CommandRegistration registration("generate", "Generate a motion for a caption (trained run directory)",
                                       run_generate);

}  // namespace
}  // namespace ms::cli
