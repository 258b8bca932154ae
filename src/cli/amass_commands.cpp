// `data from-amass` and `data babel`: HumanML3D and BABEL features built from AMASS
// (src/data/amass.h).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <iomanip>
#include <iostream>

#include "src/cli/command.h"
#include "src/data/amass.h"
#include "src/util/error.h"
#include "src/util/stopwatch.h"

namespace ms::cli {
namespace {
namespace fs = std::filesystem;

// Sequences done, rate and time left on stderr: one redrawn line on a terminal, else a
// plain line every 30 s (a full AMASS conversion takes hours).
class ConversionProgressLine {
 public:
  explicit ConversionProgressLine(std::string what) : what_(std::move(what)), terminal_(::isatty(2)) {}
  void operator()(const data::ConversionProgress& p) {
    const auto now = Clock::now();
    const bool last = p.done == p.total;
    if (!last && now - shown_ < (terminal_ ? std::chrono::milliseconds(250) : std::chrono::seconds(30))) return;
    shown_ = now;
    const double seconds = std::chrono::duration<double>(now - start_).count();
    const double rate = seconds > 0 ? p.done / seconds : 0;
    const double left = rate > 0 ? (p.total - p.done) / rate : 0;
    std::fprintf(stderr, "%s%s: %lld/%lld (%.2f/s, %d:%02d:%02d left) %s%s", terminal_ ? "\r\033[K" : "", what_.c_str(),
                 static_cast<long long>(p.done), static_cast<long long>(p.total), rate, static_cast<int>(left / 3600),
                 static_cast<int>(left / 60) % 60, static_cast<int>(left) % 60, p.current.c_str(),
                 terminal_ && !last ? "" : "\n");
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::string what_;
  bool terminal_;
  Clock::time_point start_ = Clock::now(), shown_{};
};

int report(const data::ConversionCounts& counts, const fs::path& out, double seconds) {
  for (const auto& problem : counts.problems) std::cerr << "skipped: " << problem << "\n";
  std::cout << "wrote " << counts.written << " clip(s) (" << counts.frames << " feature frames) to " << out.string()
            << " in " << std::fixed << std::setprecision(2) << seconds << " s; " << counts.already_done << " already there, "
            << counts.skipped_bad << " bad source(s) skipped";
  if (counts.skipped_absent) std::cout << ", " << counts.skipped_absent << " humanact12 row(s) without --humanact12";
  std::cout << std::endl;
  return 0;
}

void add_source_options(cxxopts::Options& options, const std::string& default_fps, const std::string& default_rule) {
  options.add_options()("amass", "AMASS root: the sub-dataset folders of .npz sequences", cxxopts::value<std::string>())(
      "body-models", "SMPL-H models as AMASS distributes them: DIR/{male,female,neutral}/model.npz",
      cxxopts::value<std::string>())("out", "Output folder", cxxopts::value<std::string>())(
      "fps", "Target frame rate (every int(fps / target)-th frame, as HumanML3D)",
      cxxopts::value<double>()->default_value(default_fps))(
      "on-bad-clip", "fail or skip a sequence that cannot be read or converted",
      cxxopts::value<std::string>()->default_value("fail"))(
      "gender-rule", "sequence (the model of its gender) or humanml3d (male for \"male\", else female)",
      cxxopts::value<std::string>()->default_value(default_rule));
}

// The options both commands share.
data::ConversionSource conversion_source(const cxxopts::ParseResult& args) {
  data::ConversionSource source;
  source.amass = required(args, "amass");
  source.body_models = required(args, "body-models");
  source.out = required(args, "out");
  source.fps = args["fps"].as<double>();
  if (!(source.fps > 0)) throw UsageError("--fps must be > 0");
  source.gender_rule = data::parse_gender_rule(args["gender-rule"].as<std::string>(), "--gender-rule");
  source.on_bad_clip = data::parse_bad_clip_policy(args["on-bad-clip"].as<std::string>(), "--on-bad-clip");
  return source;
}

int run_from_amass(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Builds HumanML3D's joints/, new_joints/ and new_joint_vecs/ from AMASS");
  add_source_options(options, "20", "humanml3d");
  options.add_options()("index", "HumanML3D's index.csv: its crops and names (default: every sequence whole)",
                        cxxopts::value<std::string>())(
      "humanact12", "The folder of HumanML3D's humanact12 .npy joints (pose_data/humanact12/humanact12), for those rows",
      cxxopts::value<std::string>())("mirror", "Also the mirrored M copies (left and right swapped)");
  const auto args = parse_or_throw(options, argc, argv);
  data::AmassConversion c;
  c.source = conversion_source(args);
  if (args.count("index")) c.index = args["index"].as<std::string>();
  if (args.count("humanact12")) c.humanact12 = args["humanact12"].as<std::string>();
  c.mirror = args.count("mirror") > 0;
  const auto start = std::chrono::steady_clock::now();
  ConversionProgressLine progress("from-amass");
  const auto counts = data::convert_amass(c, std::ref(progress));
  return report(counts, c.source.out, seconds_since(start));
}

int run_babel(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Builds BABEL's per-sequence features (features/<sid>.npy) from AMASS");
  add_source_options(options, "30", "sequence");
  options.add_options()("babel", "BABEL annotation files (train.json val.json ...)",
                        cxxopts::value<std::vector<std::string>>());
  options.parse_positional({"babel"});  // --babel train.json val.json
  const auto args = parse_or_throw(options, argc, argv);
  data::BabelConversion c;
  c.source = conversion_source(args);
  if (!args.count("babel")) throw UsageError("--babel: give BABEL's annotation files (train.json val.json ...)");
  for (const auto& file : args["babel"].as<std::vector<std::string>>()) c.annotations.emplace_back(file);
  const auto start = std::chrono::steady_clock::now();
  ConversionProgressLine progress("babel");
  const auto counts = data::convert_babel(c, std::ref(progress));
  return report(counts, c.source.out, seconds_since(start));
}

const CommandRegistration from_amass_command("data from-amass", "HumanML3D features from AMASS sequences",
                                             run_from_amass);
const CommandRegistration babel_command("data babel", "BABEL features from AMASS sequences", run_babel);

}  // namespace
}  // namespace ms::cli
