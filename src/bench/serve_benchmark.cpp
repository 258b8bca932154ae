#include "src/bench/serve_benchmark.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <memory>
#include <thread>

#include "eval/jerk.h"
#include "src/bench/measures.h"
#include "src/model/nn/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/serve/session_hub.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"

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

// Each finished instruction's time from being sent to its first frame, by id: its wait in
// the queue (`started`'s waited_s) and the engine's time to the first frame (`finished`'s).
// `failed`, when given, counts the instructions that failed.
std::map<int64_t, double> latencies(const serve::StudioSession& session, int64_t* failed = nullptr) {
  std::map<int64_t, double> waited, latency;
  for_each_event(session, [&](const std::string& type, const nlohmann::json& data) {
    if (type == "started") waited[data["id"]] = data["waited_s"];
    if (type == "finished") latency[data["id"]] = waited[data["id"]] + data["to_first_frame_s"].get<double>();
    if (type == "failed" && failed) ++*failed;
  });
  return latency;
}

// `count` sessions of a hub of their own in a scratch folder, idle expiry off and every
// event kept for the count.
struct BenchSessions {
  BenchSessions(pipeline::TextToMotion& generator, int64_t count, double lead_seconds)
      : scratch("motionstream_bench_serve"), hub(generator, options(scratch.path(), count, lead_seconds)) {
    for (int64_t i = 0; i < count; ++i) sessions.push_back(std::get<std::shared_ptr<serve::StudioSession>>(hub.open()));
  }
  static serve::HubOptions options(const std::filesystem::path& dir, int64_t count, double lead_seconds) {
    serve::HubOptions o;
    o.studio.lead_seconds = lead_seconds;
    o.studio.history_seconds = 1e9;
    o.sessions_dir = dir;
    o.max_sessions = count;
    o.idle_seconds = 1e9;
    return o;
  }
  void submit(size_t i, const std::string& text, double seconds, bool interrupt = false) {
    const auto outcome = sessions[i]->submit(text, seconds, interrupt);
    if (const auto* refused = std::get_if<serve::Refusal>(&outcome))
      throw std::runtime_error("bench serve: an instruction was refused: " + refused->message);
  }
  void wait_until_streamed(size_t i) const {
    for (serve::Playback p = sessions[i]->playback(); p.waiting > 0 || p.generating; p = sessions[i]->playback())
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  // The first frame of every segment of session `i` after its first, as each started.
  std::vector<int64_t> joins(size_t i) const {
    std::vector<int64_t> frames;
    for_each_event(*sessions[i], [&](const std::string& type, const nlohmann::json& data) {
      if (type == "started" && data["first_frame"].get<int64_t>() > 0) frames.push_back(data["first_frame"]);
    });
    return frames;
  }

  const ScratchDirectory scratch;
  serve::SessionHub hub;
  std::vector<std::shared_ptr<serve::StudioSession>> sessions;
};

Measured run_sessions(pipeline::TextToMotion& generator, int64_t count, const ServeBenchmarkOptions& options) {
  BenchSessions bench(generator, count, options.lead_seconds);
  const auto& sessions = bench.sessions;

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
      if (sent[i] < per_session && needed)
        bench.submit(i, prompts[static_cast<size_t>(sent[i]++) % prompts.size()], options.seconds);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  Measured out;
  out.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  for (const auto& session : sessions) {
    for (const auto& [id, seconds] : latencies(*session, &out.failed)) out.latency_s.push_back(seconds);
    const serve::Playback p = session->playback();
    out.underruns += p.underruns;
    out.underrun_s += p.underrun_s;
    out.instructions += per_session;
  }
  return out;
}

// AUJ's reference jerk: the config's, else FlowMDM's HumanML3D constant (no data here to
// measure one on).
double auj_reference(const train::RunConfig& c) {
  return c.eval.gt_jerk > 0 ? c.eval.gt_jerk : eval::kGtMeanJerkHumanML3D;
}

// Peak Jerk and AUJ of the joins of `one`'s session (its folder's motion.npy, once it has
// ended), each in a transition window as the composition protocol scores one
// (eval/jerk.h); joins without a whole window are left out.
nlohmann::json join_smoothness(BenchSessions& one, const train::RunConfig& c) {
  const std::vector<int64_t> frames = one.joins(0);
  one.sessions[0]->end();
  const Array<float> motion = read_npy<float>(one.sessions[0]->dir() / "motion.npy");
  eval::SegmentedMotion m;
  m.frames = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                 motion.data.data(), motion.dim(0), motion.dim(1))
                 .cast<double>();
  const int window = static_cast<int>(c.eval.transition_window);
  for (const int64_t b : frames) {
    const int64_t first = eval::transition_window_start(b, window);
    if (first >= 0 && first + window <= m.frames.rows()) m.boundaries.push_back(b);
  }
  if (m.boundaries.empty()) throw std::runtime_error("bench serve: no join has a whole transition window");
  const eval::TransitionJerk jerk =
      eval::transition_jerk(eval::transition_windows({m}, window, eval::FrameKind::features), auj_reference(c));
  return {{"peak_jerk", jerk.peak_jerk}, {"auj", jerk.auj}, {"transitions", jerk.transitions}};
}

