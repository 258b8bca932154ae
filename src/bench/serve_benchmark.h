// `bench serve`'s measurement: how many sessions one `motionstream serve` keeps in real
// time on this machine. The server's own engine (serve::SessionHub) runs in-process, no
// HTTP, with paper-size models at random weights (or a run's trained ones); each of N
// sessions gets a new instruction whenever its motion has `lead` seconds left to play, as
// a client typing one instruction per `seconds` of motion would, for `motion_seconds` of
// motion each.
#pragma once
#include <c10/core/Device.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <vector>

#include "train/run_config.h"

namespace ms::bench {

struct ServeBenchmarkOptions {
  std::vector<int64_t> sessions = {1, 2, 4, 8, 16};  // N, each measured on its own
  double seconds = 3;            // motion per instruction
  double motion_seconds = 30;    // motion per session and N
  double lead_seconds = 1.0;     // serve's --lead
  int64_t interrupts = 0;        // then this many interrupts of one session's playing motion
  bool trained = false;          // the config's run directory's trained models, not random weights
};

// Per N: latency from an instruction to its first frame (p50, p95), playback underruns
// (a session whose motion ran out before its next frames came) and whether every session
// stayed real time; max_realtime_sessions is the largest N that did. With interrupts:
// for each, the motion still due to play before the cut (`due_s`: what is left of the
// token on screen) and the time from the request to the first new frame (`latency_s`);
// with trained models, the Peak Jerk and AUJ of the joins at the interrupts beside those
// of as many ordinary joins (`joins`; null with random weights, whose motion is noise).
nlohmann::json benchmark_serve(const train::RunConfig& c, const c10::Device& device,
                               const ServeBenchmarkOptions& options);

}  // namespace ms::bench
