// The live studio (src/serve): the engine behind `motionstream serve` on a tiny
// untrained pipeline, served on a free loopback port and driven over HTTP as pages and
// scripts would: events reach every watcher in order, the stream is paced to real time,
// bad requests and floods get clear errors, a stalled or vanished watcher holds nothing
// up, downloads hold the motion so far, and the page itself works in a real browser.
#include "src/serve/studio_server.h"

#include <gtest/gtest.h>

#include <future>
#include <map>
#include <iostream>
#include <thread>

#include "src/util/error.h"
#include "src/util/files.h"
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
  explicit Studio(const std::string& name, StudioOptions studio = no_pacing(), ServerOptions server = any_port(),
                  HubOptions sessions = {})
      : dir(name),
        config(test::tiny_config(dir.path())),
        generator(pipeline::TextToMotion::untrained(train::text_to_motion_options(config), c10::Device(c10::kCPU), kCaptions)),
        hub(*generator, with(sessions, studio, dir / "sessions")),
        http(hub, server),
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
  static HubOptions with(HubOptions o, StudioOptions studio, std::filesystem::path dir) {
    o.studio = studio;
    o.sessions_dir = std::move(dir);
    return o;
  }
  static ServerOptions any_port() {
    ServerOptions o;
    o.port = 0;
    return o;
  }
  httplib::Result send(const std::string& text, double seconds = 1.0, const std::string& session = "") {
    return client.Post(prefix(session) + "instructions", nlohmann::json{{"text", text}, {"seconds", seconds}}.dump(),
                       "application/json");
  }
  std::string open_session() {
    const auto r = client.Post("/api/sessions");
    EXPECT_EQ(r->status, 201) << r->body;
    return nlohmann::json::parse(r->body)["id"].get<std::string>();
  }
  nlohmann::json state(const std::string& session = "") {
    return nlohmann::json::parse(client.Get(prefix(session) + "state")->body);
  }
  static std::string prefix(const std::string& session) {
    return session.empty() ? "/api/" : "/api/sessions/" + session + "/";
  }

  test::ScratchDir dir;
  train::RunConfig config;
  std::unique_ptr<pipeline::TextToMotion> generator;
  SessionHub hub;
  StudioServer http;
  std::thread serving;
  httplib::Client client;
};

struct ParsedEvent {
  int64_t id;
  std::string type;
  nlohmann::json data;
};

