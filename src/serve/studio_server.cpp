#include "src/serve/studio_server.h"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>

#include "src/export/bvh.h"
#include "src/export/html_viewer.h"
#include "src/serve/connection_threads.h"
#include "src/serve/studio_page.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"

// After Eigen: <resolv.h>, which httplib includes, defines a macro `_res` that Eigen's
// headers use as a parameter name.
#include <httplib.h>

namespace ms::serve {
namespace {

void answer_error(httplib::Response& res, int status, const std::string& message) {
  res.status = status;
  res.set_content(nlohmann::json{{"error", message}}.dump(), "application/json");
}

std::string format_event(const Event& e) {
  return (e.id > 0 ? fmt::format("id: {}\n", e.id) : std::string()) + "event: " + e.type + "\ndata: " + e.data + "\n\n";
}

// What TaskQueue::enqueue answers for a task taken: nothing, or true from cpp-httplib 0.15 on.
template <typename Result>
Result taken() {
  if constexpr (std::is_same_v<Result, bool>) return true;
}

// httplib's TaskQueue on ConnectionThreads.
class ConnectionQueue : public httplib::TaskQueue {
 public:
  explicit ConnectionQueue(size_t max_threads) : threads_(max_threads) {}
  using Enqueued = decltype(std::declval<httplib::TaskQueue&>().enqueue(std::function<void()>()));
  Enqueued enqueue(std::function<void()> task) override {
    threads_.run(std::move(task));
    return taken<Enqueued>();
  }
  void shutdown() override { threads_.shutdown(); }
  size_t threads() const { return threads_.threads(); }

 private:
  ConnectionThreads threads_;
};

}  // namespace

struct StudioServer::Impl {
  SessionHub& hub;
  ServerOptions options;
  httplib::Server server;
  int port = 0;
  std::atomic<int64_t> watchers{0};
  std::atomic<int64_t> downloads{0};
  std::atomic<ConnectionQueue*> connections{nullptr};  // made by httplib when it listens
  socket_t listening_socket = INVALID_SOCKET;
  ScratchDirectory scratch{"motionstream_serve"};
  // httplib's stop() does nothing until listen has started its loop: a stop() that comes
  // first (a test's quick teardown, SIGTERM at start-up) must keep run() from listening,
  // or wait for the loop to start (found by the sanitizer build, whose timing exposed it).
  std::mutex lifecycle;
  bool stopped = false, running = false;

  Impl(SessionHub& h, ServerOptions o) : hub(h), options(std::move(o)) {}

