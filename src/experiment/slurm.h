// The SLURM backend: one sbatch script per kind of job not done (a stage or a protocol),
// a job array over the variants and seeds that run it (the task runs one job's links,
// commands and stamp); `--requeue` so a preempted task is started again, where the
// training stages resume from their checkpoints (the trainer checkpoints on SIGTERM);
// and a submit script that submits them in dependency order with
// --dependency=afterok on the arrays each waits for. Scripts run from the directory the
// sweep was planned in. Training commands run under `srun`, one rank per task, so a sweep
// whose `slurm` options ask for several tasks (--nodes, --ntasks-per-node, --gpus-per-task)
// trains data-parallel (scripts/train_multinode.sbatch is the same for one stage by hand).
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "src/experiment/plan.h"

namespace ms::experiment {

// Writes <dir>/NN_<kind>.sbatch (with the sweep file's `slurm` options as #SBATCH
// lines) and <dir>/submit.sh; returns the submit script.
std::filesystem::path write_slurm(const Sweep& sweep, const std::vector<Job>& jobs,
                                  const std::filesystem::path& binary, const std::filesystem::path& dir);

// `word` quoted for a POSIX shell.
std::string shell_quote(const std::string& word);

}  // namespace ms::experiment
