// Helpers shared by the tests: the real sample data (where it is, skipping without it),
// scratch folders, running the CLI binary, and one computation on one thread and on two.
#pragma once
#include <ATen/Parallel.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "train/run_config.h"
#include "src/kernels/kernel_team.h"
#include "src/kernels/kernels_built.h"  // generated: MS_HAVE_KERNELS
#include "src/util/files.h"

namespace ms::test {

#if MS_HAVE_KERNELS
// Hands tiny kernels to the open kernel team until one runs on a thread other than the
// caller's; false where none did. The caller runs the chunks of a thread that is off
// its core (src/kernels/kernel_team.h), and a thread just woken from OpenMP's sleep can
// sit on the caller's core for milliseconds.
inline bool a_second_thread_serves_the_team() {
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<bool> served{false};
  for (int attempt = 0; attempt < 200000 && !served; ++attempt)
    kernels::kernel_parallel_for(0, 2, 1, [&](int64_t, int64_t) {
      if (std::this_thread::get_id() != caller) served = true;
    });
  return served;
}
#endif

// How on_one_then_two_threads runs f the second time: with two threads, or also inside a
// kernel team whose second thread is running, for work made of few-row kernels (bfloat16
// inference; LibTorch's own operators then run on the caller alone).
enum class TwoThreads { kAsTheyCome, kOnARunningKernelTeam };

// f() with one LibTorch intra-op thread, then with two: both results. The thread count is
// restored afterwards, also when f throws.
template <typename F>
auto on_one_then_two_threads(const F& f, [[maybe_unused]] TwoThreads how = TwoThreads::kAsTheyCome) {
  struct Restore {
    int threads = at::get_num_threads();
    ~Restore() { at::set_num_threads(threads); }
  } restore;
  at::set_num_threads(1);
  auto one = f();
  at::set_num_threads(2);
  decltype(one) two;
#if MS_HAVE_KERNELS
  if (how == TwoThreads::kOnARunningKernelTeam && kernels::kernels_split_over_threads())
    kernels::run_with_kernel_team([&] {
      EXPECT_TRUE(a_second_thread_serves_the_team());
      two = f();
    });
  else
#endif
    two = f();
  return std::make_pair(std::move(one), std::move(two));
}

// The folder holding the test binary (the build directory).
inline std::filesystem::path build_dir() {
  return std::filesystem::read_symlink("/proc/self/exe").parent_path();
}

// The repository: $MS_SOURCE_DIR (ctest sets it), else the build directory's parent.
// Paths are not compiled in, so every clone shares ccache hits.
inline std::filesystem::path source_dir() {
  if (const char* env = std::getenv("MS_SOURCE_DIR"); env && *env) return env;
  return build_dir().parent_path();
}

// The motionstream binary: $MS_BINARY, else the one beside the test binary.
inline std::string binary_path() {
  if (const char* env = std::getenv("MS_BINARY"); env && *env) return env;
  return (build_dir() / "motionstream").string();
}

// The real sample data (docs/install.md, "Sample data for the tests"): the folder
// $MS_SHARED_DATA names, else shared/data beside the clone; it holds SOURCES.md. A test
// reading it starts with MS_SAMPLE_DATA_OR_SKIP, naming the files it reads.
inline std::filesystem::path sample_data_dir() {
  if (const char* env = std::getenv("MS_SHARED_DATA"); env && *env) return env;
  return (source_dir() / ".." / "shared" / "data").lexically_normal();
}

// What is missing for a test reading `files` (paths inside sample_data_dir()) and how to
// get it; "" when nothing is.
inline std::string missing_sample_data(const std::vector<std::string>& files) {
  namespace fs = std::filesystem;
  const fs::path dir = sample_data_dir();
  const std::string how_to_get_it =
      "; get it with scripts/fetch_sample_data.sh, or set MS_SHARED_DATA to a folder holding it (docs/install.md)";
  if (!fs::exists(dir / "SOURCES.md")) {
    const char* env = std::getenv("MS_SHARED_DATA");
    return "no sample data: " + dir.string() + (env && *env ? " ($MS_SHARED_DATA)" : " (shared/data beside the clone)") +
           (fs::is_directory(dir) ? " holds no SOURCES.md" : " does not exist") + how_to_get_it;
  }
  std::string missing;
  for (const auto& file : files)
    if (!fs::exists(dir / file)) missing += (missing.empty() ? "" : ", ") + file;
  if (missing.empty()) return "";
  return "sample data incomplete: " + dir.string() + " lacks " + missing + how_to_get_it;
}

// MS_REQUIRE_SAMPLE_DATA=1 (CI sets it): missing sample data fails the tests reading it
// instead of skipping them, so a run without the data cannot pass unnoticed.
inline bool sample_data_required() {
  const char* env = std::getenv("MS_REQUIRE_SAMPLE_DATA");
  return env && std::string(env) == "1";
}

// In a test (or a fixture's SetUp), before it reads the sample-data files named: unless
// they are all there, skips the test, or fails it where sample data is required, saying
// what is missing. Skipping returns from the current function, so this cannot sit in a
// helper the test calls.
#define MS_SAMPLE_DATA_OR_SKIP(...)                                                       \
  do {                                                                                    \
    if (const std::string ms_missing = ::ms::test::missing_sample_data({__VA_ARGS__});    \
        !ms_missing.empty()) {                                                            \
      if (::ms::test::sample_data_required()) GTEST_FAIL() << ms_missing;                 \
      GTEST_SKIP() << ms_missing;                                                         \
    }                                                                                     \
  } while (false)

// A fresh empty directory under the system temp dir, removed at scope exit.
class ScratchDir : public ScratchDirectory {
 public:
  explicit ScratchDir(const std::string& name) : ScratchDirectory("ms_test_" + name) {}
  std::filesystem::path operator/(const std::string& s) const { return path() / s; }
};

// The embedded tiny config on the CPU with its run directory at `run_dir`, `overrides` last.
inline train::RunConfig tiny_config(const std::filesystem::path& run_dir, std::vector<std::string> overrides = {}) {
  overrides.insert(overrides.begin(), {"run_dir=" + run_dir.string(), "device=cpu"});
  return train::load_config("", overrides).config;
}

struct CommandResult {
  int exit_code;
  std::string output;  // stdout and stderr together
};

// Runs the motionstream binary with `args` (a shell-quoted string), through `launcher`
// where given (an `env ...` command changing its environment).
inline CommandResult run_cli(const std::string& args, const std::string& launcher = "") {
  std::string cmd = (launcher.empty() ? "" : launcher + " ") + binary_path() + " " + args + " 2>&1";
  CommandResult r{0, {}};
  FILE* pipe = popen(cmd.c_str(), "r");
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, pipe)) > 0) r.output.append(buf, n);
  int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

using Variables = std::vector<std::pair<std::string, std::string>>;

// Starts `args` with this environment plus `variables`; returns its pid.
inline pid_t spawn(std::vector<std::string> args, const Variables& variables = {}) {
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) env.emplace_back(*e);
  for (const auto& [name, value] : variables) env.push_back(name + "=" + value);
  std::vector<char*> argv, envp;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  pid_t pid = 0;
  EXPECT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), envp.data()), 0);
  return pid;
}

// The motionstream binary started in the background with `args` (shell-quoted), its
// output going to `log`; returns its pid (waitpid gives its exit status).
inline pid_t start_cli(const std::string& args, const std::filesystem::path& log, const Variables& variables = {}) {
  return spawn({"/bin/sh", "-c", "exec " + binary_path() + " " + args + " > '" + log.string() + "' 2>&1"}, variables);
}

}  // namespace ms::test
