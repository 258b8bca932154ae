// What a run reports: RUN_DIR/metrics.jsonl (one JSON object per line, flushed at once so
// a killed run keeps its log) and, when asked, the same numbers as TensorBoard scalars;
// window means of the step metrics; and the console progress (a live \r line on a
// terminal, plain periodic lines in a log file).
#pragma once
#include <torch/torch.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "train/tensorboard.h"

namespace ms::train {

class MetricsLog {
 public:
  // Appends to `path`; with a `tensorboard` folder, every numeric field of a line but its
  // step also goes there as the scalar "<split>/<field>" at that step.
  explicit MetricsLog(const std::filesystem::path& path, const std::filesystem::path& tensorboard = {});
  void write(const nlohmann::json& line);

  // Keeps only lines whose step is <= `step`: a resumed run rewrites the steps after
  // its checkpoint, and an unreadable (half-written) last line is dropped too.
  static void truncate_after(const std::filesystem::path& path, int64_t step);

 private:
  AppendFile out_;
  std::unique_ptr<EventFileWriter> events_;
};

// Sums named scalar tensors without synchronising the device; means() converts once per
// log window.
class WindowMeans {
 public:
  void add(const std::map<std::string, torch::Tensor>& values);
  std::map<std::string, double> means() const;
  void reset() { sums_.clear(); counts_.clear(); }

 private:
  std::map<std::string, torch::Tensor> sums_;
  std::map<std::string, int64_t> counts_;
};

class ProgressReporter {
 public:
  // interactive: redraw one live line (stderr is a terminal) instead of plain lines.
  ProgressReporter(int64_t total_steps, int64_t first_step, int64_t plain_every, bool interactive);
  static bool stderr_is_terminal();

  void step_done(int64_t step, double loss, double lr);
  // A line of its own (validation, checkpoint, end), above the live line.
  void note(const std::string& text);
  void finish();

 private:
  using Clock = std::chrono::steady_clock;
  std::string status(int64_t step, double loss, double lr) const;

  int64_t total_steps_;
  int64_t first_step_;
  int64_t plain_every_;
  bool interactive_;
  bool live_line_shown_ = false;
  Clock::time_point start_ = Clock::now();
  Clock::time_point last_redraw_{};
  int64_t last_step_ = 0;
};

}  // namespace ms::train
