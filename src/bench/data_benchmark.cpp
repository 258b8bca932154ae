#include "src/bench/data_benchmark.h"

#include <fcntl.h>
#include <malloc.h>
#include <unistd.h>

#include <chrono>
#include <climits>
#include <filesystem>

#include "src/data/humanml3d.h"
#include "src/data/packed.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/stopwatch.h"

namespace ms::bench {
namespace {

namespace fs = std::filesystem;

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

}  // namespace

nlohmann::json benchmark_data_loading(const data::RandomFolderSpec& spec) {
  // Keep freed memory in the process (no trimming, no per-clip mmap): otherwise the
  // timings mostly measure first-touch page faults, and which loader gets recycled
  // memory depends on allocation order rather than on the file format.
  ::mallopt(M_MMAP_THRESHOLD, 32 << 20);
  ::mallopt(M_TRIM_THRESHOLD, INT32_MAX);

  const ScratchDirectory scratch("motionstream_bench_data");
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
  return {{"clips", summary.clips},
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
}

}  // namespace ms::bench
