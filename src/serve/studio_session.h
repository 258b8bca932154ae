// One client's stream in `motionstream serve`: its own MotionStream (memory tokens,
// decoder state, root state), its queue of instructions, its pacing, a bounded log of
// what happened as Server-Sent Events, and its files, written as the frames come.
// Sessions have no thread: the server's one engine (session_hub.h) generates for
// whichever session's motion runs out first.
//
// Pacing: a session's stream is played back in real time from its first frame. Its next
// queued instruction is due when the motion already produced has less than
// `lead_seconds` left to play, so an instruction typed while another plays waits in the
// queue (and can still be seen there), and a stream left idle continues from where it
// stopped as soon as an instruction arrives.
//
// Bounded for a long run: the event log holds the newest `history_seconds` of motion (a
// reader from before it gets a `gap` event first), and the motion itself lives in the
// session's folder (motion.npy, joints.npy, motion.bvh as in `motionstream stream`),
// which downloads read as it grows. When a file cannot be written (a full disk) the
// session says so once (a `files_failed` event) and streams on without its files. Readers never hold up the engine: it appends under
// the session's mutex; each reader copies what is new since its cursor.
#pragma once
#include <nlohmann/json.hpp>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "src/stream/motion_stream.h"
#include "src/stream/stream_files.h"

namespace ms::serve {

struct StudioOptions {
  int64_t queue_limit = 8;        // instructions waiting; more are refused with "queue full"
  int64_t max_text_chars = 300;   // longer instructions are refused
  double lead_seconds = 1.0;      // motion left to play when the next instruction is generated
  double history_seconds = 600;   // motion whose events a reader can still catch up on
  double viewer_seconds = 600;    // motion.html shows the newest this many seconds
};

// One Server-Sent Event: `id: <id>`, `event: <type>`, `data: <json>`.
struct Event {
  int64_t id = 0;
  std::string type;
  std::string data;  // JSON text
  int64_t frames = 0;  // frames in the stream once it happened
};

// Why a request was not accepted; `status` is the HTTP status it answers.
struct Refusal {
  int status = 400;
  std::string message;
};

// What a client needs to send its next instruction in time, and whether it came in time.
struct Playback {
  std::chrono::steady_clock::time_point played_until;  // the end of the motion so far, played in real time
  int64_t waiting = 0;  // instructions queued
  bool generating = false;
  // Times the motion ran out while an instruction sent before that was not yet streaming,
  // and for how long in all.
  int64_t underruns = 0;
  double underrun_s = 0;
};

class StudioSession {
 public:
  using Clock = std::chrono::steady_clock;
  // Files go to `dir`, made by the first frames. `on_work` is called (without the
  // session's lock) when an instruction is queued: the engine's wake-up.
  StudioSession(std::string id, pipeline::TextToMotion& generator, StudioOptions options, std::filesystem::path dir,
                std::function<void()> on_work);
  ~StudioSession();  // end()
  StudioSession(const StudioSession&) = delete;
  StudioSession& operator=(const StudioSession&) = delete;

  const std::string& id() const { return id_; }
  const std::filesystem::path& dir() const { return dir_; }
  double fps() const { return generator_.fps(); }

  // Checks and queues an instruction; its id on success. An interrupt goes first in the
  // queue, is due at once, and replaces what follows the token now playing (a `cut`
  // event names the first frame replaced): the new motion continues from what was
  // played, its memory tokens those of the played tokens.
  std::variant<int64_t, Refusal> submit(const std::string& text, std::optional<double> seconds,
                                        bool interrupt = false);
  // Events after `after_id` (0: from the first still held), waiting up to `timeout` for
  // one; empty when none came or the session ended. A cursor older than the window gets
  // a `gap` event (id 0) naming the first frame and event still held, then the window.
  std::vector<Event> events_after(int64_t after_id, std::chrono::milliseconds timeout) const;
  // The first event every reader gets: session, frame rate, skeleton, limits, frames so far.
  Event hello() const;
  nlohmann::json state() const;  // queue, instruction in progress, counts
  Playback playback() const;
  int64_t frames() const;
  // A file of the motion so far (motion.npy, joints.npy, motion.bvh); none before the
  // first frames or after end(). A Refusal (507) once the files have stopped.
  std::variant<std::optional<GrowingFile::View>, Refusal> file(const std::string& name) const;
  // motion.html of the newest frames; a Refusal (507) once the files have stopped.
  std::optional<Refusal> write_viewer(const std::filesystem::path& path) const;

  // The engine's side. When the first queued instruction is due; none when none is.
  std::optional<Clock::time_point> due() const;
  // Generates the first queued instruction (if any) to its last frame.
  void generate_next();
  Clock::time_point last_active() const;  // the last instruction, read or frame
  // No more instructions; readers end; the files get their final names, motion.html and
  // timing.json (a failure to write them is logged: the .partial files stay). An
  // instruction being generated runs on, its frames dropped. Never throws.
  void end();
  bool ended() const;

 private:
  struct Pending {
    int64_t id;
    stream::Instruction instruction;
    Clock::time_point received;
    bool interrupt = false;
  };
  void cut_at_the_playing_token(int64_t by);  // with mutex_ held, on the engine's thread
  // Runs `write` on the files unless they have stopped; a failure stops them, with a
  // files_failed event at `frame` (mutex_ held).
  void write_files(int64_t frame, const std::function<void()>& write);
  Refusal files_stopped() const;  // the 507 for a download once they have
  void append_event(const std::string& type, nlohmann::json data);  // with mutex_ held
  void on_frames(const stream::FrameChunk& chunk);

  const std::string id_;
  pipeline::TextToMotion& generator_;
  const StudioOptions options_;
  const std::filesystem::path dir_;
  const std::function<void()> on_work_;
  stream::MotionStream stream_;  // the engine's alone

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::deque<Pending> queue_;
  std::optional<Pending> current_;
  std::deque<Event> events_;
  int64_t next_event_ = 1, next_id_ = 1, finished_ = 0, failed_ = 0, underruns_ = 0, frames_ = 0;
  double underrun_s_ = 0;
  stream::StreamFiles files_;
  // Why the files stopped (a full disk); the stream goes on without them.
  std::optional<std::string> files_error_;
  std::vector<stream::SegmentTiming> timings_;  // for timing.json
  // When the motion produced so far has played to its end, in real time.
  Clock::time_point played_until_{};
  mutable Clock::time_point last_active_;
  bool ended_ = false;
};

}  // namespace ms::serve
