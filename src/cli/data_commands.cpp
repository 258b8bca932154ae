// `data check`, `data pack` and `bench data`: validating and packing HumanML3D-layout
// datasets, and timing their loading (src/bench/data_benchmark.h).
#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "src/bench/data_benchmark.h"
#include "src/cli/bench_output.h"
#include "src/cli/command.h"
#include "src/data/humanml3d.h"
#include "src/data/packed.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/stopwatch.h"

namespace ms::cli {
namespace {
namespace fs = std::filesystem;

void add_dataset_options(cxxopts::Options& options) {
  options.add_options()("root", "HumanML3D folder (new_joint_vecs/, texts/, <split>.txt, Mean.npy, Std.npy)",
                        cxxopts::value<std::string>())(
      "splits", "Comma-separated split files to read", cxxopts::value<std::string>()->default_value("train,val,test"));
}

data::DataOptions dataset_options(const cxxopts::ParseResult& args) {
  data::DataOptions options;
  options.splits.clear();
  std::stringstream list(args["splits"].as<std::string>());
  for (std::string name; std::getline(list, name, ',');) options.splits.push_back(name);
  if (args.count("on-bad-clip"))
    options.on_bad_clip = data::parse_bad_clip_policy(args["on-bad-clip"].as<std::string>(), "--on-bad-clip");
  data::validate(options);
  return options;
}

int run_check(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Lists every problem in a HumanML3D folder, one a line (exit 1 if any)");
  add_dataset_options(options);
  const auto args = parse_or_throw(options, argc, argv);
  const fs::path root = required(args, "root");
  const auto problems = data::check_humanml3d(root, dataset_options(args));
  for (const auto& problem : problems) std::cout << problem.to_string() << "\n";
  if (problems.empty()) {
    std::cout << "data check: no problems in " << root.string() << std::endl;
    return 0;
  }
  std::cout << "data check: " << problems.size() << " problem(s) in " << root.string() << std::endl;
  return kExitData;
}

int run_pack(int argc, char** argv) {
  cxxopts::Options options(argv[0], "Packs a HumanML3D folder into one HDF5 file");
  add_dataset_options(options);
  options.add_options()("out", "Output .h5 file", cxxopts::value<std::string>())(
      "on-bad-clip", "fail or skip", cxxopts::value<std::string>()->default_value("fail"));
  const auto args = parse_or_throw(options, argc, argv);
  const fs::path root = required(args, "root");
  const fs::path out = required(args, "out");
  const auto data_options = dataset_options(args);
  const auto start = std::chrono::steady_clock::now();
  const auto dataset = data::load_humanml3d(root, data_options);
  data::pack_dataset(dataset, out);
  std::cout << "packed " << dataset.clips.size() << " clips, " << dataset.frame_count() << " frames, "
            << dataset.caption_count() << " captions (" << dataset.skipped.size() << " skipped) into "
            << out.string() << " in " << std::fixed << std::setprecision(2) << seconds_since(start) << " s"
            << std::endl;
  return 0;
}

int run_bench(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Times loading a HumanML3D-sized random folder vs its packed HDF5 file");
  options.add_options()("clips", "Clips to generate", cxxopts::value<int>()->default_value("14616"))(
      "captions-per-clip", "Captions per clip", cxxopts::value<int>()->default_value("3"))(
      "json", "Also write the results to this JSON file", cxxopts::value<std::string>());
  const auto args = parse_or_throw(options, argc, argv);
  data::RandomFolderSpec spec;
  spec.clips = args["clips"].as<int>();
  spec.captions_per_clip = args["captions-per-clip"].as<int>();
  const nlohmann::json result = bench::benchmark_data_loading(spec);
  const auto value = [&](const char* key) { return result.at(key).get<double>(); };
  const double folder_s = value("load_folder_s"), packed_s = value("load_packed_s");
  const double folder_cold_s = value("load_folder_cold_s"), packed_cold_s = value("load_packed_cold_s");
  std::cout << std::fixed << std::setprecision(3) << "bench data: " << result.at("clips") << " clips, "
            << result.at("captions") << " captions, " << result.at("frames") << " frames\n"
            << "               warm cache   cold cache\n"
            << "  load folder  " << std::setw(8) << folder_s << " s   " << std::setw(8) << folder_cold_s << " s\n"
            << "  load packed  " << std::setw(8) << packed_s << " s   " << std::setw(8) << packed_cold_s << " s\n"
            << "  ratio        " << std::setw(8) << folder_s / packed_s << "x   " << std::setw(8)
            << folder_cold_s / packed_cold_s << "x   (folder / packed)\n"
            << "  (write folder " << value("write_folder_s") << " s, pack " << value("pack_s") << " s, file "
            << value("packed_bytes") / 1e6 << " MB)" << std::endl;
  save_json_if_asked(with_build_facts(result), args);
  return 0;
}

const CommandRegistration check_command("data check", "List every problem in a HumanML3D folder", run_check);
const CommandRegistration pack_command("data pack", "Pack a HumanML3D folder into one HDF5 file", run_pack);
const CommandRegistration bench_command("bench data", "Time loading a HumanML3D-sized folder vs packed file",
                                        run_bench);

}  // namespace
}  // namespace ms::cli
