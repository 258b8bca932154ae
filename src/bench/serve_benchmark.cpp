#include "src/bench/serve_benchmark.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <memory>
#include <thread>

#include "src/bench/measures.h"
#include "src/model/nn/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/serve/session_hub.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::bench {
namespace {

using Clock = serve::StudioSession::Clock;

struct Measured {
  std::vector<double> latency_s;  // instruction sent to its first frame
  int64_t instructions = 0, failed = 0, underruns = 0;
  double underrun_s = 0, wall_s = 0;
};

// Every event a session holds, in order, as its type and data.
void for_each_event(const serve::StudioSession& session,
                    const std::function<void(const std::string&, const nlohmann::json&)>& visit) {
  for (int64_t after = 0;;) {
    const std::vector<serve::Event> events = session.events_after(after, std::chrono::milliseconds(0));
    if (events.empty()) return;
    for (const serve::Event& e : events) {
      if (e.id > 0) after = e.id;
      visit(e.type, nlohmann::json::parse(e.data));
    }
  }
}

// Each instruction's time from being sent to its first frame: its wait in the queue
// (`started`'s waited_s) and the engine's time to the first frame (`finished`'s).
void collect_latencies(const serve::StudioSession& session, Measured& out) {
  std::map<int64_t, double> waited;
  for_each_event(session, [&](const std::string& type, const nlohmann::json& data) {
    if (type == "started") waited[data["id"]] = data["waited_s"];
    if (type == "finished") out.latency_s.push_back(waited[data["id"]] + data["to_first_frame_s"].get<double>());
    if (type == "failed") ++out.failed;
  });
}

Measured run_sessions(pipeline::TextToMotion& generator, int64_t count, const ServeBenchmarkOptions& options) {
  const ScratchDirectory scratch("motionstream_bench_serve");
  serve::HubOptions hub_options;
  hub_options.studio.lead_seconds = options.lead_seconds;
  hub_options.studio.history_seconds = options.motion_seconds + 60;  // every event stays for the count
  hub_options.sessions_dir = scratch.path();
  hub_options.max_sessions = count;
  hub_options.idle_seconds = 1e9;
  serve::SessionHub hub(generator, hub_options);
  std::vector<std::shared_ptr<serve::StudioSession>> sessions;
  for (int64_t i = 0; i < count; ++i) sessions.push_back(std::get<std::shared_ptr<serve::StudioSession>>(hub.open()));

  const int64_t per_session = std::max<int64_t>(1, std::llround(std::ceil(options.motion_seconds / options.seconds)));
  const auto lead = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.lead_seconds));
  const auto start = Clock::now();
  // Clients are not in step: the first instructions are spread over one instruction's motion.
  std::vector<Clock::time_point> first_at;
  for (int64_t i = 0; i < count; ++i)
    first_at.push_back(start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(
                                   options.seconds * static_cast<double>(i) / static_cast<double>(count))));
  std::vector<int64_t> sent(static_cast<size_t>(count), 0);
  const auto& prompts = benchmark_prompts();
  for (bool busy = true; busy;) {
    busy = false;
    const auto now = Clock::now();
    for (size_t i = 0; i < sessions.size(); ++i) {
      const serve::Playback p = sessions[i]->playback();
      if (sent[i] < per_session) busy = true;
      if (p.waiting > 0 || p.generating) {
        busy = true;
        continue;
      }
      // The next instruction when `lead` of its motion is left to play, as serve paces it.
      const bool needed = sent[i] == 0 ? now >= first_at[i] : now >= p.played_until - lead;
      if (sent[i] < per_session && needed) {
        const auto outcome = sessions[i]->submit(prompts[static_cast<size_t>(sent[i]) % prompts.size()], options.seconds);
        if (const serve::Refusal* refused = std::get_if<serve::Refusal>(&outcome))
          throw std::runtime_error("bench serve: an instruction was refused: " + refused->message);
        ++sent[i];
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  Measured out;
  out.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  for (const auto& session : sessions) {
    collect_latencies(*session, out);
    const serve::Playback p = session->playback();
    out.underruns += p.underruns;
    out.underrun_s += p.underrun_s;
    out.instructions += per_session;
  }
  return out;
}

// One session streaming 9 s instructions, each replaced by an interrupt after 0.3 to 1.5 s
// of it has played.
nlohmann::json measure_interrupts(pipeline::TextToMotion& generator, const ServeBenchmarkOptions& options) {
  const ScratchDirectory scratch("motionstream_bench_serve_interrupts");
  serve::HubOptions hub_options;
  hub_options.studio.lead_seconds = options.lead_seconds;
  hub_options.studio.history_seconds = 1e6;  // every event stays for the count
  hub_options.sessions_dir = scratch.path();
  hub_options.idle_seconds = 1e9;
  serve::SessionHub hub(generator, hub_options);
  const auto session = std::get<std::shared_ptr<serve::StudioSession>>(hub.open());
  const auto& prompts = benchmark_prompts();
  const auto streaming = [&] {
    for (serve::Playback p = session->playback(); p.waiting > 0 || p.generating; p = session->playback())
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  };
  session->submit(prompts[0], 9.0);
  streaming();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> after(0.3, 1.5);
  for (int64_t i = 0; i < options.interrupts; ++i) {
    std::this_thread::sleep_for(std::chrono::duration<double>(after(rng)));
    session->submit(prompts[static_cast<size_t>(i + 1) % prompts.size()], 9.0, /*interrupt=*/true);
    streaming();
  }
  std::map<int64_t, double> waited, due;
  std::vector<double> latency_s, due_s;
  for_each_event(*session, [&](const std::string& type, const nlohmann::json& data) {
    if (type == "cut")
      due[data["by"]] = (data["from_frame"].get<double>() - data["playing_frame"].get<double>()) / generator.fps();
    if (type == "started") waited[data["id"]] = data["waited_s"];
    if (type == "finished" && due.count(data["id"])) {
      latency_s.push_back(waited[data["id"]] + data["to_first_frame_s"].get<double>());
      due_s.push_back(due[data["id"]]);
    }
  });
  if (latency_s.empty()) throw std::runtime_error("bench serve: no interrupt cut the motion");
  int64_t in_time = 0;
  for (size_t i = 0; i < latency_s.size(); ++i) in_time += latency_s[i] <= due_s[i] ? 1 : 0;
  return {{"count", latency_s.size()},
          {"due_p50_s", percentile(due_s, 0.5)},
          {"due_p95_s", percentile(due_s, 0.95)},
          {"latency_p50_s", percentile(latency_s, 0.5)},
          {"latency_p95_s", percentile(latency_s, 0.95)},
          {"first_frame_in_time", in_time}};
}

}  // namespace

nlohmann::json benchmark_serve(const train::RunConfig& c, const c10::Device& device, const ServeBenchmarkOptions& options) {
  if (options.sessions.empty()) throw UsageError("--sessions: give at least one count");
  for (const int64_t n : options.sessions)
    if (n < 1) throw UsageError("--sessions: every count must be at least 1");
  if (!(options.seconds > 0) || !(options.motion_seconds >= options.seconds))
    throw UsageError("--seconds must be positive and --motion-seconds at least --seconds");
  seed_everything(c.seed);
  auto generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(c), device, benchmark_prompts());
  run_sessions(*generator, 1, {{1}, options.seconds, options.seconds, options.lead_seconds});  // allocations, caches

  std::vector<int64_t> counts = options.sessions;
  std::sort(counts.begin(), counts.end());
  nlohmann::json by_sessions = nlohmann::json::array();
  // The largest N up to which every N measured stayed real time.
  int64_t max_realtime = 0;
  bool all_so_far = true;
  for (const int64_t n : counts) {
    const Measured m = run_sessions(*generator, n, options);
    const bool realtime = m.underruns == 0 && m.failed == 0;
    all_so_far = all_so_far && realtime;
    if (all_so_far) max_realtime = n;
    by_sessions.push_back({{"sessions", n},
                           {"instructions", m.instructions},
                           {"failed", m.failed},
                           {"latency_p50_s", m.latency_s.empty() ? 0.0 : percentile(m.latency_s, 0.5)},
                           {"latency_p95_s", m.latency_s.empty() ? 0.0 : percentile(m.latency_s, 0.95)},
                           {"underruns", m.underruns},
                           {"underrun_s", m.underrun_s},
                           {"realtime", realtime},
                           {"wall_s", m.wall_s}});
  }
  nlohmann::json interrupts = nullptr;
  if (options.interrupts > 0) interrupts = measure_interrupts(*generator, options);
  return {{"precision", model::precision_name(c.precision)},
          {"interrupts", interrupts},
          {"threads", c.threads},
          {"thread_environment", thread_environment()},
          {"seconds_per_instruction", options.seconds},
          {"motion_seconds_per_session", options.motion_seconds},
          {"lead_seconds", options.lead_seconds},
          {"memory_tokens", c.generate.memory_tokens},
          {"by_sessions", by_sessions},
          {"max_realtime_sessions", max_realtime},
          {"peak_resident_mb", peak_resident_mb()}};
}

}  // namespace ms::bench
