#include "src/bench/stream_benchmark.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "src/bench/measures.h"
#include "src/bench/operator_profile.h"
#include "src/kernels/kernel_choice.h"
#include "src/model/nn/precision.h"
#include "src/pipeline/text_to_motion.h"
#include "src/runtime/compute_throughput.h"
#include "src/stream/compute_bound.h"
#include "src/stream/motion_stream.h"
#include "src/util/compute_settings.h"
#include "src/util/error.h"

namespace ms::bench {
nlohmann::json benchmark_stream(const train::RunConfig& c, const c10::Device& device,
                                const StreamBenchmarkOptions& options) {
  const int64_t count = options.instructions;
  const double seconds = options.seconds;
  if (count < 1) throw UsageError("--instructions must be at least 1");
  if (!(seconds > 0)) throw UsageError("--seconds must be positive");
  seed_everything(c.seed);
  const std::vector<std::string>& prompts = benchmark_prompts();
  auto generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(c), device, prompts);
  // The time inside the product and attention kernels up to each instruction's first
  // frame (read at its first chunk; everything runs on this thread).
  double kernel_s_at_first_chunk = 0;
  int64_t last_segment = -1;
  stream::MotionStream motion_stream(*generator, {2}, [&](const stream::FrameChunk& chunk) {
    if (chunk.segment == last_segment) return;
    last_segment = chunk.segment;
    kernel_s_at_first_chunk = kernels::kernel_activity().seconds_on_this_thread;
  });

  const double warmup = motion_stream.generate({prompts[0], seconds}).to_first_frame_s;  // allocations, caches
  std::vector<double> first, kernels_s, text_s, base_s, residual_s, chunk_s;
  double motion_s = 0, compute_s = 0;
  OperatorProfile profile(options.profile);
  const kernels::KernelActivity team_before = kernels::kernel_activity();
  for (int64_t i = 0; i < count; ++i) {
    const double kernel_s_before = kernels::kernel_activity().seconds_on_this_thread;
    const stream::SegmentTiming t = motion_stream.generate({prompts[static_cast<size_t>(i) % prompts.size()], seconds});
    first.push_back(t.to_first_frame_s);
    kernels_s.push_back(kernel_s_at_first_chunk - kernel_s_before);
    text_s.push_back(t.codes.text_s);
    base_s.push_back(t.codes.base_layer_s);
    residual_s.push_back(t.codes.residual_layers_s);
    chunk_s.push_back(t.first_chunk_s);
    motion_s += static_cast<double>(t.frames) / c.data.fps;
    compute_s += t.to_last_frame_s;
  }
  profile.write("instruction", static_cast<double>(count));
  const kernels::KernelActivity team_after = kernels::kernel_activity();
  double text_tokens = 0;
  for (const auto& p : prompts) text_tokens += static_cast<double>(generator->mask_text().token_ids(p).size());
  text_tokens /= static_cast<double>(prompts.size());
  const int64_t tokens = generator->tokens_for(seconds);
  const double macs =
      stream::first_frame_macs(std::llround(text_tokens), tokens, c.generate.memory_tokens, *generator, 2);
  const model::TransformerOptions& mask = c.mask.backbone();
  const int64_t rows = 2 * (c.generate.memory_tokens + tokens) / mask.compression();
  const double gflops = runtime::matmul_gflops(rows, mask.width(), mask.ffn_width(), c.precision, device,
                                                runtime::Products::kInference);
  const double bound = 2.0 * macs / (gflops * 1e9);

  // Single latencies vary a lot on a shared machine; the median of the (up to) nine
  // instructions centred on the k-th says whether latency grows with k.
  const int64_t window = std::min<int64_t>(9, count);
  const auto window_median = [&](int64_t begin) {
    return percentile({first.begin() + begin, first.begin() + begin + window}, 0.5);
  };
  nlohmann::json by_instruction, by_window;
  for (int64_t k : {int64_t{1}, int64_t{10}, int64_t{50}, int64_t{100}}) {
    if (k > count) continue;
    by_instruction[std::to_string(k)] = first[static_cast<size_t>(k - 1)];
    by_window[std::to_string(k)] = window_median(std::clamp<int64_t>(k - 5, 0, count - window));
  }
  const double p50 = percentile(first, 0.5);
  // Products and attention alone (kernels::kernel_seconds_on_this_thread's kernels), at
  // their real shapes and with the weights streamed from memory as the model streams them;
  // 0 where they do not run on those kernels.
  const double kernels_p50 = percentile(kernels_s, 0.5);
  return {{"precision", model::precision_name(c.precision)},
          {"threads", c.threads},
          {"thread_environment", thread_environment()},
          {"instructions", count},
          {"seconds_per_instruction", seconds},
          {"memory_tokens", c.generate.memory_tokens},
          {"warmup_latency_s", warmup},
          {"latency_p50_s", p50},
          {"latency_p95_s", percentile(first, 0.95)},
          {"latency_by_instruction_s", by_instruction},
          {"latency_window_p50_s", by_window},
          {"latency_last_over_first", window_median(count - window) / window_median(0)},
          {"latency_s", first},
          // Where the first frame's time goes (p50 of each part).
          {"parts_p50_s",
           {{"text", percentile(text_s, 0.5)},
            {"mask_transformer", percentile(base_s, 0.5)},
            {"residual_transformer", percentile(residual_s, 0.5)},
            {"first_chunk_decoded", percentile(chunk_s, 0.5)}}},
          {"realtime_factor", motion_s / compute_s},
          {"first_frame_gflop", 2.0 * macs / 1e9},
          {"matmul_gflops_per_s", gflops},
          {"compute_bound_s", bound},
          {"p50_over_bound", p50 / bound},
          {"kernels_p50_s", kernels_p50},
          {"kernels_over_bound", kernels_p50 / bound},
          // Kernels split over a kernel team, and chunks the caller ran
          // for a thread that had no core in time (kernel_team.h).
          {"team_kernels_split", team_after.kernels_split - team_before.kernels_split},
          {"team_chunks_taken_over", team_after.chunks_taken_over - team_before.chunks_taken_over}};
}


}  // namespace ms::bench
