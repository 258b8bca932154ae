#include "src/experiment/slurm.h"

#include <fmt/format.h>

#include <functional>
#include <map>
#include <set>
#include <sstream>

#include "src/util/files.h"

namespace ms::experiment {

namespace fs = std::filesystem;

std::string shell_quote(const std::string& word) {
  std::string out = "'";
  for (char c : word) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

namespace {

// What a job does, shared by the same stage or protocol of every variant and seed:
// "tokenizer", "eval-t2m", "data", ...
std::string job_kind(const Job& job) { return job.id.substr(job.id.rfind('/') + 1); }

// The shell lines of one job: its links, its commands, then its stamp (atomically).
std::string job_lines(const Job& job, const fs::path& binary) {
  std::ostringstream s;
  for (const auto& [link, target] : job.links)
    s << "[ -L " << shell_quote(link.string()) << " ] || { mkdir -p " << shell_quote(link.parent_path().string())
      << " && ln -s " << shell_quote(target.string()) << " " << shell_quote(link.string()) << "; }\n";
  for (const auto& command : job.commands) {
    // Training runs as one rank per task of the allocation (one with the default
    // options); everything else runs once, on the batch host.
    if (!command.empty() && command[0] == "train") s << "srun --kill-on-bad-exit=1 ";
    s << shell_quote(binary.string());
    for (const auto& word : command) s << " " << shell_quote(word);
    s << "\n";
  }
  s << "mkdir -p " << shell_quote(job.stamp.parent_path().string()) << "\nprintf '%s' " << shell_quote(stamp_text(job))
    << " > " << shell_quote(job.stamp.string() + ".tmp") << " && mv " << shell_quote(job.stamp.string() + ".tmp")
    << " " << shell_quote(job.stamp.string()) << "\n";
  return s.str();
}

}  // namespace

fs::path write_slurm(const Sweep& sweep, const std::vector<Job>& jobs, const fs::path& binary, const fs::path& dir) {
  fs::create_directories(dir / "logs");
  const fs::path cwd = fs::current_path();

  // One submission per kind of job not done (an array when it has several), after the
  // kinds its jobs wait for: no job waits for a job of its own kind.
  std::map<std::string, std::vector<size_t>> members;
  std::map<std::string, std::set<std::string>> needs;
  for (size_t i = 0; i < jobs.size(); ++i) {
    if (jobs[i].state == Job::State::kDone) continue;
    const std::string kind = job_kind(jobs[i]);
    members[kind].push_back(i);
    for (size_t a : jobs[i].after)
      if (jobs[a].state != Job::State::kDone) needs[kind].insert(job_kind(jobs[a]));
  }
  std::vector<std::string> kinds;  // in dependency order
  std::set<std::string> placed;
  const std::function<void(const std::string&)> place = [&](const std::string& kind) {
    if (placed.count(kind)) return;
    placed.insert(kind);
    for (const auto& need : needs[kind]) place(need);
    kinds.push_back(kind);
  };
  for (size_t i = 0; i < jobs.size(); ++i)
    if (jobs[i].state != Job::State::kDone) place(job_kind(jobs[i]));
  std::map<std::string, size_t> submission;  // kind -> its position in submit.sh
  for (size_t k = 0; k < kinds.size(); ++k) submission[kinds[k]] = k;

  std::ostringstream submit;
  submit << "#!/usr/bin/env bash\n# Submits the jobs of " << sweep.file.string()
         << " that are not done, each kind of job as one array after the arrays it needs (written by motionstream "
            "sweep --backend slurm).\n"
         << "set -euo pipefail\ncd " << shell_quote(cwd.string()) << "\n";
  for (size_t k = 0; k < kinds.size(); ++k) {
    const std::vector<size_t>& tasks = members[kinds[k]];
    const bool array = tasks.size() > 1;
    const fs::path script = fs::absolute(dir / fmt::format("{:02d}_{}.sbatch", k, kinds[k]));
    std::ostringstream s;
    s << "#!/usr/bin/env bash\n"
      << "#SBATCH --job-name=" << shell_quote("ms-" + sweep.name + "-" + kinds[k]) << "\n"
      << "#SBATCH --output=" << shell_quote(fs::absolute(dir / "logs").string() + (array ? "/%x.%A_%a.log" : "/%x.%j.log"))
      << "\n#SBATCH --open-mode=append\n#SBATCH --requeue\n";
    if (array) s << "#SBATCH --array=0-" << tasks.size() - 1 << "\n";
    for (const auto& option : sweep.slurm_options) s << "#SBATCH " << option << "\n";
    s << "set -euo pipefail\ncd " << shell_quote(cwd.string()) << "\nexport OMP_WAIT_POLICY=PASSIVE\n"
      << "# Rank 0's store port, one per job on a shared first node.\n"
      << "export MASTER_PORT=$((20000 + ${SLURM_JOB_ID:-0} % 20000))\n";
    if (!array) {
      s << "# " << jobs[tasks[0]].id << "\n" << job_lines(jobs[tasks[0]], binary);
    } else {
      s << "case \"$SLURM_ARRAY_TASK_ID\" in\n";
      for (size_t t = 0; t < tasks.size(); ++t) s << t << ")  # " << jobs[tasks[t]].id << "\n" << job_lines(jobs[tasks[t]], binary) << ";;\n";
      s << "*) echo \"no task $SLURM_ARRAY_TASK_ID in " << script.filename().string() << "\" >&2; exit 2;;\nesac\n";
    }
    write_file_atomic(script, [&](std::ostream& out) { out << s.str(); });

    std::string dependency;  // afterok on an array: all of its tasks
    for (const auto& need : needs[kinds[k]]) dependency += ":$job" + std::to_string(submission.at(need));
    submit << "job" << k << "=$(sbatch --parsable" << (dependency.empty() ? "" : " --dependency=afterok" + dependency)
           << " " << shell_quote(script.string()) << ")\necho \"submitted " << kinds[k] << " (" << tasks.size()
           << (tasks.size() == 1 ? " job" : " tasks") << ") as $job" << k << "\"\n";
  }
  const fs::path submit_path = dir / "submit.sh";
  write_file_atomic(submit_path, [&](std::ostream& out) { out << submit.str(); });
  fs::permissions(submit_path, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
  return submit_path;
}

}  // namespace ms::experiment
