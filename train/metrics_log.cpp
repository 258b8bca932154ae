#include "train/metrics_log.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cstdio>
#include <sstream>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::train {
namespace fs = std::filesystem;

MetricsLog::MetricsLog(const fs::path& path, const fs::path& tensorboard) : out_(path) {
  if (!tensorboard.empty()) events_ = std::make_unique<EventFileWriter>(tensorboard);
}

void MetricsLog::write(const nlohmann::json& line) {
  out_.append(line.dump() + '\n');
  if (!events_ || !line.contains("step")) return;
  const std::string split = line.value("split", "train");
  std::vector<std::pair<std::string, double>> scalars;
  for (const auto& [key, value] : line.items())
    if (key != "step" && value.is_number()) scalars.emplace_back(split + "/" + key, value.get<double>());
  events_->add_scalars(line["step"].get<int64_t>(), scalars);
}

void MetricsLog::truncate_after(const fs::path& path, int64_t step) {
  if (!fs::exists(path)) return;
  std::istringstream in(read_file(path));
  std::string kept, line;
  while (std::getline(in, line)) {
    const auto parsed = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (parsed.is_object() && parsed.contains("step") && parsed["step"].is_number_integer() &&
        parsed["step"].get<int64_t>() <= step)
      kept += line + '\n';
  }
  write_file_atomic(path, [&](std::ostream& out) { out << kept; });
}

void WindowMeans::add(const std::map<std::string, torch::Tensor>& values) {
  for (const auto& [name, value] : values) {
    const torch::Tensor v = value.detach().to(torch::kDouble).reshape({});
    auto [it, inserted] = sums_.emplace(name, v);
    if (!inserted) it->second = it->second + v;
    ++counts_[name];
  }
}

std::map<std::string, double> WindowMeans::means() const {
  std::map<std::string, double> result;
  for (const auto& [name, sum] : sums_) result[name] = sum.item<double>() / static_cast<double>(counts_.at(name));
  return result;
}

ProgressReporter::ProgressReporter(int64_t total_steps, int64_t first_step, int64_t plain_every, bool interactive)
    : total_steps_(total_steps), first_step_(first_step), plain_every_(plain_every), interactive_(interactive),
      last_step_(first_step) {}

bool ProgressReporter::stderr_is_terminal() { return ::isatty(STDERR_FILENO) == 1; }

std::string ProgressReporter::status(int64_t step, double loss, double lr) const {
  const double seconds = std::chrono::duration<double>(Clock::now() - start_).count();
  const double rate = seconds > 0 ? static_cast<double>(step - first_step_) / seconds : 0.0;
  const int64_t eta = rate > 0 ? static_cast<int64_t>(static_cast<double>(total_steps_ - step) / rate) : 0;
  return fmt::format("step {}/{}  loss {:.5g}  lr {:.3g}  {:.2f} it/s  ETA {}:{:02d}:{:02d}", step, total_steps_,
                     loss, lr, rate, eta / 3600, eta / 60 % 60, eta % 60);
}

void ProgressReporter::step_done(int64_t step, double loss, double lr) {
  last_step_ = step;
  if (!interactive_) {
    if (step % plain_every_ == 0 || step == total_steps_) spdlog::info("{}", status(step, loss, lr));
    return;
  }
  // Redrawing costs a syscall; ten times a second is as fast as anyone reads.
  const auto now = Clock::now();
  if (now - last_redraw_ < std::chrono::milliseconds(100) && step != total_steps_) return;
  last_redraw_ = now;
  fmt::print(stderr, "\r\033[K{}", status(step, loss, lr));
  std::fflush(stderr);
  live_line_shown_ = true;
}

void ProgressReporter::note(const std::string& text) {
  if (live_line_shown_) {
    fmt::print(stderr, "\r\033[K");
    std::fflush(stderr);
    live_line_shown_ = false;
  }
  spdlog::info("{}", text);
}

void ProgressReporter::finish() {
  if (live_line_shown_) {
    fmt::print(stderr, "\n");
    live_line_shown_ = false;
  }
}

}  // namespace ms::train
