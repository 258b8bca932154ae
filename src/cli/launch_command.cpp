// `motionstream launch --nproc N -- COMMAND ...`: N local processes of one
// data-parallel job (single-node runs and tests), with the variables torchrun sets.
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <iostream>
#include <map>
#include <thread>

#include "src/cli/command.h"
#include "src/util/error.h"
#include "src/util/ports.h"

extern char** environ;

namespace ms::cli {
namespace {

int run_launch(int argc, char** argv) {
  int split = 1;
  while (split < argc && std::strcmp(argv[split], "--") != 0) ++split;
  cxxopts::Options options(argv[0], "Starts N local processes of one data-parallel job: launch --nproc N -- COMMAND ...");
  options.add_options()("nproc", "Processes", cxxopts::value<int>()->default_value("2"))(
      "master-port", "Rank 0's TCP store port (default: a free one)", cxxopts::value<int>())(
      "grace", "Seconds the others get to stop after one fails, before SIGKILL",
      cxxopts::value<int>()->default_value("30"));
  const auto args = parse_or_throw(options, split, argv);
  if (split + 1 >= argc) throw UsageError("launch: give the command after --, e.g. launch --nproc 2 -- motionstream train mask");
  const int nproc = args["nproc"].as<int>();
  if (nproc < 1) throw UsageError("--nproc must be at least 1");
  const int port = args.count("master-port") ? args["master-port"].as<int>() : free_local_port();

  std::vector<char*> command(argv + split + 1, argv + argc);
  command.push_back(nullptr);
  std::map<pid_t, int> ranks;
  for (int rank = 0; rank < nproc; ++rank) {
    std::vector<std::string> env;
    for (char** e = environ; *e; ++e) {
      const std::string entry = *e;
      const std::string name = entry.substr(0, entry.find('='));
      if (name != "RANK" && name != "WORLD_SIZE" && name != "LOCAL_RANK" && name != "MASTER_ADDR" && name != "MASTER_PORT")
        env.push_back(entry);
    }
    for (const auto& [name, value] : std::vector<std::pair<std::string, std::string>>{
             {"RANK", std::to_string(rank)}, {"WORLD_SIZE", std::to_string(nproc)}, {"LOCAL_RANK", std::to_string(rank)},
             {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", std::to_string(port)}})
      env.push_back(name + "=" + value);
    std::vector<char*> envp;
    for (auto& e : env) envp.push_back(e.data());
    envp.push_back(nullptr);
    pid_t pid = 0;
    if (posix_spawnp(&pid, command[0], nullptr, nullptr, command.data(), envp.data()) != 0)
      throw UsageError(std::string("launch: cannot start '") + command[0] + "'");
    ranks[pid] = rank;
  }
  // The first rank to fail decides the exit code; the others are stopped (SIGTERM:
  // trainers checkpoint and exit), then killed after the grace period.
  int exit_code = 0;
  auto deadline = std::chrono::steady_clock::time_point::max();
  while (!ranks.empty()) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid > 0 && ranks.count(pid)) {
      const int rank = ranks[pid];
      ranks.erase(pid);
      const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      if (code != 0 && exit_code == 0) {
        exit_code = code;
        std::cerr << "launch: rank " << rank << " failed ("
                  << (WIFEXITED(status) ? "exit code " + std::to_string(code) : "signal " + std::to_string(WTERMSIG(status)))
                  << "); stopping the other ranks" << std::endl;
        for (const auto& [other, r] : ranks) ::kill(other, SIGTERM);
        deadline = std::chrono::steady_clock::now() + std::chrono::seconds(args["grace"].as<int>());
      }
      continue;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      for (const auto& [other, r] : ranks) ::kill(other, SIGKILL);
      deadline = std::chrono::steady_clock::time_point::max();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return exit_code;
}

const CommandRegistration launch_command("launch", "Start N local processes of one data-parallel job", run_launch);

}  // namespace
}  // namespace ms::cli
