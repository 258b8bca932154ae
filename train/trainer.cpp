#include "train/trainer.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <unordered_set>

#include "src/model/nn/precision.h"
#include "src/util/error.h"
#include "train/fused_adamw.h"
#include "train/interrupt.h"
#include "train/metrics_log.h"

namespace ms::train {
namespace fs = std::filesystem;

namespace {

using Archive = torch::serialize::OutputArchive;
using InArchive = torch::serialize::InputArchive;

std::vector<torch::Tensor> trainable_parameters(const NamedModules& modules) {
  std::vector<torch::Tensor> parameters;
  std::unordered_set<const void*> seen;  // a module listed twice must not be stepped twice
  for (const auto& named : modules)
    for (const auto& p : named.second->parameters())
      if (p.requires_grad() && seen.insert(p.unsafeGetTensorImpl()).second) parameters.push_back(p);
  return parameters;
}

torch::optim::AdamWOptions adamw_options(const TrainerOptions& o) {
  return torch::optim::AdamWOptions(o.lr).betas({o.betas[0], o.betas[1]}).weight_decay(o.weight_decay);
}

bool is_finite(const torch::Tensor& t) { return torch::isfinite(t.detach()).all().item<bool>(); }

// Names the loss term responsible for a non-finite loss (the loss itself if no term is).
std::string non_finite_culprit(const StepResult& result) {
  for (const auto& [name, term] : result.loss_terms)
    if (!is_finite(term)) return fmt::format("loss term '{}' is {}", name, term.item<double>());
  return fmt::format("loss is {}", result.loss.item<double>());
}

std::string last_good(const fs::path& checkpoint) {
  return checkpoint.empty() ? "no checkpoint was written yet"
                            : "the last good checkpoint " + checkpoint.string() + " is kept";
}

// Key names the trainer itself writes on every metrics line.
const std::unordered_set<std::string>& reserved_keys() {
  static const std::unordered_set<std::string> keys{"step", "split", "epoch", "lr", "loss", "grad_norm",
                                                    "frames_per_s", "steps_per_s", "communicated_mb_per_step", "is_best"};
  return keys;
}

TrainerOptions validated(TrainerOptions options, int64_t world_size) {
  options.validate(world_size);
  return options;
}

// Seeds the default CPU and CUDA generators for one micro-batch of one step.
void seed_micro_batch(uint64_t step_seed, int64_t micro_batch) {
  torch::manual_seed(split_mix(step_seed ^ split_mix(static_cast<uint64_t>(micro_batch) + 1)));
}

void put(nlohmann::json& line, const std::string& key, double value) {
  if (reserved_keys().count(key) || line.contains(key))
    throw std::logic_error("stage metric name '" + key + "' collides with another metrics.jsonl field");
  line[key] = value;
}

}  // namespace

std::vector<int64_t> micro_batch_items(const std::vector<int64_t>& global, int64_t index, int64_t count) {
  const int64_t size = static_cast<int64_t>(global.size()) / count;
  if (size * count != static_cast<int64_t>(global.size()) || index < 0 || index >= count)
    throw std::logic_error("micro_batch_items: " + std::to_string(global.size()) + " items do not split into " +
                           std::to_string(count) + " micro-batches (index " + std::to_string(index) + ")");
  return {global.begin() + index * size, global.begin() + (index + 1) * size};
}

Trainer::Trainer(Stage& stage, TrainerOptions options, fs::path run_dir, std::shared_ptr<Collective> collective)
    : stage_(stage),
      collective_(std::move(collective)),
      options_(validated(std::move(options), collective_->world_size())),
      run_dir_(std::move(run_dir)),
      modules_(stage.modules()),
      schedule_(options_.lr, options_.warmup_steps, options_.lr_milestones, options_.lr_gamma),
      sampler_(stage.num_train_items(), static_cast<uint64_t>(options_.seed)),
      checkpoints_(run_dir_ / "checkpoints") {
  for (auto& named : modules_) named.second->to(options_.device);
  parameters_ = trainable_parameters(modules_);
  if (parameters_.empty()) throw std::logic_error("stage has no trainable parameters");
  optimizer_ = std::make_unique<FusedAdamW>(parameters_, adamw_options(options_));
}

TrainResult Trainer::train() {
  if (const auto existing = checkpoints_.latest())
    throw UsageError(run_dir_.string() + " already holds checkpoints (" + existing->filename().string() +
                     "): resume that run (--resume) or choose another run directory");
  if (collective_->is_main()) MetricsLog::truncate_after(metrics_path(), 0);  // a run that died before its first checkpoint
  return run();
}

TrainResult Trainer::resume(bool fall_back) {
  const auto candidates = checkpoints_.step_checkpoints();  // oldest first
  if (candidates.empty()) {
    if (collective_->is_main()) spdlog::info("{}: no checkpoint to resume, starting fresh", run_dir_.string());
    return train();
  }
  for (auto it = candidates.rbegin();; ++it) {
    const fs::path& path = it->second;
    std::unique_ptr<InArchive> archive;  // not std::optional: clang rejects an optional of its copy constructor
    try {
      archive = std::make_unique<InArchive>(runtime::read_archive(path, options_.device));
    } catch (const DataError& e) {  // unreadable or damaged; a readable checkpoint of another model is no reason to fall back
      const bool older = std::next(it) != candidates.rend();
      if (!fall_back)
        throw DataError(std::string(e.what()) +
                        (older ? "; --resume --fallback sets it aside and resumes from the checkpoint before it" : ""));
      if (!older) throw DataError(std::string(e.what()) + "; no older checkpoint to fall back to");
      if (collective_->is_main()) {
        fs::rename(path, fs::path(path.string() + ".damaged"));
        spdlog::warn("{}; set aside as {}.damaged, trying {}", e.what(), path.filename().string(),
                     std::next(it)->second.filename().string());
      }
      continue;
    }
    restore_checkpoint(*archive, path);
    if (collective_->is_main()) {
      checkpoints_.remove_stale_temporaries();
      MetricsLog::truncate_after(metrics_path(), step_);
      spdlog::info("resumed {} at step {}", path.string(), step_);
    }
    return run();
  }
}

TrainResult Trainer::run() {
  InterruptGuard interrupt;
  if (collective_->world_size() > 1) {
    // Every rank starts from rank 0's parameters and buffers, whatever it initialised.
    std::vector<torch::Tensor> tensors;
    for (const auto& [name, tensor] : runtime::module_tensors(modules_)) tensors.push_back(tensor);
    collective_->broadcast_from_first(tensors);
  }
  const bool main = collective_->is_main();
  std::optional<MetricsLog> log;
  if (main) log.emplace(metrics_path(), options_.tensorboard ? run_dir_ / "tensorboard" : fs::path());
  ProgressReporter progress(options_.steps, step_, options_.log_every,
                            main && ProgressReporter::stderr_is_terminal());
  set_train_mode(true);

  WindowMeans window;
  double loss_sum = 0, grad_norm_sum = 0, step_seconds = 0;
  int64_t window_steps = 0, window_frames = 0, window_bytes = collective_->bytes_communicated();
  if (main)
    spdlog::info("{} trainable parameters{}", fmt::group_digits(parameter_count()),
                 collective_->world_size() > 1 ? fmt::format(", data-parallel over {} ranks", collective_->world_size()) : "");
  while (step_ < options_.steps) {
    const auto started = std::chrono::steady_clock::now();
    const StepOutcome outcome = take_step(interrupt, window);
    step_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    loss_sum += outcome.loss;
    grad_norm_sum += outcome.grad_norm;
    window_frames += outcome.frames;
    ++window_steps;
    if (main) progress.step_done(step_, outcome.loss, outcome.lr);

    const bool last = step_ == options_.steps;
    if (step_ % options_.log_every == 0 || last) {
      // Every rank takes part: the window's loss terms and metrics are means over ranks.
      const std::map<std::string, double> means = mean_over_ranks(window.means());
      if (main) {
        nlohmann::json line{{"step", step_}, {"split", "train"}, {"epoch", sampler_.state().epoch},
                            {"lr", outcome.lr}, {"loss", loss_sum / static_cast<double>(window_steps)},
                            {"grad_norm", grad_norm_sum / static_cast<double>(window_steps)}};
        for (const auto& [name, mean] : means) put(line, name, mean);
        line["frames_per_s"] = step_seconds > 0 ? static_cast<double>(window_frames) / step_seconds : 0.0;
        line["steps_per_s"] = step_seconds > 0 ? static_cast<double>(window_steps) / step_seconds : 0.0;
        if (collective_->world_size() > 1)
          line["communicated_mb_per_step"] =
              static_cast<double>(collective_->bytes_communicated() - window_bytes) / 1e6 / static_cast<double>(window_steps);
        log->write(line);
      }
      window.reset();
      window_bytes = collective_->bytes_communicated();
      loss_sum = grad_norm_sum = step_seconds = 0;
      window_steps = window_frames = 0;
    }
    // Validation before the checkpoint, so best.pt and the step file of this step agree.
    if (options_.validate_every > 0 && (step_ % options_.validate_every == 0 || last))
      validate(log ? &*log : nullptr, progress);
    if (step_ % options_.checkpoint_every == 0 || last || outcome.stop) save_step_checkpoint(progress);
    if (outcome.stop) {
      if (main)
        progress.note(fmt::format("{}: stopped after step {}, checkpoint {}",
                                  interrupt.requested() ? fmt::format("signal {} received", interrupt.signal_number())
                                                        : std::string("another rank was signalled"),
                                  step_, last_checkpoint_.string()));
      progress.finish();
      return {TrainStatus::kInterrupted, step_, last_checkpoint_, best_score_};
    }
  }
  progress.finish();
  return {TrainStatus::kCompleted, step_, last_checkpoint_, best_score_};
}

int64_t Trainer::parameter_count() const {
  int64_t count = 0;
  for (const auto& p : parameters_) count += p.numel();
  return count;
}

std::map<std::string, double> Trainer::mean_over_ranks(std::map<std::string, double> means) const {
  if (collective_->world_size() == 1) return means;
  // The keys follow from the step's shared draws, so they are the same on every rank.
  std::vector<torch::Tensor> values;
  for (const auto& [name, mean] : means) values.push_back(torch::full({1}, mean, torch::kDouble));
  collective_->all_reduce_mean(values);
  size_t i = 0;
  for (auto& [name, mean] : means) mean = values[i++].item<double>();
  return means;
}

Trainer::StepOutcome Trainer::take_step(const InterruptGuard& interrupt, WindowMeans& window) {
  const int64_t step = step_ + 1, epoch = sampler_.state().epoch;
  const std::vector<int64_t> global = sampler_.next_batch(options_.batch_size);
  const int64_t micro_batches = options_.accumulation * collective_->world_size();
  const uint64_t step_seed = split_mix(static_cast<uint64_t>(options_.seed) ^ split_mix(static_cast<uint64_t>(step)));

  const double lr = schedule_.advance();
  for (auto& group : optimizer_->param_groups()) static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
  optimizer_->zero_grad();

  // This rank's totals, summed over the ranks with the gradients: its share of the
  // step's loss, frames, stop requests.
  std::vector<double> totals = {0.0, 0.0, 0.0};
  for (int64_t a = 0; a < options_.accumulation; ++a) {
    Batch batch;
    batch.micro_batch = collective_->rank() * options_.accumulation + a;
    batch.micro_batches = micro_batches;
    batch.items = micro_batch_items(global, batch.micro_batch, micro_batches);
    batch.step = step;
    batch.epoch = epoch;
    batch.step_seed = step_seed;
    batch.collective = collective_.get();
    seed_micro_batch(step_seed, batch.micro_batch);

    StepResult result = [&] {
      const model::PrecisionScope precision(options_.precision, options_.device);
      return stage_.train_step(batch);
    }();
    if (!result.loss.defined() || result.loss.numel() != 1)
      throw std::logic_error("Stage::train_step must return a scalar loss");
    // One device sync per micro-batch; clip_grad_norm_ needs another anyway. Checking
    // before backward keeps the parameters (and so every later checkpoint) free of the
    // bad step.
    const double loss = result.loss.item<double>();
    if (!std::isfinite(loss))
      throw DataError(fmt::format("step {}{}: {}; training stopped, {}", step,
                                  micro_batches > 1 ? fmt::format(" micro-batch {}", batch.micro_batch) : "",
                                  non_finite_culprit(result), last_good(last_checkpoint_)));
    // The micro-batch's share of the step's mean (exactly 1 for one micro-batch in one
    // process): the gradients then only need summing over the ranks.
    const double share = static_cast<double>(batch.items.size()) / static_cast<double>(global.size());
    (result.loss * share).backward();
    totals[0] += share * loss;
    totals[1] += static_cast<double>(result.frames);
    window.add(result.loss_terms);
    window.add(result.metrics);
  }
  totals[2] = interrupt.requested() ? 1.0 : 0.0;
  synchronize_gradients(totals);
  stage_.finish_step();
  const double max_norm = options_.grad_clip > 0 ? options_.grad_clip : std::numeric_limits<double>::infinity();
  const double grad_norm = torch::nn::utils::clip_grad_norm_(parameters_, max_norm);
  const double loss = totals[0];
  if (!std::isfinite(grad_norm))
    throw DataError(fmt::format("step {}: gradient norm is {} (loss {}); training stopped, {}", step, grad_norm, loss,
                                last_good(last_checkpoint_)));
  optimizer_->step();
  step_ = step;
  return {loss, lr, grad_norm, static_cast<int64_t>(totals[1]), totals[2] > 0};
}

void Trainer::synchronize_gradients(std::vector<double>& totals) {
  if (collective_->world_size() == 1) return;
  std::vector<torch::Tensor> tensors;
  for (const auto& p : parameters_)
    if (p.grad().defined()) tensors.push_back(p.grad());
  // The totals travel in the gradients' last bucket: one collective call more at most.
  const torch::Tensor summed = torch::tensor(totals, torch::kDouble);
  tensors.push_back(summed);
  collective_->all_reduce_sum(tensors);
  for (size_t i = 0; i < totals.size(); ++i) totals[i] = summed[static_cast<int64_t>(i)].item<double>();
}

void Trainer::validate(MetricsLog* log, ProgressReporter& progress) {
  set_train_mode(false);
  std::optional<Validation> validation;
  {
    torch::NoGradGuard no_grad;
    const model::PrecisionScope precision(options_.precision, options_.device);
    validation = stage_.validate(step_);
  }
  set_train_mode(true);
  if (!validation) return;

  const auto selected = validation->metrics.find(validation->selection_metric);
  if (selected == validation->metrics.end())
    throw std::logic_error("validation selection metric '" + validation->selection_metric + "' is not among its metrics");
  const double score = selected->second;
  const bool is_best = std::isfinite(score) &&
                       (!best_score_ || (validation->higher_is_better ? score > *best_score_ : score < *best_score_));
  if (is_best) best_score_ = score;
  if (!log) return;  // not rank 0

  nlohmann::json line{{"step", step_}, {"split", "val"}};
  for (const auto& [name, value] : validation->metrics) put(line, name, value);
  line["is_best"] = is_best;
  line["selected_by"] = validation->selection_metric;  // what the report draws as this stage's validation curve
  log->write(line);
  progress.note(fmt::format("step {} validation: {} {:.5g}{}", step_, validation->selection_metric, score,
                            is_best ? " (best)" : ""));
  if (is_best) save_checkpoint(checkpoints_.best_path());
}

void Trainer::save_step_checkpoint(ProgressReporter& progress) {
  if (!collective_->is_main() || last_checkpoint_ == checkpoints_.step_path(step_)) return;
  const fs::path path = checkpoints_.step_path(step_);
  try {
    save_checkpoint(path);
  } catch (const DataError& e) {
    const auto previous = checkpoints_.latest();
    throw DataError(std::string(e.what()) + "; " +
                    (previous ? "the newest complete checkpoint, " + previous->filename().string() +
                                    ", is intact: `--resume` continues from it"
                              : std::string("no checkpoint of this run was written before")));
  }
  last_checkpoint_ = path;
  checkpoints_.prune(options_.keep_checkpoints);
  if (!ProgressReporter::stderr_is_terminal()) progress.note("checkpoint " + path.string());
}

void Trainer::check_finite_parameters() const {
  for (const auto& [name, tensor] : runtime::module_tensors(modules_))
    if (tensor.is_floating_point() && !is_finite(tensor))
      throw DataError(fmt::format("step {}: tensor '{}' is not finite; checkpoint not written, {}", step_, name,
                                  last_good(last_checkpoint_)));
}

void Trainer::save_checkpoint(const fs::path& path) const {
  check_finite_parameters();  // never replace a good checkpoint by broken weights
  Archive archive;
  archive.write("format", c10::IValue(runtime::kCheckpointFormat));
  archive.write("step", c10::IValue(step_));
  if (best_score_) archive.write("best_score", c10::IValue(*best_score_));
  runtime::write_module_tensors(archive, modules_);
  Archive optimizer, scheduler, sampler, stage;
  optimizer_->save(optimizer);
  schedule_.save(scheduler);
  sampler_.save(sampler);
  stage_.save_extra_state(stage);
  archive.write("optimizer", optimizer);
  archive.write("scheduler", scheduler);
  archive.write("sampler", sampler);
  archive.write("stage", stage);
  runtime::write_archive(path, archive);
}

void Trainer::load_checkpoint(const fs::path& path) {
  InArchive archive = runtime::read_archive(path, options_.device);
  restore_checkpoint(archive, path);
}

void Trainer::restore_checkpoint(InArchive& archive, const fs::path& path) {
  const std::string source = path.string();
  // Architecture first: its errors name the tensor, the optimiser's would not.
  runtime::read_module_tensors(archive, modules_, source);
  try {
    c10::IValue format, step, best;
    archive.read("format", format);
    if (format.toInt() != runtime::kCheckpointFormat)
      throw DataError(fmt::format("{}: checkpoint format {} is not {}", source, format.toInt(), runtime::kCheckpointFormat));
    archive.read("step", step);
    step_ = step.toInt();
    best_score_.reset();
    if (archive.try_read("best_score", best)) best_score_ = best.toDouble();
    InArchive optimizer, scheduler, sampler, stage;
    archive.read("optimizer", optimizer);
    archive.read("scheduler", scheduler);
    archive.read("sampler", sampler);
    archive.read("stage", stage);
    // Restores the moments and step counts only; betas and decay stay this run's options.
    optimizer_->load(optimizer);
    schedule_.load(scheduler);
    sampler_.load(sampler);
    stage_.load_extra_state(stage);
  } catch (const c10::Error& e) {
    const std::string what = e.what_without_backtrace();
    throw DataError(source + ": incomplete or foreign checkpoint: " + what.substr(0, what.find('\n')));
  }
  if (schedule_.steps_taken() != step_)
    throw DataError(fmt::format("{}: scheduler is at step {} but the checkpoint at step {}", source,
                                schedule_.steps_taken(), step_));
  last_checkpoint_ = path;
}

void Trainer::set_train_mode(bool on) {
  for (auto& named : modules_) named.second->train(on);
}

}  // namespace ms::train
