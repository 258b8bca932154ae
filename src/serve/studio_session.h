// The live streaming studio's engine (`motionstream serve`): one MotionStream fed from a
// bounded queue of instructions on its own thread, paced to real time, and a log of what
// happened as Server-Sent Events that any number of pages read at their own speed.
//
// Pacing: the stream is played back in real time from the moment its first frame exists.
// The next queued instruction is generated when the motion already produced has less than
// `lead_seconds` left to play, so an instruction typed while another one plays waits in
// the queue (and can still be seen there), and a stream left idle continues from where it
// stopped as soon as an instruction arrives.
//
// Readers never hold up the engine: the engine only appends to the log under a mutex;
// each reader copies what is new since its own cursor and writes it out on its own thread.
#pragma once
#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "src/stream/motion_stream.h"

namespace ms::serve {

struct StudioOptions {
  int64_t queue_limit = 8;       // instructions waiting; more are refused with "queue full"
  int64_t max_text_chars = 300;  // longer instructions are refused
  double lead_seconds = 1.0;     // motion left to play when the next instruction is generated
};

// One Server-Sent Event: `id: <id>`, `event: <type>`, `data: <json>`.
struct Event {
  int64_t id = 0;
  std::string type;
  std::string data;  // JSON text
};

// Why an instruction was not accepted; `status` is the HTTP status it answers.
struct Refusal {
  int status = 400;
  std::string message;
};

class StudioSession {
 public:
  StudioSession(pipeline::TextToMotion& generator, StudioOptions options);
  ~StudioSession();  // stops the engine after the instruction in progress
  StudioSession(const StudioSession&) = delete;
  StudioSession& operator=(const StudioSession&) = delete;

  // Checks and queues an instruction; its id on success.
  std::variant<int64_t, Refusal> submit(const std::string& text, std::optional<double> seconds);

  // Events after `after_id` (0: from the start), waiting up to `timeout` for one; empty
  // when none came or the session is stopping.
  std::vector<Event> events_after(int64_t after_id, std::chrono::milliseconds timeout) const;
  // The first event every reader gets: frame rate, skeleton, limits, frames so far.
  Event hello() const;
  // Queue, instruction in progress, counts: GET /api/state.
  nlohmann::json state() const;
  // The whole motion so far.
  stream::Recording recording() const;

  void stop();
  bool stopping() const { return stopping_; }
  double fps() const { return generator_.fps(); }

 private:
  struct Pending {
    int64_t id;
    stream::Instruction instruction;
    std::chrono::steady_clock::time_point received;
  };
  void run();
  void append_event(const std::string& type, nlohmann::json data);  // with mutex_ held
  void on_frames(const stream::FrameChunk& chunk);

  pipeline::TextToMotion& generator_;
  StudioOptions options_;
  stream::MotionStream stream_;

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::deque<Pending> queue_;
  std::optional<Pending> current_;
  std::vector<Event> events_;
  stream::Recording recording_;
  int64_t next_id_ = 1, finished_ = 0, failed_ = 0;
  // When the motion produced so far has played to its end, in real time.
  std::chrono::steady_clock::time_point played_until_{};
  std::atomic<bool> stopping_{false};
  std::thread engine_;
};

}  // namespace ms::serve
