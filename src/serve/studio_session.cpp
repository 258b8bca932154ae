#include "src/serve/studio_session.h"

#include <fmt/format.h>

#include <cmath>

#include "src/motion/skeleton.h"

namespace ms::serve {
namespace {

std::string trimmed(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r\n"), last = text.find_last_not_of(" \t\r\n");
  return first == std::string::npos ? "" : text.substr(first, last - first + 1);
}

double seconds_between(std::chrono::steady_clock::time_point from, std::chrono::steady_clock::time_point to) {
  return std::chrono::duration<double>(to - from).count();
}

}  // namespace

StudioSession::StudioSession(pipeline::TextToMotion& generator, StudioOptions options)
    : generator_(generator),
      options_(options),
      stream_(generator, {}, [this](const stream::FrameChunk& chunk) { on_frames(chunk); }),
      engine_([this] { run(); }) {}

StudioSession::~StudioSession() {
  stop();
  engine_.join();
}

void StudioSession::stop() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
}

std::variant<int64_t, Refusal> StudioSession::submit(const std::string& raw_text, std::optional<double> seconds) {
  const std::string text = trimmed(raw_text);
  if (text.empty()) return Refusal{400, "the instruction is empty"};
  if (static_cast<int64_t>(text.size()) > options_.max_text_chars)
    return Refusal{400, fmt::format("the instruction has {} characters; at most {}", text.size(), options_.max_text_chars)};
  for (const unsigned char c : text)
    if (c < 0x20) return Refusal{400, "the instruction contains a control character"};
  if (seconds) {
    const double shortest = 2.0 * static_cast<double>(generator_.frames_per_token()) / fps();
    const double longest = static_cast<double>(generator_.max_tokens() * generator_.frames_per_token()) / fps();
    if (!std::isfinite(*seconds) || *seconds < shortest || *seconds > longest)
      return Refusal{400, fmt::format("seconds must be between {:.2f} and {:.2f}", shortest, longest)};
  }
  const std::lock_guard<std::mutex> lock(mutex_);
  if (stopping_) return Refusal{503, "the server is shutting down"};
  if (static_cast<int64_t>(queue_.size()) >= options_.queue_limit)
    return Refusal{429, fmt::format("the queue is full ({} instructions waiting); send it again once one has started",
                                    queue_.size())};
  const int64_t id = next_id_++;
  queue_.push_back({id, {text, seconds.value_or(0.0)}, std::chrono::steady_clock::now()});
  append_event("queued", {{"id", id},
                          {"text", text},
                          {"seconds", seconds ? nlohmann::json(*seconds) : nlohmann::json(nullptr)},
                          {"position", queue_.size()}});
  return id;
}

void StudioSession::append_event(const std::string& type, nlohmann::json data) {
  const int64_t id = static_cast<int64_t>(events_.size()) + 1;
  events_.push_back({id, type, data.dump()});
  changed_.notify_all();
}

void StudioSession::on_frames(const stream::FrameChunk& chunk) {
  nlohmann::json frames = nlohmann::json::array();
  for (Eigen::Index t = 0; t < chunk.joints.rows(); ++t) {
    nlohmann::json frame = nlohmann::json::array();
    for (Eigen::Index k = 0; k < chunk.joints.cols(); ++k) frame.push_back(std::lround(chunk.joints(t, k) * 1000.0));
    frames.push_back(std::move(frame));
  }
  const auto now = std::chrono::steady_clock::now();
  const std::lock_guard<std::mutex> lock(mutex_);
  recording_.append(chunk);
  played_until_ = std::max(played_until_, now) +
                  std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                      std::chrono::duration<double>(static_cast<double>(chunk.joints.rows()) / fps()));
  append_event("frames", {{"id", current_ ? current_->id : 0},
                          {"segment", chunk.segment},
                          {"first_frame", chunk.first_frame},
                          {"millimetres", frames},
                          {"segment_end", chunk.segment_end}});
}

void StudioSession::run() {
  const auto lead = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(options_.lead_seconds));
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (stopping_) return;
    // Real time: wait while more than `lead` of the motion is still to play.
    changed_.wait_until(lock, played_until_ - lead, [&] { return stopping_.load(); });
    if (stopping_) return;
    current_ = queue_.front();
    queue_.pop_front();
    const auto started = std::chrono::steady_clock::now();
    append_event("started", {{"id", current_->id},
                             {"text", current_->instruction.text},
                             {"first_frame", recording_.joints.rows()},
                             {"waited_s", seconds_between(current_->received, started)}});
    lock.unlock();
    std::optional<stream::SegmentTiming> timing;
    std::string error;
    try {
      timing = stream_.generate(current_->instruction);
    } catch (const std::exception& e) {
      error = e.what();
    }
    lock.lock();
    if (timing) {
      ++finished_;
      append_event("finished", {{"id", current_->id},
                                {"frames", timing->frames},
                                {"to_first_frame_s", timing->to_first_frame_s},
                                {"to_last_frame_s", timing->to_last_frame_s}});
    } else {
      ++failed_;
      append_event("failed", {{"id", current_->id}, {"error", error}});
    }
    current_.reset();
  }
}

std::vector<Event> StudioSession::events_after(int64_t after_id, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  const auto available = [&] { return static_cast<int64_t>(events_.size()) > after_id; };
  changed_.wait_for(lock, timeout, [&] { return stopping_ || available(); });
  if (stopping_ || !available()) return {};
  return {events_.begin() + std::max<int64_t>(after_id, 0), events_.end()};
}

Event StudioSession::hello() const {
  const auto& parents = motion::Skeleton::parents();
  const double longest = static_cast<double>(generator_.max_tokens() * generator_.frames_per_token()) / fps();
  const std::lock_guard<std::mutex> lock(mutex_);
  const nlohmann::json data = {{"fps", fps()},
                               {"frames", recording_.joints.rows()},
                               {"parents", std::vector<int>(parents.begin(), parents.end())},
                               {"max_seconds", longest},
                               {"max_text_chars", options_.max_text_chars},
                               {"queue_limit", options_.queue_limit}};
  return {0, "hello", data.dump()};
}

nlohmann::json StudioSession::state() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  nlohmann::json queue = nlohmann::json::array();
  for (const Pending& p : queue_) queue.push_back({{"id", p.id}, {"text", p.instruction.text}});
  return {{"queue", queue},
          {"generating", current_ ? nlohmann::json{{"id", current_->id}, {"text", current_->instruction.text}}
                                  : nlohmann::json(nullptr)},
          {"finished", finished_},
          {"failed", failed_},
          {"frames", recording_.joints.rows()},
          {"segments", recording_.segments.size()},
          {"events", events_.size()}};
}

stream::Recording StudioSession::recording() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return recording_;
}

}  // namespace ms::serve
