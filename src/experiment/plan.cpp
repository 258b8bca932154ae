#include "src/experiment/plan.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "src/util/error.h"
#include "src/util/files.h"
#include "train/run_config.h"

extern char** environ;

namespace ms::experiment {

namespace {

namespace fs = std::filesystem;

std::vector<std::string> config_arguments(const Sweep& sweep, const std::vector<std::string>& overrides) {
  std::vector<std::string> args;
  if (!sweep.config.empty()) args.insert(args.end(), {"--config", sweep.config.string()});
  for (const auto& o : overrides) args.insert(args.end(), {"--set", o});
  return args;
}

std::vector<std::string> command(std::vector<std::string> words, const std::vector<std::string>& tail) {
  words.insert(words.end(), tail.begin(), tail.end());
  return words;
}

// A command's words, joined by spaces.
std::string command_line(const std::vector<std::string>& words) {
  std::string line;
  for (size_t i = 0; i < words.size(); ++i) line += (i ? " " : "") + words[i];
  return line;
}

// The overrides a protocol's evaluation reads.
std::vector<std::string> protocol_overrides(const std::string& protocol, std::vector<std::string> overrides,
                                            const Sweep& sweep) {
  if (protocol == "composition") overrides.push_back("eval.compositions=" + (sweep.run_root / "compositions.json").string());
  return overrides;
}

// The first line where a stamp (`recorded`) and today's (`now`) differ, in words.
std::string first_difference(const std::string& recorded, const std::string& now) {
  std::istringstream a(recorded), b(now);
  for (std::string x, y;;) {
    const bool more_a = static_cast<bool>(std::getline(a, x)), more_b = static_cast<bool>(std::getline(b, y));
    if (!more_a) return "it ends where this sweep now gives `" + y + "`";  // an older stamp: commands only
    if (!more_b) return "it has `" + x + "` where this sweep now gives nothing more";
    if (x != y) return "it has `" + x + "`, this sweep now gives `" + y + "`";
  }
}

// Whether `job` has finished: its stamp exists. A stamp recording other commands or
// another config is a UsageError (the outputs belong to that config).
bool finished(const Job& job) {
  if (!fs::exists(job.stamp)) return false;
  const std::string recorded = read_file(job.stamp), now = stamp_text(job);
  if (recorded != now)
    throw UsageError("job " + job.id + ": " + job.stamp.string() + " was written for other commands or another config (" +
                     first_difference(recorded, now) +
                     "): its outputs belong to that config. Remove that stamp and the job's outputs (or choose another "
                     "run_root) to rerun it");
  return true;
}

// An exclusive lock on a job's lock file, held while it runs: sweeps that share a run
// root (the tiny tables share the full model's runs) run each job once.
class JobLock {
 public:
  // Takes the lock if it is free; with `wait`, waits for it.
  JobLock(const Job& job, bool wait) {
    fs::create_directories(job.stamp.parent_path());
    const fs::path path = job.stamp.string() + ".lock";
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);  // not inherited by the job's processes
    if (fd_ < 0) throw DataError("job " + job.id + ": cannot open its lock file " + path.string());
    if (::flock(fd_, LOCK_EX | LOCK_NB) == 0) {
      held_ = true;
    } else if (wait) {
      std::fprintf(stderr, "== sweep job %s: another sweep is running it; waiting for it to finish\n", job.id.c_str());
      while (::flock(fd_, LOCK_EX) != 0)
        if (errno != EINTR) throw DataError("job " + job.id + ": cannot lock " + path.string());
      held_ = true;
    }
  }
  ~JobLock() { ::close(fd_); }
  JobLock(const JobLock&) = delete;
  JobLock& operator=(const JobLock&) = delete;
  bool held() const { return held_; }

