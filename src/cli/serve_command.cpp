// motionstream serve: the motion server. One process holds the trained pipeline of a run
// directory and one engine that streams for every session, and serves the studio page
// and the API for programs (src/serve/, docs/studio.md).
#include <fmt/format.h>

#include <atomic>
#include <iostream>
#include <thread>

#include "src/cli/command_context.h"
#include "src/serve/studio_server.h"
#include "src/util/error.h"
#include "train/interrupt.h"

namespace ms::cli {
namespace {

int run_serve(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Serve the live streaming studio: type instructions in a browser and watch the motion "
                           "stream back as it is decoded. Ctrl-C (SIGINT) or SIGTERM stops it.");
  add_config_options(options);
  const serve::ServerOptions server_defaults;
  const serve::HubOptions hub_defaults;
  const serve::StudioOptions& studio_defaults = hub_defaults.studio;
  options.add_options()("host", "Address to listen on (loopback unless another is asked for)",
                        cxxopts::value<std::string>()->default_value(server_defaults.host))(
      "port", "Port (0: any free port)", cxxopts::value<int>()->default_value(std::to_string(server_defaults.port)))(
      "queue-limit", "Instructions that may wait in one session; more are refused",
      cxxopts::value<int64_t>()->default_value(std::to_string(studio_defaults.queue_limit)))(
      "lead", "Seconds of motion left to play when a session's next instruction is generated",
      cxxopts::value<double>()->default_value(fmt::format("{}", studio_defaults.lead_seconds)))(
      "max-watchers", "Event streams open at once, over all sessions",
      cxxopts::value<int64_t>()->default_value(std::to_string(server_defaults.max_watchers)))(
      "max-sessions", "Sessions open at once (the default one not counted); more get 503",
      cxxopts::value<int64_t>()->default_value(std::to_string(hub_defaults.max_sessions)))(
      "session-idle", "Seconds without an instruction, a watcher or a frame after which a session ends",
      cxxopts::value<double>()->default_value(fmt::format("{}", hub_defaults.idle_seconds)))(
      "keep-sessions", "Folders of ended sessions kept (the oldest beyond are deleted)",
      cxxopts::value<int64_t>()->default_value(std::to_string(hub_defaults.keep_sessions)))(
      "history-seconds", "Seconds of motion whose events a returning reader can catch up on",
      cxxopts::value<double>()->default_value(fmt::format("{}", studio_defaults.history_seconds)))(
      "sessions-dir", "Where each session's files go (default: RUN_DIR/sessions)", cxxopts::value<std::string>())(
      "max-connections", "Connections served at once, a thread each; more wait",
      cxxopts::value<int64_t>()->default_value(std::to_string(server_defaults.max_connections)));
  add_random_weights_option(options);
  auto args = parse_or_throw(options, argc, argv);
  const int port = args["port"].as<int>();
  if (port < 0 || port > 65535) throw UsageError(fmt::format("--port {}: expected 0..65535", port));
  serve::HubOptions hub_options;
  serve::StudioOptions& studio = hub_options.studio;
  studio.queue_limit = args["queue-limit"].as<int64_t>();
  studio.lead_seconds = args["lead"].as<double>();
  studio.history_seconds = args["history-seconds"].as<double>();
  hub_options.max_sessions = args["max-sessions"].as<int64_t>();
  hub_options.idle_seconds = args["session-idle"].as<double>();
  hub_options.keep_sessions = args["keep-sessions"].as<int64_t>();
  if (studio.queue_limit < 1) throw UsageError("--queue-limit must be at least 1");
  if (!(studio.lead_seconds >= 0 && studio.lead_seconds <= 86400)) throw UsageError("--lead must be between 0 and 86400 seconds");
  if (!(studio.history_seconds >= 1)) throw UsageError("--history-seconds must be at least 1");
  if (hub_options.max_sessions < 0) throw UsageError("--max-sessions must be at least 0");
  if (!(hub_options.idle_seconds >= 1)) throw UsageError("--session-idle must be at least 1 second");
  if (hub_options.keep_sessions < 0) throw UsageError("--keep-sessions must be at least 0");
  serve::ServerOptions server_options;
  server_options.host = args["host"].as<std::string>();
  server_options.port = port;
  server_options.max_watchers = args["max-watchers"].as<int64_t>();
  if (server_options.max_watchers < 1) throw UsageError("--max-watchers must be at least 1");
  server_options.max_connections = args["max-connections"].as<int64_t>();
  if (server_options.max_connections <= server_options.max_watchers)
    throw UsageError("--max-connections must be more than --max-watchers (each watcher holds a connection)");

  GeneratorContext pipeline(args);
  hub_options.sessions_dir = args.count("sessions-dir") ? std::filesystem::path(args["sessions-dir"].as<std::string>())
                                                        : std::filesystem::path(pipeline.config().run_dir) / "sessions";
  serve::SessionHub hub(pipeline.generator(), hub_options);
  serve::StudioServer server(hub, server_options);
  const train::InterruptGuard interrupt;
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    while (!done && !interrupt.requested()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    server.stop();
  });
  std::cout << "serving the studio at " << server.url() << " (Ctrl-C stops)" << std::endl;
  server.run();
  done = true;
  watcher.join();
  const nlohmann::json last = hub.find(serve::SessionHub::kDefaultSession)->state();
  std::cout << "stopped; the default session streamed " << last["finished"].get<int64_t>() << " instructions, "
            << last["frames"].get<int64_t>() << " frames; sessions' files are under " << hub_options.sessions_dir.string()
            << std::endl;
  return 0;
}

const CommandRegistration registration("serve", "Live streaming studio: a browser page that streams motion from text",
                                       run_serve);

}  // namespace
}  // namespace ms::cli