// Reads a session's events (the default one's: "") on its own connection until `done`
// holds for the events so far.
std::vector<ParsedEvent> watch(int port, const std::function<bool(const std::vector<ParsedEvent>&)>& done,
                               const std::string& session = "", const httplib::Headers& headers = {}) {
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(60, 0);
  std::string buffer;
  std::vector<ParsedEvent> events;
  client.Get(Studio::prefix(session) + "events", headers, [&](const char* data, size_t length) {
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

// A raw loopback connection that sends `bytes` and then reads nothing; a receive buffer
// of `receive_buffer` bytes (0: the system's) makes the server's writes to it block soon.
int raw_connection(int port, const std::string& bytes, int receive_buffer = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (receive_buffer > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof receive_buffer);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
  EXPECT_EQ(::send(fd, bytes.data(), bytes.size(), 0), static_cast<ssize_t>(bytes.size()));
  return fd;
}

// Asks for the events, then never reads.
int stalled_watcher(int port) {
  return raw_connection(port, "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n", 1024);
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
      client->Get("/api/events", [&](const char*, size_t) { return !studio.hub.stopping(); });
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
  const auto events = watch(studio.http.port(), finished(2));
  const auto joints = studio.client.Get("/api/joints.npy");
  ASSERT_EQ(joints->status, 200);
  const auto array = parse_npy<float>(joints->body, "joints.npy");
  EXPECT_EQ(array.shape, (std::vector<int64_t>{60, 22, 3}));
  const auto features = parse_npy<float>(studio.client.Get("/api/motion.npy")->body, "motion.npy");
  EXPECT_EQ(features.shape, (std::vector<int64_t>{60, 263}));
  // The last frame sent as an event, in millimetres, is the file's last frame.
  const auto last = std::find_if(events.rbegin(), events.rend(), [](const ParsedEvent& e) { return e.type == "frames"; });
  ASSERT_NE(last, events.rend());
  const auto& sent = last->data["millimetres"].back();
  for (size_t k = 0; k < 66; ++k)
    EXPECT_EQ(std::lround(array.data[59 * 66 + k] * 1000.0), sent[k].get<int64_t>()) << k;
  const auto bvh = studio.client.Get("/api/motion.bvh");
  EXPECT_EQ(bvh->body.rfind("HIERARCHY", 0), 0u);
  EXPECT_NE(bvh->body.find("Frames: 60"), std::string::npos);
  const auto html = studio.client.Get("/api/motion.html");
  EXPECT_NE(html->body.find("a person waves"), std::string::npos);
  EXPECT_NE(html->get_header_value("Content-Disposition").find("motion.html"), std::string::npos);
}

std::vector<std::string> started_texts(const std::vector<ParsedEvent>& events) {
  std::vector<std::string> texts;
  for (const auto& e : events)
    if (e.type == "started") texts.push_back(e.data["text"]);
  return texts;
}

// Two clients, two sessions: each its own stream from frame 0, its own captions and files;
// the default session untouched; a deleted session's routes answer 404 and its files stay.
TEST(Serve, SessionsStreamApartAndKeepTheirFiles) {
  Studio studio("serve_sessions");
  const std::string a = studio.open_session(), b = studio.open_session();
  EXPECT_NE(a, b);
  EXPECT_EQ(a.size(), 16u);
  std::vector<ParsedEvent> seen_a, seen_b;
  std::thread watching_a([&] { seen_a = watch(studio.http.port(), finished(2), a); });
  std::thread watching_b([&] { seen_b = watch(studio.http.port(), finished(1), b); });
  ASSERT_EQ(studio.send("a person walks forward", 1.0, a)->status, 202);
  ASSERT_EQ(studio.send("a person waves", 2.0, b)->status, 202);
  ASSERT_EQ(studio.send("jumps up", 1.0, a)->status, 202);
  watching_a.join();
  watching_b.join();
  EXPECT_EQ(seen_a[0].data["session"], a);
  EXPECT_EQ(started_texts(seen_a), (std::vector<std::string>{"a person walks forward", "jumps up"}));
  EXPECT_EQ(started_texts(seen_b), (std::vector<std::string>{"a person waves"}));
  EXPECT_EQ(studio.state(a)["frames"], 40);
  EXPECT_EQ(studio.state(b)["frames"], 40);
  EXPECT_EQ(studio.state()["frames"], 0);  // the default session
  EXPECT_EQ(studio.state(a)["sessions_open"], 2);
  const auto joints_b = parse_npy<float>(studio.client.Get("/api/sessions/" + b + "/joints.npy")->body, "joints.npy");
  EXPECT_EQ(joints_b.shape, (std::vector<int64_t>{40, 22, 3}));

  ASSERT_EQ(studio.client.Delete("/api/sessions/" + a)->status, 200);
  EXPECT_EQ(studio.client.Get("/api/sessions/" + a + "/state")->status, 404);
  EXPECT_EQ(studio.send("walks", 1.0, a)->status, 404);
  EXPECT_EQ(studio.client.Delete("/api/sessions/" + a)->status, 404);
  EXPECT_EQ(studio.client.Delete("/api/sessions/default")->status, 400);
  EXPECT_EQ(studio.client.Get("/api/sessions/nosuch/events")->status, 404);
  const auto kept = read_npy<float>(studio.dir / "sessions" / a / "joints.npy");  // its final name
  EXPECT_EQ(kept.shape, (std::vector<int64_t>{40, 22, 3}));
  const auto timing = nlohmann::json::parse(read_file(studio.dir / "sessions" / a / "timing.json"));
  ASSERT_EQ(timing.size(), 2u);
  EXPECT_EQ(timing[1]["text"], "jumps up");
}

TEST(Serve, SessionsAreBoundedExpireWhenIdleAndTheOldestFoldersGo) {
  HubOptions bounded;
  bounded.max_sessions = 2;
  bounded.idle_seconds = 0.6;
  bounded.keep_sessions = 1;
  Studio studio("serve_bounded", Studio::no_pacing(), Studio::any_port(), bounded);
  const std::string a = studio.open_session(), b = studio.open_session();
  const auto refused = studio.client.Post("/api/sessions");
  EXPECT_EQ(refused->status, 503);
  EXPECT_NE(refused->body.find("2 sessions are open, the most this server allows"), std::string::npos) << refused->body;
  ASSERT_EQ(studio.send("a person walks forward", 1.0, a)->status, 202);
  watch(studio.http.port(), finished(1), a);
  ASSERT_EQ(studio.send("a person waves", 1.0, b)->status, 202);
  watch(studio.http.port(), finished(1), b);
  // Untouched for longer than 0.6 s, both expire; the default session does not.
  for (int i = 0; i < 100 && studio.hub.open_sessions() > 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(studio.hub.open_sessions(), 0);
  EXPECT_EQ(studio.client.Get("/api/sessions/" + a + "/state")->status, 404);
  EXPECT_EQ(studio.client.Get("/api/state")->status, 200);
  // One ended folder is kept (the engine prunes them just after a session ends): the newer one.
  const auto ended_folders = [&] {
    std::vector<std::string> folders;
    for (const auto& entry : std::filesystem::directory_iterator(studio.dir / "sessions"))
      if (entry.path().filename().string().rfind("default-", 0) != 0) folders.push_back(entry.path().filename());
    return folders;
  };
  for (int i = 0; i < 100 && ended_folders().size() > 1; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(ended_folders(), std::vector<std::string>{b});
  EXPECT_EQ(studio.open_session().size(), 16u);  // room again
}

// The event log keeps the newest history_seconds of motion: a reader from before it is
// told where the held events begin, then gets them, and the log stays that size.
TEST(Serve, AReaderOlderThanTheHistoryGetsAGapThenTheWindow) {
  StudioOptions short_history = Studio::no_pacing();
  short_history.history_seconds = 1.0;  // 20 frames
  Studio studio("serve_history", short_history);
  for (int i = 0; i < 4; ++i) ASSERT_EQ(studio.send(kCaptions[static_cast<size_t>(i)], 1.0)->status, 202);
  const auto live = watch(studio.http.port(), finished(4));
  const int64_t held = studio.state()["events_held"];
  EXPECT_LT(held, studio.state()["events"].get<int64_t>());
  const int64_t last_id = live.back().id;
  const auto late = watch(
      studio.http.port(), [&](const std::vector<ParsedEvent>& e) { return !e.empty() && e.back().id == last_id; }, "",
      {{"Last-Event-ID", "1"}});
  ASSERT_GE(late.size(), 3u);
  EXPECT_EQ(late[0].type, "hello");
  EXPECT_EQ(late[1].type, "gap");
  const int64_t first_frame = late[1].data["first_frame"];
  EXPECT_GE(first_frame, 80 - 20 - 10);  // the last second, give or take a chunk
  EXPECT_LT(first_frame, 80);
  EXPECT_EQ(late[2].id, late[1].data["first_id"].get<int64_t>());
  const auto frames = std::find_if(late.begin(), late.end(), [](const ParsedEvent& e) { return e.type == "frames"; });
  ASSERT_NE(frames, late.end());
  EXPECT_EQ(frames->data["first_frame"].get<int64_t>(), first_frame);
  EXPECT_EQ(late.back().id, last_id);
}

// Which session's instruction comes first: the one whose motion runs out first.
TEST(Serve, TheSessionWhoseMotionRunsOutFirstIsDueFirst) {
  test::ScratchDir dir("serve_due");
  const train::RunConfig config = test::tiny_config(dir.path());
  const auto generator =
      pipeline::TextToMotion::untrained(train::text_to_motion_options(config), c10::Device(c10::kCPU), kCaptions);
  StudioOptions paced;
  paced.lead_seconds = 0.5;
  StudioSession longer("a", *generator, paced, dir / "a", [] {}), shorter("b", *generator, paced, dir / "b", [] {});
  EXPECT_FALSE(longer.due());  // nothing queued
  longer.submit("a person walks forward", 3.0);
  shorter.submit("a person waves", 1.0);
  longer.generate_next();
  shorter.generate_next();
  longer.submit("jumps up", 1.0);
  shorter.submit("sits down", 1.0);
  ASSERT_TRUE(longer.due() && shorter.due());
  EXPECT_LT(*shorter.due(), *longer.due());
  // Due at the end of its motion less the lead: 1 s of motion from its first frame.
  EXPECT_GT(*shorter.due(), StudioSession::Clock::now());
  EXPECT_LT(*shorter.due(), StudioSession::Clock::now() + std::chrono::milliseconds(600));
}

// The example client for programs (scripts/serve_client.py, docs/studio.md) against a
// server: its own session, three instructions, the joints saved, the session ended.
TEST(Serve, TheExampleClientStreamsThreeInstructionsAndSavesTheJoints) {
  if (std::system("command -v python3 > /dev/null 2>&1") != 0) GTEST_SKIP() << "no python3 for scripts/serve_client.py";
  Studio studio("serve_client");
  const std::filesystem::path out = studio.dir / "client_joints.npy";
  const std::string command = "python3 '" + (test::source_dir() / "scripts" / "serve_client.py").string() + "' --url " +
                              studio.http.url() + " --out '" + out.string() +
                              "' --seconds 1 'a person walks forward' 'a person waves' 'jumps up' 2>&1";
  std::string output;
  FILE* pipe = popen(command.c_str(), "r");
  char buffer[4096];
  for (size_t n; (n = fread(buffer, 1, sizeof buffer, pipe)) > 0;) output.append(buffer, n);
  ASSERT_EQ(pclose(pipe), 0) << output;
  const auto report = nlohmann::json::parse(output, nullptr, false);
  ASSERT_TRUE(report.is_object()) << output;
  ASSERT_EQ(report["instructions"].size(), 3u);
  for (const auto& sent : report["instructions"]) EXPECT_EQ(sent["frames"], 20) << sent;
  EXPECT_EQ(report["frames_received"], 60);
  EXPECT_EQ(read_npy<float>(out).shape, (std::vector<int64_t>{60, 22, 3}));
  EXPECT_EQ(studio.hub.open_sessions(), 0);  // it ended its session
  EXPECT_TRUE(std::filesystem::exists(studio.dir / "sessions" / report["session"].get<std::string>() / "joints.npy"));
  EXPECT_EQ(studio.state()["frames"], 0);  // the default session was not used
}

// An instruction sent with "interrupt": true while another plays replaces what follows
// the token on screen: a cut event at that token's end, the new segment from there, the
// files cut to match.
TEST(Serve, AnInterruptReplacesWhatFollowsThePlayingToken) {
  StudioOptions paced;
  paced.lead_seconds = 0.5;
  Studio studio("serve_interrupt", paced);
  std::vector<ParsedEvent> events;
  std::thread watching([&] { events = watch(studio.http.port(), finished(2)); });
  ASSERT_EQ(studio.send("a person walks forward", 4.0)->status, 202);
  for (int i = 0; i < 200 && studio.state()["frames"] != 80; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(studio.state()["frames"], 80);  // all 4 s made at once, now playing
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const auto sent = studio.client.Post(
      "/api/instructions", R"({"text": "jumps up", "seconds": 1.0, "interrupt": true})", "application/json");
  ASSERT_EQ(sent->status, 202) << sent->body;
  watching.join();
  const auto cut = std::find_if(events.begin(), events.end(), [](const ParsedEvent& e) { return e.type == "cut"; });
  ASSERT_NE(cut, events.end());
  const int64_t from = cut->data["from_frame"];
  EXPECT_EQ(from % 4, 0);  // a token's end
  EXPECT_GE(from, 20);     // at least the second played
  EXPECT_LE(from, 40);     // and not much more
  const auto started = std::find_if(cut, events.end(), [](const ParsedEvent& e) { return e.type == "started"; });
  ASSERT_NE(started, events.end());
  EXPECT_EQ(started->data["text"], "jumps up");
  EXPECT_EQ(started->data["first_frame"].get<int64_t>(), from);
  EXPECT_LT(started->data["waited_s"].get<double>(), 0.5);  // due at once, not after the lead
  const auto frames = std::find_if(started, events.end(), [](const ParsedEvent& e) { return e.type == "frames"; });
  ASSERT_NE(frames, events.end());
  EXPECT_EQ(frames->data["first_frame"].get<int64_t>(), from);
  EXPECT_EQ(studio.state()["frames"], from + 20);
  const auto joints = parse_npy<float>(studio.client.Get("/api/joints.npy")->body, "joints.npy");
  EXPECT_EQ(joints.shape, (std::vector<int64_t>{from + 20, 22, 3}));
  EXPECT_NE(studio.client.Get("/api/motion.bvh")->body.find("Frames: " + std::to_string(from + 20)), std::string::npos);
  EXPECT_EQ(studio.client.Post("/api/instructions", R"({"text": "walks", "interrupt": "yes"})", "application/json")->status,
            400);
}

// Half a request, then nothing (slowloris).
int half_sent_request(int port) {
  return raw_connection(port, "GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ");
}

// 150 connections holding half-sent headers (each a thread for up to its 10 s read
// timeout) leave the health check and a session's stream answering at once.
TEST(Serve, HalfSentRequestsKeepNothingElseWaiting) {
  Studio studio("serve_slowloris");
  std::vector<int> slow;
  for (int i = 0; i < 150; ++i) slow.push_back(half_sent_request(studio.http.port()));
  const auto threads = [&] {
    return nlohmann::json::parse(studio.client.Get("/api/health")->body)["connection_threads"].get<int64_t>();
  };
  for (int i = 0; i < 100 && threads() < 150; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto asked = std::chrono::steady_clock::now();
  const auto health = studio.client.Get("/api/health");
  const double answered_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - asked).count();
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  EXPECT_LT(answered_s, 1.0);
  const auto facts = nlohmann::json::parse(health->body);
  EXPECT_EQ(facts["ok"], true);
  EXPECT_GE(facts["connection_threads"].get<int64_t>(), 150);
  const std::string session = studio.open_session();
  ASSERT_EQ(studio.send("a person walks forward", 1.0, session)->status, 202);
  EXPECT_EQ(started_texts(watch(studio.http.port(), finished(1), session)), std::vector<std::string>{"a person walks forward"});
  for (const int fd : slow) ::close(fd);
}

// The first line the server answers on a raw connection ("HTTP/1.1 200 OK"), or "" when
// it closes the connection or says nothing for 10 s.
std::string status_line(int fd) {
  timeval timeout{10, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  std::string text;
  char c = 0;
  while (text.size() < 200 && ::recv(fd, &c, 1, 0) == 1 && c != '\r') text += c;
  return text;
}

// All at once: 150 half-sent requests, 40 watchers against a limit of 33, malformed
// framing and bodies, and 400 instructions from 8 clients into one session. Every refusal
// is a 4xx or 503 (or a closed connection for what is not HTTP), the health check
// answers within a second, and another session streams its instruction.
TEST(Serve, UnderAbuseRefusalsAreClearAndOtherSessionsStream) {
  ServerOptions server = Studio::any_port();
  server.max_watchers = 33;
  Studio studio("serve_abuse", Studio::no_pacing(), server);
  const int port = studio.http.port();
  std::vector<int> held;
  for (int i = 0; i < 150; ++i) held.push_back(half_sent_request(port));
  std::map<std::string, int> watcher_answers;
  for (int i = 0; i < 40; ++i) {
    held.push_back(raw_connection(port, "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    ++watcher_answers[status_line(held.back())];
  }
  EXPECT_EQ(watcher_answers["HTTP/1.1 200 OK"], 33) << nlohmann::json(watcher_answers);
  EXPECT_EQ(watcher_answers["HTTP/1.1 503 Service Unavailable"], 7) << nlohmann::json(watcher_answers);

  std::vector<std::thread> flood;
  std::vector<std::map<int, int>> statuses(8);
  for (size_t client = 0; client < statuses.size(); ++client)
    flood.emplace_back([&, client] {
      httplib::Client c("127.0.0.1", port);
      for (int i = 0; i < 50; ++i) {
        const auto r = c.Post("/api/instructions", R"({"text": "a person walks forward", "seconds": 0.4})",
                              "application/json");
        ++statuses[client][r ? r->status : 0];
      }
    });
  // Malformed framing and bodies, each on its own connection, answered while the rest goes
  // on (a declared body that never comes is answered at the 10 s read timeout).
  std::vector<std::future<std::string>> malformed;
  for (const std::string& bad :
       {std::string("POST /api/instructions HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n"),
        std::string("POST /api/instructions HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n\r\n{bad}"),
        std::string("POST /api/instructions HTTP/1.1\r\nHost: x\r\nContent-Length: 99999999\r\n\r\n{}"),
        std::string("GET /api/state HTTP/1.1\r\nX-Long: ") + std::string(100000, 'a') + "\r\n\r\n",
        std::string("NOT HTTP AT ALL\r\n\r\n")})
    malformed.push_back(std::async(std::launch::async, [port, bad] {
      const int fd = raw_connection(port, bad);
      const std::string answer = status_line(fd);
      ::close(fd);
      return answer;
    }));
  const std::string session = studio.open_session();
  ASSERT_EQ(studio.send("sits down", 1.0, session)->status, 202);
  const auto asked = std::chrono::steady_clock::now();
  const auto health = studio.client.Get("/api/health");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - asked).count(), 1.0);
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  for (auto& t : flood) t.join();
  for (auto& answer : malformed) {
    const std::string line = answer.get();
    EXPECT_TRUE(line.empty() || line.rfind("HTTP/1.1 4", 0) == 0) << line;
  }
  int accepted = 0;
  for (const auto& by_status : statuses)
    for (const auto& [status, count] : by_status) {
      EXPECT_TRUE(status == 202 || status == 429) << status;
      accepted += status == 202 ? count : 0;
    }
  EXPECT_GE(accepted, 8);  // at least a queue's worth
  nlohmann::json state;
  for (int i = 0; i < 300 && (state = studio.state(session))["finished"] != 1; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(state["finished"], 1) << state;
  EXPECT_EQ(state["frames"], 20);
  for (const int fd : held) ::close(fd);
}

TEST(Serve, ListensOnLoopbackUnlessToldAndNamesAPortInUse) {
  Studio studio("serve_bind");
  EXPECT_EQ(studio.http.url(), "http://127.0.0.1:" + std::to_string(studio.http.port()) + "/");
  ServerOptions taken;
  taken.port = studio.http.port();
  const std::string error = test::error_of<UsageError>([&] { StudioServer again(studio.hub, taken); });
  EXPECT_NE(error.find("cannot listen on 127.0.0.1:" + std::to_string(taken.port)), std::string::npos) << error;
}

// Two pages side by side, as two people would open the studio: each page opens its own
// session, and each sees only its own instructions.
TEST(Serve, TwoStudioPagesStreamTheirOwnSessionsInABrowser) {
  // Skipped, naming what is absent, only where no browser could be installed:
  // scripts/setup.sh installs one.
  if (const std::string why = test::browser_missing(); !why.empty()) GTEST_SKIP() << why;
  Studio studio("serve_browser");
  const std::string shot = (studio.dir / "studio.png").string();
  const std::vector<std::vector<std::string>> sent = {{"a person walks forward", "a person waves", "jumps up"},
                                                      {"sits down", "a person waves"}};
  std::vector<std::future<nlohmann::json>> pages;
  for (size_t page = 0; page < sent.size(); ++page) {
    std::vector<std::string> arguments = {"--url", studio.http.url(), "--seconds", "2"};
    if (page == 0) arguments.insert(arguments.end(), {"--screenshot", shot});
    for (const auto& text : sent[page]) arguments.insert(arguments.end(), {"--instruction", text});
    pages.push_back(std::async(std::launch::async, [arguments] { return test::run_browser_script("studio_check.js", arguments); }));
  }
  std::vector<nlohmann::json> reports;
  for (auto& page : pages) reports.push_back(page.get());
  for (size_t page = 0; page < sent.size(); ++page) {
    SCOPED_TRACE(page);
    const nlohmann::json& report = reports[page];
    ASSERT_FALSE(report.is_null());
    EXPECT_EQ(report["status"], 200);
    EXPECT_TRUE(report["console_errors"].empty()) << report["console_errors"];
    EXPECT_TRUE(report["page_errors"].empty()) << report["page_errors"];
    EXPECT_EQ(report["captions_shown"], nlohmann::json(sent[page]));  // its own, each once, in order
    EXPECT_EQ(report["latencies_s"].size(), sent[page].size());
    EXPECT_EQ(report["frames_received"], 40 * static_cast<int64_t>(sent[page].size()));  // 2 s at 20 fps each
    EXPECT_GT(report["frames_drawn"].get<int64_t>(), 30);
    EXPECT_GT(report["largest_joint_travel_mm"].get<double>(), 1.0);
    EXPECT_GT(report["drawn_fraction"].get<double>(), 0.02);
    EXPECT_EQ(studio.state(report["session"].get<std::string>())["frames"], report["frames_received"]);
  }
  EXPECT_NE(reports[0]["session"], reports[1]["session"]);
  EXPECT_EQ(studio.state()["frames"], 0);  // neither page used the default session
  EXPECT_TRUE(std::filesystem::exists(shot));
}

// The page's interrupt box, ticked as a person would while an 8 s instruction plays: the
// page receives the cut, drops what it held beyond it, and shows the new caption after the
// first one instead of after its 8 s (long enough for a slow browser to tick the box in).
TEST(Serve, TheStudioPagesInterruptBoxReplacesWhatPlaysInABrowser) {
  if (const std::string why = test::browser_missing(); !why.empty()) GTEST_SKIP() << why;
  StudioOptions paced;
  paced.lead_seconds = 0.5;
  Studio studio("serve_browser_interrupt", paced);
  const nlohmann::json report = test::run_browser_script(
      "studio_check.js", {"--url", studio.http.url(), "--seconds", "8", "--instruction", "a person walks forward",
                          "--interrupt", "jumps up", "--interrupt-after-ms", "1000"});
  ASSERT_FALSE(report.is_null());
  EXPECT_TRUE(report["console_errors"].empty()) << report["console_errors"];
  EXPECT_TRUE(report["page_errors"].empty()) << report["page_errors"];
  EXPECT_EQ(report["captions_shown"], nlohmann::json({"a person walks forward", "jumps up"}));
  ASSERT_EQ(report["cuts"].size(), 1u) << report;
  const int64_t cut = report["cuts"][0];
  EXPECT_EQ(cut % 4, 0);  // a token's end
  EXPECT_GE(cut, 20);     // after the second it waited, within the 8 s (160 frames) playing
  EXPECT_LT(cut, 160);
  // What the page holds is the stream: the played part, then the interrupt's 8 s.
  EXPECT_EQ(report["frames_held"], cut + 160);
  EXPECT_EQ(studio.state(report["session"].get<std::string>())["frames"], cut + 160);
  EXPECT_EQ(report["frames_received"], 160 + 160);  // both segments came whole; the cut dropped the rest
  std::cout << "interrupt: on screen " << report["latencies_s"] << " s after Enter, cut at frame " << cut << "\n";
}

}  // namespace
}  // namespace ms::serve