  void routes();
  // The session a route names (its first match), or the default one; null after a 404.
  std::shared_ptr<StudioSession> session_of(const httplib::Request& req, httplib::Response& res);
  void instructions(StudioSession& session, const httplib::Request& req, httplib::Response& res);
  void events(std::shared_ptr<StudioSession> session, const httplib::Request& req, httplib::Response& res);
  void download(const StudioSession& session, const std::string& name, httplib::Response& res);
};

std::shared_ptr<StudioSession> StudioServer::Impl::session_of(const httplib::Request& req, httplib::Response& res) {
  const std::string id = req.matches.size() > 1 ? req.matches[1].str() : SessionHub::kDefaultSession;
  std::shared_ptr<StudioSession> session = hub.find(id);
  if (!session) answer_error(res, 404, "no session " + id + " (it ended, expired, or never was)");
  return session;
}

void StudioServer::Impl::instructions(StudioSession& session, const httplib::Request& req, httplib::Response& res) {
  const auto body = nlohmann::json::parse(req.body, nullptr, /*allow_exceptions=*/false);
  if (body.is_discarded() || !body.is_object())
    return answer_error(res, 400, "the body must be a JSON object such as {\"text\": \"a person walks\", \"seconds\": 3}");
  if (!body.contains("text") || !body["text"].is_string()) return answer_error(res, 400, "\"text\" must be a string");
  std::optional<double> seconds;
  if (body.contains("seconds") && !body["seconds"].is_null()) {
    if (!body["seconds"].is_number()) return answer_error(res, 400, "\"seconds\" must be a number or null");
    seconds = body["seconds"].get<double>();
  }
  bool interrupt = false;
  if (body.contains("interrupt") && !body["interrupt"].is_null()) {
    if (!body["interrupt"].is_boolean()) return answer_error(res, 400, "\"interrupt\" must be true or false");
    interrupt = body["interrupt"].get<bool>();
  }
  const auto outcome = session.submit(body["text"].get<std::string>(), seconds, interrupt);
  if (const Refusal* refusal = std::get_if<Refusal>(&outcome)) return answer_error(res, refusal->status, refusal->message);
  res.status = 202;
  res.set_content(nlohmann::json{{"id", std::get<int64_t>(outcome)}}.dump(), "application/json");
}

void StudioServer::Impl::events(std::shared_ptr<StudioSession> session, const httplib::Request& req,
                                httplib::Response& res) {
  if (++watchers > options.max_watchers) {
    --watchers;
    return answer_error(res, 503, fmt::format("{} pages are watching already, the most this server allows", options.max_watchers));
  }
  int64_t cursor = 0;
  if (req.has_header("Last-Event-ID")) {
    try {
      cursor = std::max<int64_t>(0, std::stoll(req.get_header_value("Last-Event-ID")));
    } catch (const std::exception&) {
      cursor = 0;
    }
  }
  res.set_header("Cache-Control", "no-cache");
  auto position = std::make_shared<int64_t>(cursor);
  auto greeted = std::make_shared<bool>(false);
  // A watcher keeps its session from expiring: it asks at least three times per idle period.
  const auto wait = std::chrono::milliseconds(
      std::clamp<int64_t>(static_cast<int64_t>(hub.options().idle_seconds * 1000.0 / 3.0), 10, 10000));
  res.set_chunked_content_provider(
      "text/event-stream",
      [session, position, greeted, wait](size_t, httplib::DataSink& sink) {
        std::string out;
        if (!*greeted) {
          out = format_event(session->hello());
          *greeted = true;
        }
        for (const Event& e : session->events_after(*position, wait)) {
          out += format_event(e);
          if (e.id > 0) *position = e.id;
        }
        if (session->ended()) {
          if (!out.empty()) sink.write(out.data(), out.size());
          sink.done();
          return true;
        }
        if (out.empty()) out = ": still here\n\n";  // a comment: keeps proxies and dead-peer detection honest
        return sink.write(out.data(), out.size());  // false: the page went away; the connection closes
      },
      [this](bool) { --watchers; });
}

void StudioServer::Impl::download(const StudioSession& session, const std::string& name, httplib::Response& res) {
  if (session.frames() == 0) return answer_error(res, 404, "no motion yet: send an instruction first");
  res.set_header("Content-Disposition", "attachment; filename=\"" + name + "\"");
  if (name == "motion.html") {  // the newest viewer_seconds: bounded, made now
    const std::filesystem::path file = scratch.path() / fmt::format("{}-{}", ++downloads, name);
    if (const auto refusal = session.write_viewer(file)) return answer_error(res, refusal->status, refusal->message);
    res.set_content(read_file(file), "text/html");
    std::filesystem::remove(file);
    return;
  }
  // Read from the session's file as it stood, a piece at a time: never the whole in memory.
  const auto file = session.file(name);
  if (const Refusal* refusal = std::get_if<Refusal>(&file)) return answer_error(res, refusal->status, refusal->message);
  const std::optional<GrowingFile::View>& view = std::get<std::optional<GrowingFile::View>>(file);
  if (!view) return answer_error(res, 404, "the session has ended");
  res.set_content_provider(static_cast<size_t>(view->size()), name == "motion.bvh" ? "text/plain" : "application/octet-stream",
                           [view](size_t offset, size_t length, httplib::DataSink& sink) {
                             const std::string bytes = view->read(offset, std::min<size_t>(length, 1 << 20));
                             return sink.write(bytes.data(), bytes.size());
                           });
}

void StudioServer::Impl::routes() {
  server.set_payload_max_length(static_cast<size_t>(options.max_body_bytes));
  // SO_REUSEADDR only: httplib's default also sets SO_REUSEPORT, with which a second
  // server on the same port starts silently and the kernel splits the pages between them.
  server.set_socket_options([this](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
    listening_socket = sock;
  });
  // A thread per connection (ConnectionThreads): event streams and slow senders hold one
  // each without keeping other requests waiting.
  server.new_task_queue = [this] {
    auto* queue = new ConnectionQueue(static_cast<size_t>(options.max_connections));
    connections = queue;
    return queue;
  };
  server.set_keep_alive_max_count(100);
  server.set_read_timeout(10, 0);
  server.set_write_timeout(10, 0);  // a page that stops reading is dropped, not waited for

  server.Get("/", [](const httplib::Request&, httplib::Response& res) { res.set_content(studio_page(), "text/html"); });
  server.Get("/api/health", [this](const httplib::Request&, httplib::Response& res) {
    const ConnectionQueue* queue = connections;
    res.set_content(nlohmann::json{{"ok", !hub.stopping()},
                                   {"sessions_open", hub.open_sessions()},
                                   {"watchers", watchers.load()},
                                   {"connection_threads", queue ? queue->threads() : 0}}
                        .dump(),
                    "application/json");
  });
  server.Post("/api/sessions", [this](const httplib::Request&, httplib::Response& res) {
    const auto opened = hub.open();
    if (const Refusal* refusal = std::get_if<Refusal>(&opened)) return answer_error(res, refusal->status, refusal->message);
    res.status = 201;
    res.set_content(nlohmann::json{{"id", std::get<std::shared_ptr<StudioSession>>(opened)->id()}}.dump(),
                    "application/json");
  });
  server.Delete(R"(/api/sessions/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    const std::string id = req.matches[1].str();
    if (id == SessionHub::kDefaultSession) return answer_error(res, 400, "the default session cannot be ended");
    if (!hub.close(id)) return answer_error(res, 404, "no session " + id + " (it ended, expired, or never was)");
    res.set_content(nlohmann::json{{"ended", id}}.dump(), "application/json");
  });
  // Each session route twice: under /api/sessions/ID/ and, for the default session, /api/.
  const auto both = [&](auto add, const std::string& tail, auto handler) {
    (server.*add)("/api/sessions/([^/]+)/" + tail, handler);
    (server.*add)("/api/" + tail, handler);
  };
  using Route = httplib::Server& (httplib::Server::*)(const std::string&, httplib::Server::Handler);
  const Route get = &httplib::Server::Get, post = &httplib::Server::Post;
  both(post, "instructions", [this](const httplib::Request& req, httplib::Response& res) {
    if (const auto session = session_of(req, res)) instructions(*session, req, res);
  });
  both(get, "events", [this](const httplib::Request& req, httplib::Response& res) {
    if (const auto session = session_of(req, res)) events(session, req, res);
  });
  both(get, "state", [this](const httplib::Request& req, httplib::Response& res) {
    const auto session = session_of(req, res);
    if (!session) return;
    nlohmann::json state = session->state();
    state["watchers"] = watchers.load();
    state["sessions_open"] = hub.open_sessions();
    res.set_content(state.dump(), "application/json");
  });
  for (const std::string name : {"motion.npy", "joints.npy", "motion.bvh", "motion.html"})
    both(get, name, [this, name](const httplib::Request& req, httplib::Response& res) {
      if (const auto session = session_of(req, res)) download(*session, name, res);
    });
  server.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;  // a handler's own message
    if (res.status == 404) answer_error(res, 404, "no such path: " + req.method + " " + req.path);
    else if (res.status == 413) answer_error(res, 413, "the request body is too large");
    else answer_error(res, res.status, fmt::format("request refused (HTTP {})", res.status));
  });
  server.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr error) {
    std::string message = "internal error";
    try {
      std::rethrow_exception(error);
    } catch (const std::exception& e) {
      message = e.what();
    } catch (...) {
    }
    answer_error(res, 500, message);
  });
}

