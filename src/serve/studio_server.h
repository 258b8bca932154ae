// The HTTP side of `motionstream serve` (cpp-httplib): the studio page, instructions in,
// frames out as Server-Sent Events, the motion so far as downloads. Every bad request
// gets a JSON {"error": ...} with a 4xx status; nothing a client sends stops the server.
//
//   GET  /                    the studio page (src/serve/studio_page.h)
//   POST /api/instructions    {"text": "...", "seconds": 3.0 (optional)} -> 202 {"id": N}
//   GET  /api/events          text/event-stream: hello, then queued / started / frames /
//                             finished / failed events from the first (or Last-Event-ID)
//   GET  /api/state           queue, instruction in progress, counts, pages watching
//   GET  /api/motion.npy | joints.npy | motion.bvh | motion.html   the motion so far
#pragma once
#include <cstdint>
#include <memory>
#include <string>

#include "src/serve/studio_session.h"

namespace ms::serve {

struct ServerOptions {
  std::string host = "127.0.0.1";  // loopback unless another address is asked for
  int port = 8080;                 // 0: any free port
  int64_t max_watchers = 16;       // event streams open at once; more get 503
  int64_t max_body_bytes = 4096;   // larger request bodies get 413
};

class StudioServer {
 public:
  // Binds the port (UsageError naming host:port when it cannot).
  StudioServer(StudioSession& session, ServerOptions options);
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
