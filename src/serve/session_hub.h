// The sessions of one `motionstream serve` and the one engine that generates for them.
//
// One set of model weights serves every session: the engine is one thread, so the
// generator (and the kernel backend under it) runs one instruction at a time, as its
// concurrency contract asks. It takes the due instruction of the session whose
// already-generated motion runs out first (earliest deadline first), so a session far
// ahead never delays one about to run dry.
//
// Sessions are opened by clients and end when deleted, when idle for `idle_seconds` (no
// instruction, no reader, no frame), or with the hub. The "default" session serves the
// routes without a session id and never expires. An ended session's folder stays under
// `sessions_dir`; the newest `keep_sessions` of them are kept, older ones deleted.
#pragma once
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <variant>
#include <vector>

#include "src/serve/studio_session.h"

namespace ms::serve {

struct HubOptions {
  StudioOptions studio;
  std::filesystem::path sessions_dir;  // session ID's files: sessions_dir/ID
  double idle_seconds = 600;
  int64_t max_sessions = 32;   // open at once, the default session not counted
  int64_t keep_sessions = 100;  // folders of ended sessions kept
};

class SessionHub {
 public:
  static constexpr const char* kDefaultSession = "default";

  SessionHub(pipeline::TextToMotion& generator, HubOptions options);
  ~SessionHub();  // stop(), then every session ends
  SessionHub(const SessionHub&) = delete;
  SessionHub& operator=(const SessionHub&) = delete;

  // A new session, or 503 when `max_sessions` are open.
  std::variant<std::shared_ptr<StudioSession>, Refusal> open();
  // The open session of that id (kDefaultSession included), or null.
  std::shared_ptr<StudioSession> find(const std::string& id) const;
  bool close(const std::string& id);  // false: no such open session
  int64_t open_sessions() const;      // the default one not counted
  const HubOptions& options() const { return options_; }

  // The engine stops after the instruction in progress; sessions stop taking instructions.
  void stop();
  bool stopping() const;

 private:
  void run();
  void wake();
  // Ends these sessions, then deletes the oldest ended folders beyond keep_sessions.
  void retire(const std::vector<std::shared_ptr<StudioSession>>& ended_sessions);
  std::shared_ptr<StudioSession> make_session(const std::string& id);

  pipeline::TextToMotion& generator_;
  const HubOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable work_;
  std::map<std::string, std::shared_ptr<StudioSession>> sessions_;
  bool stopping_ = false;
  std::thread engine_;
};

}  // namespace ms::serve