 private:
  int fd_ = -1;
  bool held_ = false;
};

// Makes the job's links.
void make_links(const Job& job) {
  for (const auto& [link, target] : job.links) {
    if (fs::is_symlink(link)) continue;
    if (fs::exists(link))
      throw DataError("job " + job.id + ": " + link.string() +
                      " exists and is not the link to the first variant's stage this variant shares");
    fs::create_directories(link.parent_path());
    fs::create_directory_symlink(target, link);
  }
}

// Starts one command of a job as a child process of `binary`.
pid_t start_command(const Job& job, size_t command, const fs::path& binary) {
  const std::vector<std::string>& args = job.commands[command];
  std::vector<std::string> words = args;
  words.insert(words.begin(), binary.string());
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  argv.push_back(nullptr);
  std::fprintf(stderr, "== sweep job %s: motionstream %s\n", job.id.c_str(), command_line(args).c_str());
  pid_t pid = 0;
  if (posix_spawn(&pid, binary.c_str(), nullptr, nullptr, argv.data(), environ) != 0)
    throw DataError("job " + job.id + ": cannot start " + binary.string());
  return pid;
}

std::string failure(const Job& job, int status) {
  return "job " + job.id + " failed (" +
         (WIFEXITED(status) ? "exit code " + std::to_string(WEXITSTATUS(status))
                            : "signal " + std::to_string(WTERMSIG(status))) +
         "); run the sweep again to continue from here";
}

}  // namespace

std::vector<int64_t> plan_seeds(const Sweep& sweep, const PlanOptions& options) {
  std::vector<int64_t> seeds = sweep.seeds;
  if (options.seeds > 0) {
    while (static_cast<int64_t>(seeds.size()) < options.seeds) seeds.push_back(seeds.back() + 1);
    seeds.resize(static_cast<size_t>(options.seeds));
  }
  return seeds;
}

std::string stamp_text(const Job& job) {
  std::string text;
  for (const auto& c : job.commands) text += command_line(c) + "\n";
  return text + job.config;
}

