// The HTTP side of `motionstream serve` (cpp-httplib): the studio page, sessions,
// instructions in, frames out as Server-Sent Events, the motion so far as downloads.
// Every bad request gets a JSON {"error": ...} with a 4xx or 503 status; nothing a
// client sends stops the server. docs/studio.md documents the API for programs.
//
//   GET    /                                  the studio page (src/serve/studio_page.h)
//   GET    /api/health                        200 {"ok", "sessions_open", "watchers", "connection_threads"}
//   POST   /api/sessions                      -> 201 {"id": ID}: a session of its own
//   DELETE /api/sessions/ID                   ends it (its files stay under the sessions folder)
//   POST   /api/sessions/ID/instructions      {"text": "...", "seconds": 3.0 (optional)} -> 202 {"id": N}
//   GET    /api/sessions/ID/events            text/event-stream: hello, then queued / started /
//                                             frames / finished / failed events from the first
//                                             held (or after Last-Event-ID; `gap` if older)
//   GET    /api/sessions/ID/state             queue, instruction in progress, counts
//   GET    /api/sessions/ID/motion.npy | joints.npy | motion.bvh | motion.html   the motion so far
//   The same without "sessions/ID" (/api/instructions, /api/events, ...): the default session.
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include "src/serve/session_hub.h"

namespace ms::serve {

struct ServerOptions {
  std::string host = "127.0.0.1";  // loopback unless another address is asked for
  int port = 8080;                 // 0: any free port
  int64_t max_watchers = 16;       // event streams open at once, all sessions; more get 503
  int64_t max_body_bytes = 4096;   // larger request bodies get 413
  int64_t max_connections = 512;   // connections served at once (a thread each); more wait
};

class StudioServer {
 public:
  // Binds the port (UsageError naming host:port when it cannot).
  StudioServer(SessionHub& sessions, ServerOptions options);
  ~StudioServer();
  int port() const;
  std::string url() const;
  // Serves until stop(); stop() may be called from any thread.
  void run();
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ms::serve
