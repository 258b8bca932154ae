// motionstream stream: instructions (one per line, `text` or `text | seconds`) -> one
// continuous motion, with per-segment latency, written as features, joints, BVH and an
// HTML viewer.
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <fstream>
#include <iostream>

#include "src/cli/command_context.h"
#include "src/export/bvh.h"
#include "src/export/html_viewer.h"
#include "src/stream/motion_stream.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"

namespace ms::cli {
namespace {

int run_stream(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Stream a motion from text instructions, one per line: `text` or `text | seconds`. "
                           "Writes DIR/motion.npy, joints.npy, motion.bvh, motion.html and timing.json.");
  add_config_options(options);
  options.add_options()("prompts", "Instruction file, or - for standard input",
                        cxxopts::value<std::string>()->default_value("-"))(
      "out", "Output folder", cxxopts::value<std::string>()->default_value("stream_out"));
  auto args = parse_or_throw(options, argc, argv);
  const std::string prompts = args["prompts"].as<std::string>();
  const std::filesystem::path out = args["out"].as<std::string>();
  std::ifstream file;
  if (prompts != "-") {
    file.open(prompts);
    if (!file) throw DataError(prompts + ": cannot open the instruction file");
  }
  const CommandContext context(args);
  const config::Config& c = context.config();
  pipeline::TextToMotion generator(c, context.device());

  stream::Recording recording;
  stream::MotionStream motion_stream(generator, {}, [&](const stream::FrameChunk& chunk) { recording.append(chunk); });
  if (prompts == "-")
    stream::stream_lines(motion_stream, std::cin, "stdin", false);
  else
    stream::stream_lines(motion_stream, file, prompts, true);

  nlohmann::json timing = nlohmann::json::array();
  for (size_t i = 0; i < motion_stream.timings().size(); ++i) {
    const auto& t = motion_stream.timings()[i];
    std::cout << fmt::format("segment {:2d}  {:5.2f} s of motion  first frame {:6.3f} s  last frame {:6.3f} s  {}\n", i,
                             static_cast<double>(t.frames) / c.data.fps, t.to_first_frame_s, t.to_last_frame_s, t.text);
    timing.push_back({{"text", t.text}, {"frames", t.frames}, {"to_first_frame_s", t.to_first_frame_s},
                      {"to_last_frame_s", t.to_last_frame_s}});
  }
  write_npy<float>(out / "motion.npy", {recording.features.rows(), motion::kFeatureDim}, recording.features.data());
  write_npy<float>(out / "joints.npy", {recording.joints.rows(), motion::kJoints, 3}, recording.joints.data());
  exporter::write_bvh(out / "motion.bvh", recording.joints, c.data.fps);
  exporter::write_html_viewer(out / "motion.html", recording.joints, c.data.fps, recording.segments, "motionstream");
  write_file_atomic(out / "timing.json", [&](std::ostream& s) { s << timing.dump(2) << "\n"; });
  std::cout << "wrote " << (out / "motion.html").string() << " (" << recording.features.rows() << " frames, "
            << recording.segments.size() << " segments) and motion.npy, joints.npy, motion.bvh, timing.json\n";
  return 0;
}

const CommandRegistration registration("stream", "Stream one continuous motion from text instructions",
                                       run_stream);

}  // namespace
}  // namespace ms::cli