// One session streaming 9 s instructions, each replaced by an interrupt after 1.6 to
// 2.8 s of it has played (so that a transition window holds one join); with trained
// models, the joins' smoothness beside that of ordinary joins: as many instructions of
// `seconds`, queued one after another (unpaced: the motion is the same).
nlohmann::json measure_interrupts(pipeline::TextToMotion& generator, const train::RunConfig& c,
                                  const ServeBenchmarkOptions& options) {
  BenchSessions interrupted(generator, 1, options.lead_seconds);
  const auto& prompts = benchmark_prompts();
  interrupted.submit(0, prompts[0], 9.0);
  interrupted.wait_until_streamed(0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> after(1.6, 2.8);
  for (int64_t i = 0; i < options.interrupts; ++i) {
    std::this_thread::sleep_for(std::chrono::duration<double>(after(rng)));
    interrupted.submit(0, prompts[static_cast<size_t>(i + 1) % prompts.size()], 9.0, /*interrupt=*/true);
    interrupted.wait_until_streamed(0);
  }
  std::map<int64_t, double> due;  // by the interrupting instruction's id
  for_each_event(*interrupted.sessions[0], [&](const std::string& type, const nlohmann::json& data) {
    if (type == "cut")
      due[data["by"]] = (data["from_frame"].get<double>() - data["playing_frame"].get<double>()) / generator.fps();
  });
  std::vector<double> latency_s, due_s;
  for (const auto& [id, seconds] : latencies(*interrupted.sessions[0]))
    if (due.count(id)) {
      latency_s.push_back(seconds);
      due_s.push_back(due[id]);
    }
  if (latency_s.empty()) throw std::runtime_error("bench serve: no interrupt cut the motion");
  int64_t in_time = 0;
  for (size_t i = 0; i < latency_s.size(); ++i) in_time += latency_s[i] <= due_s[i] ? 1 : 0;
  nlohmann::json joins = nullptr;  // random weights: the motion is noise, its jerk means nothing
  if (options.trained) {
    BenchSessions queued(generator, 1, 1e6);
    for (int64_t i = 0; i <= options.interrupts; ++i) {
      queued.submit(0, prompts[static_cast<size_t>(i) % prompts.size()], options.seconds);
      queued.wait_until_streamed(0);
    }
    joins = {{"window_frames", c.eval.transition_window},
             {"gt_mean_jerk", auj_reference(c)},
             {"at_interrupts", join_smoothness(interrupted, c)},
             {"ordinary", join_smoothness(queued, c)}};
  }
  return {{"count", latency_s.size()},
          {"due_p50_s", percentile(due_s, 0.5)},
          {"due_p95_s", percentile(due_s, 0.95)},
          {"latency_p50_s", percentile(latency_s, 0.5)},
          {"latency_p95_s", percentile(latency_s, 0.95)},
          {"first_frame_in_time", in_time},
          {"joins", joins}};
}

}  // namespace

nlohmann::json benchmark_serve(const train::RunConfig& c, const c10::Device& device, const ServeBenchmarkOptions& options) {
  if (options.sessions.empty()) throw UsageError("--sessions: give at least one count");
  for (const int64_t n : options.sessions)
    if (n < 1) throw UsageError("--sessions: every count must be at least 1");
  if (!(options.seconds > 0) || !(options.motion_seconds >= options.seconds))
    throw UsageError("--seconds must be positive and --motion-seconds at least --seconds");
  seed_everything(c.seed);
  const pipeline::TextToMotionOptions generation = train::text_to_motion_options(c);
  auto generator = options.trained ? std::make_unique<pipeline::TextToMotion>(generation, device)
                                   : pipeline::TextToMotion::untrained(generation, device, benchmark_prompts());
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
  if (options.interrupts > 0) interrupts = measure_interrupts(*generator, c, options);
  return {{"precision", model::precision_name(c.precision)},
          {"weights", options.trained ? "trained (" + c.run_dir + ")" : std::string("random")},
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
