// The live studio (src/serve): the engine behind `motionstream serve` on a tiny
// untrained pipeline, served on a free loopback port and driven over HTTP as pages and
// scripts would: events reach every watcher in order, the stream is paced to real time,
// bad requests and floods get clear errors, a stalled or vanished watcher holds nothing
// up, downloads hold the motion so far, and the page itself works in a real browser.
#include "src/serve/studio_server.h"

#include <gtest/gtest.h>

#include <thread>

#include "src/util/error.h"
#include "src/util/npy.h"
#include "tests/browser_check.h"
#include "tests/expect_error.h"
#include "tests/test_support.h"

// After Eigen: <resolv.h>, which httplib includes, defines a macro `_res` that Eigen's
// headers use as a parameter name.
#include <arpa/inet.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

namespace ms::serve {
namespace {

const std::vector<std::string> kCaptions = {"a person walks forward", "a person waves", "jumps up", "sits down"};

// A studio on a free port, serving from its own thread.
struct Studio {
  explicit Studio(const std::string& name, StudioOptions studio = no_pacing(), ServerOptions server = any_port())
      : dir(name),
        config(test::tiny_config(dir.path())),
        generator(pipeline::TextToMotion::untrained(train::text_to_motion_options(config), c10::Device(c10::kCPU), kCaptions)),
        session(*generator, studio),
        http(session, server),
        serving([this] { http.run(); }),
        client("127.0.0.1", http.port()) {
    client.set_read_timeout(60, 0);
  }
  ~Studio() {
    http.stop();
    serving.join();
  }
  static StudioOptions no_pacing() {
    StudioOptions o;
    o.lead_seconds = 1e6;  // every instruction is generated as soon as it is taken up
    return o;
  }
  static ServerOptions any_port() {
    ServerOptions o;
    o.port = 0;
    return o;
  }
  httplib::Result send(const std::string& text, double seconds = 1.0) {
    return client.Post("/api/instructions", nlohmann::json{{"text", text}, {"seconds", seconds}}.dump(),
                       "application/json");
  }

