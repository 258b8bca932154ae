#include "src/serve/studio_session.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>

#include "src/motion/skeleton.h"

namespace ms::serve {
namespace {

// Events kept whatever the motion: instructions that fail make events but no frames.
constexpr size_t kMaxEvents = 20000;

std::string trimmed(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r\n"), last = text.find_last_not_of(" \t\r\n");
  return first == std::string::npos ? "" : text.substr(first, last - first + 1);
}

double seconds_between(StudioSession::Clock::time_point from, StudioSession::Clock::time_point to) {
  return std::chrono::duration<double>(to - from).count();
}

StudioSession::Clock::duration seconds(double s) {
  return std::chrono::duration_cast<StudioSession::Clock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

StudioSession::StudioSession(std::string id, pipeline::TextToMotion& generator, StudioOptions options,
                             std::filesystem::path dir, std::function<void()> on_work)
    : id_(std::move(id)),
      generator_(generator),
      options_(options),
      dir_(std::move(dir)),
      on_work_(std::move(on_work)),
      // A token a chunk: an interrupt can cut after any token.
      stream_(generator, {1}, [this](const stream::FrameChunk& chunk) { on_frames(chunk); }),
      files_(dir_, generator.fps(), options.viewer_seconds),
      last_active_(Clock::now()) {}

StudioSession::~StudioSession() { end(); }

void StudioSession::write_files(int64_t frame, const std::function<void()>& write) {
  if (files_error_) return;
  try {
    write();
  } catch (const std::exception& e) {
    files_error_ = e.what();
    append_event("files_failed", {{"first_frame", frame}, {"error", *files_error_}});
  }
}

std::variant<int64_t, Refusal> StudioSession::submit(const std::string& raw_text, std::optional<double> length,
                                                     bool interrupt) {
  const std::string text = trimmed(raw_text);
  if (text.empty()) return Refusal{400, "the instruction is empty"};
  if (static_cast<int64_t>(text.size()) > options_.max_text_chars)
    return Refusal{400, fmt::format("the instruction has {} characters; at most {}", text.size(), options_.max_text_chars)};
  for (const unsigned char c : text)
    if (c < 0x20) return Refusal{400, "the instruction contains a control character"};
  if (length) {
    const double shortest = 2.0 * static_cast<double>(generator_.frames_per_token()) / fps();
    const double longest = static_cast<double>(generator_.max_tokens() * generator_.frames_per_token()) / fps();
    if (!std::isfinite(*length) || *length < shortest || *length > longest)
      return Refusal{400, fmt::format("seconds must be between {:.2f} and {:.2f}", shortest, longest)};
  }
  int64_t id = 0;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    if (ended_) return Refusal{404, "the session " + id_ + " has ended"};
    if (static_cast<int64_t>(queue_.size()) >= options_.queue_limit)
      return Refusal{429, fmt::format("the queue is full ({} instructions waiting); send it again once one has started",
                                      queue_.size())};
    id = next_id_++;
    last_active_ = Clock::now();
    const Pending pending{id, {text, length.value_or(0.0)}, last_active_, interrupt};
    if (interrupt) queue_.push_front(pending);
    else queue_.push_back(pending);
    append_event("queued", {{"id", id},
                            {"text", text},
                            {"seconds", length ? nlohmann::json(*length) : nlohmann::json(nullptr)},
                            {"position", interrupt ? 1 : queue_.size()},
                            {"interrupt", interrupt}});
  }
  on_work_();
  return id;
}

void StudioSession::append_event(const std::string& type, nlohmann::json data) {
  const int64_t frames = frames_;
  events_.push_back({next_event_++, type, data.dump(), frames});
  const int64_t window = static_cast<int64_t>(std::llround(options_.history_seconds * fps()));
  while (events_.size() > 1 && (events_.size() > kMaxEvents || events_.front().frames < frames - window))
    events_.pop_front();
  changed_.notify_all();
}

void StudioSession::on_frames(const stream::FrameChunk& chunk) {
  nlohmann::json frames = nlohmann::json::array();
  for (Eigen::Index t = 0; t < chunk.joints.rows(); ++t) {
    nlohmann::json frame = nlohmann::json::array();
    for (Eigen::Index k = 0; k < chunk.joints.cols(); ++k) frame.push_back(std::lround(chunk.joints(t, k) * 1000.0));
    frames.push_back(std::move(frame));
  }
  const auto now = Clock::now();
  const std::lock_guard<std::mutex> lock(mutex_);
  if (ended_) return;
  write_files(chunk.first_frame, [&] {
    files_.add(chunk);
    files_.flush();  // downloads see every frame sent
  });
  frames_ += chunk.joints.rows();
  last_active_ = now;
  if (current_ && now > played_until_ && current_->received < played_until_) {
    ++underruns_;
    underrun_s_ += seconds_between(played_until_, now);
  }
  played_until_ = std::max(played_until_, now) + seconds(static_cast<double>(chunk.joints.rows()) / fps());
  append_event("frames", {{"id", current_ ? current_->id : 0},
                          {"segment", chunk.segment},
                          {"first_frame", chunk.first_frame},
                          {"millimetres", frames},
                          {"segment_end", chunk.segment_end}});
}

std::optional<StudioSession::Clock::time_point> StudioSession::due() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (ended_ || queue_.empty()) return std::nullopt;
  if (queue_.front().interrupt) return queue_.front().received;
  return played_until_ - seconds(options_.lead_seconds);
}

void StudioSession::cut_at_the_playing_token(int64_t by) {
  const double left_s = std::max(0.0, seconds_between(Clock::now(), played_until_));
  const int64_t playing = std::max<int64_t>(0, frames_ - std::llround(std::ceil(left_s * fps())));
  // The frame after the one on screen: the cut falls at the end of the token playing.
  const int64_t cut = stream_.rewind(playing + 1);
  if (cut >= frames_) return;  // nothing generated beyond it
  write_files(cut, [&] { files_.truncate(cut); });
  played_until_ -= seconds(static_cast<double>(frames_ - cut) / fps());
  frames_ = cut;
  append_event("cut", {{"from_frame", cut}, {"playing_frame", playing}, {"by", by}});
}

void StudioSession::generate_next() {
  std::unique_lock<std::mutex> lock(mutex_);
  if (ended_ || queue_.empty()) return;
  current_ = queue_.front();
  queue_.pop_front();
  if (current_->interrupt) cut_at_the_playing_token(current_->id);
  const auto started = Clock::now();
  append_event("started", {{"id", current_->id},
                           {"text", current_->instruction.text},
                           {"first_frame", frames_},
                           {"waited_s", seconds_between(current_->received, started)}});
  const stream::Instruction instruction = current_->instruction;
  lock.unlock();
  std::optional<stream::SegmentTiming> timing;
  std::string error;
  try {
    timing = stream_.generate(instruction);
  } catch (const std::exception& e) {
    error = e.what();
  }
  lock.lock();
  if (timing) {
    ++finished_;
    timings_.push_back(*timing);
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

std::vector<Event> StudioSession::events_after(int64_t after_id, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(mutex_);
  last_active_ = Clock::now();
  const auto available = [&] { return next_event_ - 1 > after_id; };
  changed_.wait_for(lock, timeout, [&] { return ended_ || available(); });
  if (ended_ || !available()) return {};
  std::vector<Event> out;
  const int64_t first_held = events_.front().id;
  if (after_id + 1 < first_held) {
    int64_t first_frame = frames_;
    for (const Event& e : events_)
      if (e.type == "frames") {
        first_frame = nlohmann::json::parse(e.data)["first_frame"].get<int64_t>();
        break;
      }
    out.push_back({0, "gap", nlohmann::json{{"first_id", first_held}, {"first_frame", first_frame}}.dump(), 0});
  }
  out.insert(out.end(), events_.begin() + std::max<int64_t>(0, after_id + 1 - first_held), events_.end());
  return out;
}

Event StudioSession::hello() const {
  const auto& parents = motion::Skeleton::parents();
  const double longest = static_cast<double>(generator_.max_tokens() * generator_.frames_per_token()) / fps();
  const std::lock_guard<std::mutex> lock(mutex_);
  const nlohmann::json data = {{"session", id_},
                               {"fps", fps()},
                               {"frames", frames_},
                               {"parents", std::vector<int>(parents.begin(), parents.end())},
                               {"max_seconds", longest},
                               {"max_text_chars", options_.max_text_chars},
                               {"queue_limit", options_.queue_limit},
                               {"history_seconds", options_.history_seconds}};
  return {0, "hello", data.dump(), 0};
}

nlohmann::json StudioSession::state() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  nlohmann::json queue = nlohmann::json::array();
  for (const Pending& p : queue_) queue.push_back({{"id", p.id}, {"text", p.instruction.text}});
  return {{"session", id_},
          {"queue", queue},
          {"generating", current_ ? nlohmann::json{{"id", current_->id}, {"text", current_->instruction.text}}
                                  : nlohmann::json(nullptr)},
          {"finished", finished_},
          {"failed", failed_},
          {"frames", frames_},
          {"files_error", files_error_ ? nlohmann::json(*files_error_) : nlohmann::json(nullptr)},
          {"events", next_event_ - 1},
          {"events_held", events_.size()},
          {"underruns", underruns_},
          {"underrun_s", underrun_s_}};
}

Playback StudioSession::playback() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return {played_until_, static_cast<int64_t>(queue_.size()), current_.has_value(), underruns_, underrun_s_};
}

int64_t StudioSession::frames() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return frames_;
}

std::variant<std::optional<GrowingFile::View>, Refusal> StudioSession::file(const std::string& name) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (files_error_) return files_stopped();
  if (ended_) return std::optional<GrowingFile::View>();
  return files_.view(name);
}

Refusal StudioSession::files_stopped() const { return {507, "the session's files stopped: " + *files_error_}; }

std::optional<Refusal> StudioSession::write_viewer(const std::filesystem::path& path) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (files_error_) return files_stopped();
  files_.write_viewer(path, "motionstream studio");
  return std::nullopt;
}

StudioSession::Clock::time_point StudioSession::last_active() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_active_;
}

void StudioSession::end() {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (ended_) return;
  ended_ = true;
  queue_.clear();
  changed_.notify_all();
  if (files_.frames() == 0 || files_error_) return;
  try {
    files_.finish(timings_);
  } catch (const std::exception& e) {  // a full disk now: the .partial files keep what was written
    files_error_ = e.what();
    spdlog::warn("session {}: {}", id_, e.what());
  }
}

bool StudioSession::ended() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return ended_;
}

}  // namespace ms::serve
