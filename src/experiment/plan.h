// A sweep as jobs: each job one stage of one variant and seed (or of the whole sweep:
// the synthetic data and the evaluator), its motionstream command lines, the jobs it
// waits for, and whether it is already done. Every stage is a pure function of its
// resolved config and its inputs' run directories, so a finished job is skipped when
// its commands and the config they resolve to are unchanged, and a stopped sweep continues where it stopped (training
// stages resume from their checkpoints).
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "src/experiment/sweep.h"

namespace ms::experiment {

struct Job {
  std::string id;                                 // "data", "evaluator", "<variant>/seed<N>/<stage>"
  std::vector<std::vector<std::string>> commands;  // motionstream arguments, run in order
  std::string config;  // the values its commands' config resolves to, `key=value` lines ("" for the data)
  std::vector<size_t> after;                      // jobs (indices) this one waits for
  std::filesystem::path stamp;                    // written when the job succeeded
  // A stage this variant takes from the first variant: `link` (in its run directory)
  // points at `target`, made before the variant's own jobs run.
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> links;
  enum class State { kToDo, kDone } state = State::kToDo;
};

struct PlanOptions {
  std::string only;    // one variant (with the jobs it needs), "" = all
  int64_t seeds = 0;   // the first N seeds (more: the last one + 1, + 2, ...), 0 = the file's
};

// The jobs in dependency order. A job whose stamp records other commands or another
// resolved config than today's (a default or a config file changed) is a UsageError
// naming it and the first line that differs (its outputs belong to another config:
// remove them to rerun).
std::vector<Job> plan_sweep(const Sweep& sweep, const PlanOptions& options);

// The seeds a plan uses.
std::vector<int64_t> plan_seeds(const Sweep& sweep, const PlanOptions& options);

// One line per job: state, id, after, commands (for --dry-run).
std::string describe_plan(const std::vector<Job>& jobs);

// Runs the jobs not done, each after the jobs it waits for, up to `parallel` at a time,
// starting them in plan order; each command is a child process of `binary`; makes the
// links first; writes each stamp. Each job runs under a lock (<stamp>.lock), so sweeps
// sharing a run root run it once: a job another sweep is running is passed over for
// other ready work, waited for when there is none, then skipped. A failing command is a
// DataError naming the job, raised once the other running jobs have ended.
void run_local(std::vector<Job>& jobs, const std::filesystem::path& binary, int parallel = 1);

// The stamp file's content for `job`: its commands, one per line, then its config.
std::string stamp_text(const Job& job);

}  // namespace ms::experiment
