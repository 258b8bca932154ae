// motionstream stream: instructions (one per line, `text` or `text | seconds`) -> one
// continuous motion, with per-segment latency, written as features, joints, BVH and an
// HTML viewer.
#include <fmt/format.h>

#include <fstream>
#include <iostream>

#include "src/cli/command_context.h"
#include "src/stream/motion_stream.h"
#include "src/stream/stream_files.h"
#include "src/util/error.h"

namespace ms::cli {
namespace {

int run_stream(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Stream a motion from text instructions, one per line: `text` or `text | seconds`. "
                           "Writes DIR/motion.npy, joints.npy, motion.bvh, motion.html and timing.json; the first "
                           "three grow as DIR/*.partial while the stream runs.");
  add_config_options(options);
  options.add_options()("prompts", "Instruction file, or - for standard input",
                        cxxopts::value<std::string>()->default_value("-"))(
      "out", "Output folder", cxxopts::value<std::string>()->default_value("stream_out"))(
      "viewer-seconds", "motion.html shows the last this many seconds of a longer stream",
      cxxopts::value<double>()->default_value("600"));
  add_random_weights_option(options);
  auto args = parse_or_throw(options, argc, argv);
  const std::string prompts = args["prompts"].as<std::string>();
  const std::filesystem::path out = args["out"].as<std::string>();
  const double viewer_seconds = args["viewer-seconds"].as<double>();
  if (!(viewer_seconds > 0) || viewer_seconds > 86400)
    throw UsageError("--viewer-seconds: " + std::to_string(viewer_seconds) + " is not in (0, 86400]");
  std::ifstream file;
  if (prompts != "-") {
    file.open(prompts);
    if (!file) throw DataError(prompts + ": cannot open the instruction file");
  }
  GeneratorContext pipeline(args);
  const train::RunConfig& c = pipeline.config();

  stream::StreamFiles files(out, c.data.fps, viewer_seconds);
  stream::StreamOptions stream_options;
  int64_t segment = 0;
  stream_options.on_segment = [&](const stream::SegmentTiming& t) {
    std::cout << fmt::format("segment {:2d}  {:5.2f} s of motion  first frame {:6.3f} s  last frame {:6.3f} s  {}\n",
                             segment++, static_cast<double>(t.frames) / c.data.fps, t.to_first_frame_s,
                             t.to_last_frame_s, t.text)
              << std::flush;
  };
  stream::MotionStream motion_stream(pipeline.generator(), stream_options, [&](const stream::FrameChunk& chunk) { files.add(chunk); });
  if (prompts == "-")
    stream::stream_lines(motion_stream, std::cin, "stdin", false);
  else
    stream::stream_lines(motion_stream, file, prompts, true);
  files.finish(motion_stream.timings());
  std::cout << "wrote " << (out / "motion.html").string() << " (" << files.frames() << " frames, " << files.segments()
            << " segments";
  if (files.viewer_frames() < files.frames())
    std::cout << "; the viewer shows the last " << files.viewer_frames() << " frames";
  std::cout << ") and motion.npy, joints.npy, motion.bvh, timing.json\n";
  return 0;
}

const CommandRegistration registration("stream", "Stream one continuous motion from text instructions",
                                       run_stream);

}  // namespace
}  // namespace ms::cli