std::vector<Job> plan_sweep(const Sweep& sweep, const PlanOptions& options) {
  const std::vector<int64_t> seeds = plan_seeds(sweep, options);
  if (!options.only.empty() &&
      std::none_of(sweep.variants.begin(), sweep.variants.end(), [&](const Variant& v) { return v.name == options.only; }))
    throw UsageError("--only " + options.only + ": no such variant in " + sweep.file.string());
  std::vector<Job> jobs;
  std::map<std::string, size_t> index;
  const auto add = [&](Job job) {
    index[job.id] = jobs.size();
    jobs.push_back(std::move(job));
    return jobs.size() - 1;
  };
  const Variant& base = sweep.variants.front();
  std::vector<size_t> sweep_jobs;

  if (sweep.data.clips > 0) {
    const fs::path data = sweep.run_root / "data";
    Job job;
    job.id = "data";
    job.commands = {{"synth", "--out", (data / "synthetic").string(), "--clips", std::to_string(sweep.data.clips),
                     "--sequences", std::to_string(sweep.data.sequences), "--seed", std::to_string(seeds.front())},
                    {"data", "pack", "--root", (data / "synthetic").string(), "--out", (data / "synthetic.h5").string()}};
    job.stamp = data / "sweep_stamp.txt";
    sweep_jobs.push_back(add(std::move(job)));
  }
  const auto resolve = [&](const std::vector<std::string>& overrides) {
    return train::resolved_assignments(sweep.config, overrides);
  };
  const auto base_overrides = [&](const fs::path& run_dir) {
    return variant_overrides(sweep, base, seeds.front(), run_dir);
  };
  if (trains_evaluator(sweep)) {
    Job job;
    job.id = "evaluator";
    const std::vector<std::string> overrides = base_overrides(evaluator_run_dir(sweep));
    job.commands = {command({"train", "evaluator", "--resume"}, config_arguments(sweep, overrides))};
    job.config = resolve(overrides);
    job.after = sweep_jobs;
    job.stamp = evaluator_run_dir(sweep) / "sweep_stamp.txt";
    add(std::move(job));
  }
  size_t compositions = 0;
  if (std::count(sweep.protocols.begin(), sweep.protocols.end(), "composition")) {
    Job job;
    job.id = "compositions";
    const std::vector<std::string> overrides = base_overrides(sweep.run_root / "compositions_run");
    job.commands = {command({"eval", "compositions", "--split", sweep.split, "--out",
                             (sweep.run_root / "compositions.json").string()},
                            config_arguments(sweep, overrides))};
    job.config = resolve(overrides);
    job.after = sweep_jobs;
    job.stamp = sweep.run_root / "compositions_stamp.txt";
    compositions = add(std::move(job));
  }

  for (const Variant& v : sweep.variants) {
    for (int64_t seed : seeds) {
      const fs::path run_dir = variant_run_dir(sweep, v, seed);
      const std::string prefix = v.name + "/seed" + std::to_string(seed) + "/";
      const std::vector<std::string> overrides = variant_overrides(sweep, v, seed);
      const std::vector<std::string> args = config_arguments(sweep, overrides);
      const std::string config = resolve(overrides);
      std::vector<std::pair<fs::path, fs::path>> links;
      for (const auto& stage : kModelStages)
        if (std::find(v.train.begin(), v.train.end(), stage) == v.train.end())
          links.emplace_back(run_dir / stage, fs::absolute(variant_run_dir(sweep, base, seed) / stage));
      if (v.train.empty())  // nothing trained here: the token statistics and text vocabulary are the base's too
        for (const char* shared : {"tokens", "text"})
          links.emplace_back(run_dir / shared, fs::absolute(variant_run_dir(sweep, base, seed) / shared));
      // The job of `stage` this variant's jobs wait for: its own, or the base's.
      const auto stage_job = [&](const std::string& stage) {
        const bool own = std::find(v.train.begin(), v.train.end(), stage) != v.train.end();
        return index.at((own ? prefix : base.name + "/seed" + std::to_string(seed) + "/") + stage);
      };
      for (const auto& stage : v.train) {
        Job job;
        job.id = prefix + stage;
        job.commands = {command({"train", stage, "--resume"}, args)};
        job.config = config;
        job.after = sweep_jobs;
        if (stage != "tokenizer") job.after.push_back(stage_job("tokenizer"));
        job.links = links;
        job.stamp = run_dir / stage / "sweep_stamp.txt";
        add(std::move(job));
      }
      for (const auto& protocol : sweep.protocols) {
        Job job;
        job.id = prefix + "eval-" + protocol;
        const std::vector<std::string> eval_overrides = protocol_overrides(protocol, overrides, sweep);
        job.commands = {
            command({"eval", protocol}, command(config_arguments(sweep, eval_overrides), {"--split", sweep.split}))};
        job.config = resolve(eval_overrides);
        job.after = sweep_jobs;
        if (trains_evaluator(sweep)) job.after.push_back(index.at("evaluator"));
        if (protocol == "composition") job.after.push_back(compositions);
        for (const auto& stage : kModelStages) job.after.push_back(stage_job(stage));
        job.links = links;
        job.stamp = run_dir / "eval" / (protocol + "_stamp.txt");
        add(std::move(job));
      }
    }
  }

  // --only: that variant's jobs and what they wait for.
  if (!options.only.empty()) {
    std::set<size_t> keep;
    const std::function<void(size_t)> visit = [&](size_t i) {
      if (!keep.insert(i).second) return;
      for (size_t a : jobs[i].after) visit(a);
    };
    for (size_t i = 0; i < jobs.size(); ++i)
      if (jobs[i].id.rfind(options.only + "/", 0) == 0) visit(i);
    std::vector<Job> kept;
    std::map<size_t, size_t> renumber;
    for (size_t i : keep) {
      renumber[i] = kept.size();
      kept.push_back(jobs[i]);
    }
    for (auto& job : kept)
      for (auto& a : job.after) a = renumber.at(a);
    jobs = std::move(kept);
  }

  for (auto& job : jobs)
    if (finished(job)) job.state = Job::State::kDone;
  return jobs;
}