StudioServer::StudioServer(SessionHub& hub, ServerOptions options)
    : impl_(std::make_unique<Impl>(hub, std::move(options))) {
  impl_->routes();
  const ServerOptions& o = impl_->options;
  impl_->port = o.port == 0 ? impl_->server.bind_to_any_port(o.host) : (impl_->server.bind_to_port(o.host, o.port) ? o.port : -1);
  if (impl_->port <= 0)
    throw UsageError(fmt::format("cannot listen on {}:{} (in use, or not an address of this host)", o.host, o.port));
  // httplib listens with a backlog of 5 (compiled into Debian's library): a burst of
  // connections beyond it waits for the clients' SYN retries (1 s, 3 s, ...) even while
  // threads are free. Listening again on the bound socket sets a longer one.
  if (impl_->listening_socket != INVALID_SOCKET) ::listen(impl_->listening_socket, 1024);
}

StudioServer::~StudioServer() { stop(); }

int StudioServer::port() const { return impl_->port; }

std::string StudioServer::url() const {
  const std::string& host = impl_->options.host;
  return fmt::format("http://{}:{}/", host.find(':') != std::string::npos ? "[" + host + "]" : host, impl_->port);
}

void StudioServer::run() {
  {
    std::lock_guard<std::mutex> lock(impl_->lifecycle);
    if (impl_->stopped) return;
    impl_->running = true;
  }
  impl_->server.listen_after_bind();
  impl_->connections = nullptr;  // httplib has deleted its queue
  std::lock_guard<std::mutex> lock(impl_->lifecycle);
  impl_->running = false;
}

void StudioServer::stop() {
  impl_->hub.stop();  // ends the sessions: their event streams wake and end
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(impl_->lifecycle);
      impl_->stopped = true;
      if (!impl_->running || impl_->server.is_running()) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));  // run() is about to start listening
  }
  impl_->server.stop();
}

}  // namespace ms::serve