  test::ScratchDir dir;
  train::RunConfig config;
  std::unique_ptr<pipeline::TextToMotion> generator;
  StudioSession session;
  StudioServer http;
  std::thread serving;
  httplib::Client client;
};

struct ParsedEvent {
  int64_t id;
  std::string type;
  nlohmann::json data;
};

// Reads /api/events on its own connection until `done` holds for the events so far.
std::vector<ParsedEvent> watch(int port, const std::function<bool(const std::vector<ParsedEvent>&)>& done) {
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(60, 0);
  std::string buffer;
  std::vector<ParsedEvent> events;
  client.Get("/api/events", [&](const char* data, size_t length) {
    buffer.append(data, length);
    for (size_t end; (end = buffer.find("\n\n")) != std::string::npos; buffer.erase(0, end + 2)) {
      ParsedEvent e{0, "", nullptr};
      std::istringstream lines(buffer.substr(0, end));
      for (std::string line; std::getline(lines, line);) {
        if (line.rfind("id: ", 0) == 0) e.id = std::stoll(line.substr(4));
        if (line.rfind("event: ", 0) == 0) e.type = line.substr(7);
        if (line.rfind("data: ", 0) == 0) e.data = nlohmann::json::parse(line.substr(6));
      }
      if (!e.type.empty()) events.push_back(e);
    }
    return !done(events);
  });
  return events;
}

std::function<bool(const std::vector<ParsedEvent>&)> finished(int64_t n) {
  return [n](const std::vector<ParsedEvent>& events) {
    return std::count_if(events.begin(), events.end(), [](const ParsedEvent& e) {
             return e.type == "finished" || e.type == "failed";
           }) >= n;
  };
}

TEST(Serve, InstructionsStreamToEveryWatcherInOrder) {
  Studio studio("serve_order");
  std::vector<ParsedEvent> first, second;
  std::thread a([&] { first = watch(studio.http.port(), finished(3)); });
  std::thread b([&] { second = watch(studio.http.port(), finished(3)); });
  for (const char* text : {"a person walks forward", "a person waves", "jumps up"}) {
    const auto answer = studio.send(text, 1.0);
    ASSERT_TRUE(answer);
    EXPECT_EQ(answer->status, 202) << answer->body;
  }
  a.join();
  b.join();
  ASSERT_FALSE(first.empty());
  EXPECT_EQ(first[0].type, "hello");
  EXPECT_EQ(first[0].data["parents"].size(), 22u);
  EXPECT_DOUBLE_EQ(first[0].data["fps"].get<double>(), 20.0);

  // Both watchers saw the same events; ids count up from 1 after the greeting.
  ASSERT_EQ(first.size(), second.size());
  for (size_t i = 1; i < first.size(); ++i) {
    EXPECT_EQ(first[i].id, static_cast<int64_t>(i));
    EXPECT_EQ(first[i].type, second[i].type);
    EXPECT_EQ(first[i].data, second[i].data);
  }
  // Per instruction, in the order sent: started, frames (contiguous), finished.
  const int64_t per_instruction = 20;  // 1 s at 20 fps
  std::vector<int64_t> started, finished_ids;
  int64_t next_frame = 0;
  for (const auto& e : first) {
    if (e.type == "started") {
      started.push_back(e.data["id"]);
      EXPECT_EQ(e.data["first_frame"].get<int64_t>(), next_frame);
    } else if (e.type == "frames") {
      EXPECT_EQ(e.data["id"], started.back());
      EXPECT_EQ(e.data["first_frame"].get<int64_t>(), next_frame);
      for (const auto& frame : e.data["millimetres"]) EXPECT_EQ(frame.size(), 66u);
      next_frame += static_cast<int64_t>(e.data["millimetres"].size());
    } else if (e.type == "finished") {
      finished_ids.push_back(e.data["id"]);
      EXPECT_EQ(e.data["frames"].get<int64_t>(), per_instruction);
      EXPECT_GT(e.data["to_first_frame_s"].get<double>(), 0.0);
    }
  }
  EXPECT_EQ(started, (std::vector<int64_t>{1, 2, 3}));
  EXPECT_EQ(finished_ids, started);
  EXPECT_EQ(next_frame, 3 * per_instruction);
  const auto state = nlohmann::json::parse(studio.client.Get("/api/state")->body);
  EXPECT_EQ(state["finished"], 3);
  EXPECT_EQ(state["frames"], 3 * per_instruction);
  EXPECT_TRUE(state["queue"].empty());

  // A page that reconnects (EventSource sends Last-Event-ID) gets only what it missed.
  httplib::Client late("127.0.0.1", studio.http.port());
  std::string text;
  late.Get("/api/events", {{"Last-Event-ID", std::to_string(first.size() - 2)}}, [&](const char* d, size_t n) {
    text.append(d, n);
    return text.find("event: finished") == std::string::npos;
  });
  EXPECT_EQ(text.find("event: started"), std::string::npos) << text;
  EXPECT_NE(text.find("\"frames\":60"), std::string::npos) << text;  // the greeting tells where the stream is
  EXPECT_NE(text.find("id: " + std::to_string(first.size() - 1)), std::string::npos) << text;
}

TEST(Serve, PacesTheStreamToRealTime) {
  StudioOptions paced;
  paced.lead_seconds = 0.2;
  Studio studio("serve_paced", paced);
  std::thread sender([&] {
    studio.send("a person walks forward", 2.0);
    studio.send("a person waves", 1.0);
  });
  const auto events = watch(studio.http.port(), finished(2));
  sender.join();
  const auto first = std::find_if(events.begin(), events.end(), [](const ParsedEvent& e) { return e.type == "started"; });
  const auto second = std::find_if(first + 1, events.end(), [](const ParsedEvent& e) { return e.type == "started"; });
  ASSERT_NE(second, events.end());
  // The second instruction waited in the queue while most of the first one's 2 s played.
  EXPECT_GT(second->data["waited_s"].get<double>(), 1.5);
  EXPECT_LT(first->data["waited_s"].get<double>(), 1.0);
}

TEST(Serve, BadRequestsGetClearErrorsAndTheServerKeepsServing) {
  Studio studio("serve_errors");
  httplib::Client& c = studio.client;
  const auto expect = [&](const httplib::Result& r, int status, const std::string& words) {
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, status) << r->body;
    const auto body = nlohmann::json::parse(r->body, nullptr, false);
    ASSERT_TRUE(body.is_object()) << r->body;
    EXPECT_NE(body["error"].get<std::string>().find(words), std::string::npos) << r->body;
  };
  expect(c.Post("/api/instructions", "{not json", "application/json"), 400, "JSON object");
  expect(c.Post("/api/instructions", "[1, 2]", "application/json"), 400, "JSON object");
  expect(c.Post("/api/instructions", R"({"seconds": 2})", "application/json"), 400, "\"text\" must be a string");
  expect(c.Post("/api/instructions", R"({"text": 5})", "application/json"), 400, "\"text\" must be a string");
  expect(studio.send("   "), 400, "empty");
  expect(studio.send(std::string(301, 'a')), 400, "301 characters; at most 300");
  expect(studio.send("walk\x01"), 400, "control character");
  expect(c.Post("/api/instructions", R"({"text": "walk", "seconds": "long"})", "application/json"), 400, "number");
  expect(studio.send("walk", 0.1), 400, "seconds must be between 0.40 and");
  expect(studio.send("walk", 1e9), 400, "seconds must be between");
  expect(c.Post("/api/instructions", std::string(5000, ' '), "application/json"), 413, "too large");
  expect(c.Get("/nowhere"), 404, "no such path: GET /nowhere");
  expect(c.Get("/api/instructions"), 404, "no such path");
  expect(c.Get("/api/motion.npy"), 404, "no motion yet");
  const auto accepted = studio.send("a person walks forward");
  ASSERT_TRUE(accepted);
  EXPECT_EQ(accepted->status, 202);
  EXPECT_EQ(nlohmann::json::parse(accepted->body)["id"], 1);  // refused ones took no id
}

TEST(Serve, AFloodIsRefusedWithQueueFull) {
  // Paced with no lead: once the engine has taken the first instruction up, it waits for
  // its 0.4 s to play, far longer than the flood takes, so at most one leaves the queue.
  StudioOptions small;
  small.queue_limit = 3;
  small.lead_seconds = 0;
  Studio studio("serve_flood", small);
  int accepted = 0, refused = 0;
  for (int i = 0; i < 12; ++i) {
    const auto r = studio.send("a person walks forward", 0.4);
    ASSERT_TRUE(r);
    if (r->status == 202) ++accepted;
    if (r->status == 429) {
      ++refused;
      EXPECT_NE(r->body.find("queue is full (3 instructions waiting)"), std::string::npos) << r->body;
    }
  }
  EXPECT_EQ(accepted + refused, 12);
  EXPECT_GE(accepted, 3);  // the queue's worth, and the one the engine may have taken up
  EXPECT_LE(accepted, 4);
  watch(studio.http.port(), finished(accepted));  // every accepted one is streamed
  EXPECT_EQ(nlohmann::json::parse(studio.client.Get("/api/state")->body)["finished"], accepted);
}

// A raw connection that asks for the events and then never reads, with a tiny receive
// buffer so that the server's writes to it soon block.
int stalled_watcher(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  const int tiny = 1024;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &tiny, sizeof tiny);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  const std::string request = "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  EXPECT_EQ(::send(fd, request.data(), request.size(), 0), static_cast<ssize_t>(request.size()));
  return fd;
}