std::string describe_plan(const std::vector<Job>& jobs) {
  std::ostringstream out;
  for (size_t i = 0; i < jobs.size(); ++i) {
    const Job& job = jobs[i];
    out << "[" << i << "] " << (job.state == Job::State::kDone ? "done " : "to do") << "  " << job.id;
    if (!job.after.empty()) {
      out << "  (after";
      for (size_t a : job.after) out << " " << a;
      out << ")";
    }
    out << "\n";
    for (const auto& [link, target] : job.links) out << "      link " << link.string() << " -> " << target.string() << "\n";
    for (const auto& c : job.commands) out << "      motionstream " << command_line(c) << "\n";
  }
  return out.str();
}

void run_local(std::vector<Job>& jobs, const fs::path& binary, int parallel) {
  if (parallel < 1) throw UsageError("--jobs must be at least 1, got " + std::to_string(parallel));
  struct Running {
    Job* job;
    std::unique_ptr<JobLock> lock;
    size_t command;  // the one running now
  };
  std::map<pid_t, Running> running;
  const auto is_running = [&](const Job& job) {
    return std::any_of(running.begin(), running.end(), [&](const auto& r) { return r.second.job == &job; });
  };
  const auto ready = [&](const Job& job) {
    return job.state != Job::State::kDone && !is_running(job) &&
           std::all_of(job.after.begin(), job.after.end(), [&](size_t a) { return jobs[a].state == Job::State::kDone; });
  };
  const auto start = [&](Job& job, std::unique_ptr<JobLock> lock) {
    if (finished(job)) {  // another sweep on this run root did it
      job.state = Job::State::kDone;
      return;
    }
    make_links(job);
    running.emplace(start_command(job, 0, binary), Running{&job, std::move(lock), 0});
  };
  // Waits for one child; starts the job's next command or finishes the job. A failure
  // lets the other running jobs end (their outputs stay whole), then stops the sweep.
  std::string failed;
  const auto reap = [&] {
    int status = 0;
    pid_t pid;
    while ((pid = waitpid(-1, &status, 0)) < 0)
      if (errno != EINTR) throw DataError("sweep: lost its child processes");
    auto it = running.find(pid);
    if (it == running.end()) return;
    Running r = std::move(it->second);
    running.erase(it);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      if (failed.empty()) failed = failure(*r.job, status);
      return;
    }
    if (++r.command < r.job->commands.size() && failed.empty()) {
      running.emplace(start_command(*r.job, r.command, binary), std::move(r));
      return;
    }
    if (r.command < r.job->commands.size()) return;  // stopping: the rest is not started
    write_file_atomic(r.job->stamp, [&](std::ostream& out) { out << stamp_text(*r.job); });
    r.job->state = Job::State::kDone;
  };

  // Ready jobs start in plan order while fewer than `parallel` run; a ready job another
  // sweep holds is passed over, and waited for only when nothing else can run.
  while (std::any_of(jobs.begin(), jobs.end(), [](const Job& j) { return j.state != Job::State::kDone; })) {
    if (!failed.empty()) {
      while (!running.empty()) reap();
      throw DataError(failed);
    }
    Job* busy = nullptr;
    bool started = false;
    for (Job& job : jobs) {
      if (static_cast<int>(running.size()) >= parallel) break;
      if (!ready(job)) continue;
      auto lock = std::make_unique<JobLock>(job, false);
      if (!lock->held()) {
        if (!busy) busy = &job;
        continue;
      }
      start(job, std::move(lock));
      started = true;
    }
    if (started) continue;
    if (!running.empty()) {
      reap();
    } else if (busy) {
      start(*busy, std::make_unique<JobLock>(*busy, true));
    } else {
      throw std::logic_error("sweep plan: jobs wait for each other in a cycle");
    }
  }
}

}  // namespace ms::experiment
