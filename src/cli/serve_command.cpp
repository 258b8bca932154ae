// motionstream serve: the live streaming studio. One process holds the trained pipeline
// of a run directory and the streaming engine, and serves the studio page (src/serve/).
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
  const serve::StudioOptions studio_defaults;
  options.add_options()("host", "Address to listen on (loopback unless another is asked for)",
                        cxxopts::value<std::string>()->default_value(server_defaults.host))(
      "port", "Port (0: any free port)", cxxopts::value<int>()->default_value(std::to_string(server_defaults.port)))(
      "queue-limit", "Instructions that may wait; more are refused",
      cxxopts::value<int64_t>()->default_value(std::to_string(studio_defaults.queue_limit)))(
      "lead", "Seconds of motion left to play when the next instruction is generated",
      cxxopts::value<double>()->default_value(fmt::format("{}", studio_defaults.lead_seconds)))(
      "max-watchers", "Pages that may watch at once",
      cxxopts::value<int64_t>()->default_value(std::to_string(server_defaults.max_watchers)));
  add_random_weights_option(options);
  auto args = parse_or_throw(options, argc, argv);
  const int port = args["port"].as<int>();
  if (port < 0 || port > 65535) throw UsageError(fmt::format("--port {}: expected 0..65535", port));
  serve::StudioOptions studio;
  studio.queue_limit = args["queue-limit"].as<int64_t>();
  studio.lead_seconds = args["lead"].as<double>();
  if (studio.queue_limit < 1) throw UsageError("--queue-limit must be at least 1");
  if (!(studio.lead_seconds >= 0 && studio.lead_seconds <= 86400)) throw UsageError("--lead must be between 0 and 86400 seconds");
  serve::ServerOptions server_options;
  server_options.host = args["host"].as<std::string>();
  server_options.port = port;
  server_options.max_watchers = args["max-watchers"].as<int64_t>();
  if (server_options.max_watchers < 1) throw UsageError("--max-watchers must be at least 1");

  GeneratorContext pipeline(args);
  serve::StudioSession session(pipeline.generator(), studio);
  serve::StudioServer server(session, server_options);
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
  std::cout << "stopped: " << session.state()["finished"].get<int64_t>() << " instructions streamed, "
            << session.recording().joints.rows() << " frames" << std::endl;
  return 0;
}

const CommandRegistration registration("serve", "Live streaming studio: a browser page that streams motion from text",
                                       run_serve);

}  // namespace
}  // namespace ms::cli