TEST(Serve, AStalledOrVanishedWatcherHoldsNothingUp) {
  ServerOptions few = Studio::any_port();
  few.max_watchers = 3;
  Studio studio("serve_stalled", Studio::no_pacing(), few);
  const int stalled = stalled_watcher(studio.http.port());
  {
    httplib::Client gone("127.0.0.1", studio.http.port());  // reads the greeting, then hangs up
    gone.Get("/api/events", [](const char*, size_t) { return false; });
  }
  for (int i = 0; i < 6; ++i) ASSERT_EQ(studio.send(kCaptions[static_cast<size_t>(i) % kCaptions.size()], 3.0)->status, 202);
  // A page that keeps up sees all six through, while the stalled one holds its own thread.
  const auto events = watch(studio.http.port(), finished(6));
  EXPECT_EQ(std::count_if(events.begin(), events.end(), [](const ParsedEvent& e) { return e.type == "finished"; }), 6);
  // The places of the watchers that went away are given back (the stalled one may keep
  // its place until its writes time out).
  const auto watchers = [&] { return nlohmann::json::parse(studio.client.Get("/api/state")->body)["watchers"].get<int64_t>(); };
  for (int i = 0; i < 150 && watchers() > 1; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  ASSERT_LE(watchers(), 1);
  // Filled up to the limit, one more page is refused.
  std::vector<std::unique_ptr<httplib::Client>> holders;
  std::vector<std::thread> holding;
  for (int64_t i = watchers(); i < few.max_watchers; ++i) {
    holders.push_back(std::make_unique<httplib::Client>("127.0.0.1", studio.http.port()));
    holding.emplace_back([&, client = holders.back().get()] {
      client->Get("/api/events", [&](const char*, size_t) { return !studio.session.stopping(); });
    });
  }
  for (int i = 0; i < 100 && watchers() < few.max_watchers; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto refused = httplib::Client("127.0.0.1", studio.http.port()).Get("/api/events");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 503);
  EXPECT_NE(refused->body.find("3 pages are watching already"), std::string::npos) << refused->body;
  studio.http.stop();
  for (auto& t : holding) t.join();
  ::close(stalled);
}

TEST(Serve, DownloadsHoldTheMotionSoFar) {
  Studio studio("serve_downloads");
  studio.send("a person walks forward", 1.0);
  studio.send("a person waves", 2.0);
  watch(studio.http.port(), finished(2));
  const auto joints = studio.client.Get("/api/joints.npy");
  ASSERT_EQ(joints->status, 200);
  const auto array = parse_npy<float>(joints->body, "joints.npy");
  EXPECT_EQ(array.shape, (std::vector<int64_t>{60, 22, 3}));
  const auto features = parse_npy<float>(studio.client.Get("/api/motion.npy")->body, "motion.npy");
  EXPECT_EQ(features.shape, (std::vector<int64_t>{60, 263}));
  const auto recording = studio.session.recording();
  EXPECT_FLOAT_EQ(array.data[59 * 66 + 65], recording.joints(59, 65));
  const auto bvh = studio.client.Get("/api/motion.bvh");
  EXPECT_EQ(bvh->body.rfind("HIERARCHY", 0), 0u);
  EXPECT_NE(bvh->body.find("Frames: 60"), std::string::npos);
  const auto html = studio.client.Get("/api/motion.html");
  EXPECT_NE(html->body.find("a person waves"), std::string::npos);
  EXPECT_NE(html->get_header_value("Content-Disposition").find("motion.html"), std::string::npos);
}

TEST(Serve, ListensOnLoopbackUnlessToldAndNamesAPortInUse) {
  Studio studio("serve_bind");
  EXPECT_EQ(studio.http.url(), "http://127.0.0.1:" + std::to_string(studio.http.port()) + "/");
  ServerOptions taken;
  taken.port = studio.http.port();
  const std::string error = test::error_of<UsageError>([&] { StudioServer again(studio.session, taken); });
  EXPECT_NE(error.find("cannot listen on 127.0.0.1:" + std::to_string(taken.port)), std::string::npos) << error;
}

TEST(Serve, TheStudioPageStreamsThreeInstructionsInABrowser) {
  // Skipped, naming what is absent, only where no browser could be installed:
  // scripts/setup.sh installs one.
  if (const std::string why = test::browser_missing(); !why.empty()) GTEST_SKIP() << why;
  Studio studio("serve_browser");
  const std::string shot = (studio.dir / "studio.png").string();
  const std::vector<std::string> sent = {"a person walks forward", "a person waves", "jumps up"};
  std::vector<std::string> arguments = {"--url", studio.http.url(), "--seconds", "2", "--screenshot", shot};
  for (const auto& text : sent) arguments.insert(arguments.end(), {"--instruction", text});
  const auto report = test::run_browser_script("studio_check.js", arguments);
  ASSERT_FALSE(report.is_null());
  EXPECT_EQ(report["status"], 200);
  EXPECT_TRUE(report["console_errors"].empty()) << report["console_errors"];
  EXPECT_TRUE(report["page_errors"].empty()) << report["page_errors"];
  EXPECT_EQ(report["captions_shown"], nlohmann::json(sent));  // each caption once, in order
  EXPECT_EQ(report["latencies_s"].size(), 3u);
  EXPECT_EQ(report["frames_received"], 120);  // 3 × 2 s at 20 fps
  EXPECT_GT(report["frames_drawn"].get<int64_t>(), 30);
  EXPECT_GT(report["largest_joint_travel_mm"].get<double>(), 1.0);
  EXPECT_GT(report["drawn_fraction"].get<double>(), 0.02);
  EXPECT_TRUE(std::filesystem::exists(shot));
}

}  // namespace
}  // namespace ms::serve
