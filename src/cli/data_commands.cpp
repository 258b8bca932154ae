// `data check`, `data pack` and `bench data`: validating, packing and timing the
// loading of HumanML3D-layout datasets.
#include <fcntl.h>
#include <malloc.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "src/cli/bench_output.h"
#include "src/cli/command.h"
#include "src/data/humanml3d.h"
#include "src/data/packed.h"
#include "src/data/random_humanml3d.h"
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

// A temporary folder removed on every way out, even on errors.
class TemporaryFolder {
 public:
  TemporaryFolder() : path_(fs::temp_directory_path() / ("motionstream_bench_data_" + std::to_string(::getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TemporaryFolder() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// Drops the (clean, already fsync'ed) pages of `path`, or of every file under it,
// from the page cache, so the next load reads from the disk: a cold-cache timing
// without root rights. Best effort: a file that cannot be opened stays cached.
void evict_from_page_cache(const fs::path& path) {
  const auto evict = [](const fs::path& file) {
    const int fd = ::open(file.c_str(), O_RDONLY);
    if (fd < 0) return;
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
    ::close(fd);
  };
  if (!fs::is_directory(path)) return evict(path);
  for (const auto& entry : fs::recursive_directory_iterator(path))
    if (entry.is_regular_file()) evict(entry.path());
}

// Seconds one load takes, the dataset discarded.
template <typename Load>
double time_load(Load&& load) {
  const auto start = std::chrono::steady_clock::now();
  load();
  return seconds_since(start);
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

  // Keep freed memory in the process (no trimming, no per-clip mmap): otherwise the
  // timings mostly measure first-touch page faults, and which loader gets recycled
  // memory depends on allocation order rather than on the file format.
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);
  ::mallopt(M_TRIM_THRESHOLD, INT32_MAX);

  TemporaryFolder scratch;
  const fs::path folder = scratch.path() / "HumanML3D";
  const fs::path packed = scratch.path() / "humanml3d.h5";
  auto start = std::chrono::steady_clock::now();
  const auto summary = data::write_random_humanml3d(folder, spec);
  const double write_s = seconds_since(start);

  // Cold loads first, each into fresh memory with the other dataset held; then warm
  // loads with both freed, so the two formats meet the same allocator state twice.
  double folder_cold_s = 0, packed_cold_s = 0, pack_s = 0;
  {
    evict_from_page_cache(folder);
    start = std::chrono::steady_clock::now();
    const auto from_folder = data::load_humanml3d(folder);
    folder_cold_s = seconds_since(start);
    start = std::chrono::steady_clock::now();
    data::pack_dataset(from_folder, packed);
    pack_s = seconds_since(start);
    evict_from_page_cache(packed);
    start = std::chrono::steady_clock::now();
    const auto from_packed = data::load_packed(packed);
    packed_cold_s = seconds_since(start);
    if (auto difference = data::first_difference(from_folder, from_packed); !difference.empty())
      throw DataError("bench data: packed file differs from the folder: " + difference);
  }
  const double folder_s = time_load([&] { data::load_humanml3d(folder); });
  const double packed_s = time_load([&] { data::load_packed(packed); });

  const nlohmann::json result = {{"clips", summary.clips},
                                 {"captions", summary.captions},
                                 {"frames", summary.frames},
                                 {"packed_bytes", static_cast<int64_t>(fs::file_size(packed))},
                                 {"write_folder_s", write_s},
                                 {"pack_s", pack_s},
                                 {"load_folder_s", folder_s},
                                 {"load_packed_s", packed_s},
                                 {"folder_over_packed", folder_s / packed_s},
                                 {"load_folder_cold_s", folder_cold_s},
                                 {"load_packed_cold_s", packed_cold_s},
                                 {"folder_over_packed_cold", folder_cold_s / packed_cold_s}};
  std::cout << std::fixed << std::setprecision(3) << "bench data: " << summary.clips << " clips, "
            << summary.captions << " captions, " << summary.frames << " frames\n"
            << "               warm cache   cold cache\n"
            << "  load folder  " << std::setw(8) << folder_s << " s   " << std::setw(8) << folder_cold_s << " s\n"
            << "  load packed  " << std::setw(8) << packed_s << " s   " << std::setw(8) << packed_cold_s << " s\n"
            << "  ratio        " << std::setw(8) << folder_s / packed_s << "x   " << std::setw(8)
            << folder_cold_s / packed_cold_s << "x   (folder / packed)\n"
            << "  (write folder " << write_s << " s, pack " << pack_s << " s, file "
            << fs::file_size(packed) / 1e6 << " MB)" << std::endl;
  save_json_if_asked(result, args);
  return 0;
}

const CommandRegistration check_command("data check", "List every problem in a HumanML3D folder", run_check);
const CommandRegistration pack_command("data pack", "Pack a HumanML3D folder into one HDF5 file", run_pack);
const CommandRegistration bench_command("bench data", "Time loading a HumanML3D-sized folder vs packed file",
                                        run_bench);

}  // namespace
}  // namespace ms::cli
