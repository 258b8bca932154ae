#include "src/bench/operator_profile.h"

#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "src/bench/measures.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::bench {

namespace {

namespace profiler = torch::autograd::profiler;

std::string shapes_text(const std::vector<std::vector<int64_t>>& shapes) {
  std::string text;
  for (const auto& shape : shapes) {
    if (!text.empty()) text += " ";
    text += "[" + fmt::format("{}", fmt::join(shape, ",")) + "]";
  }
  return text;
}

using Key = std::pair<std::string, std::string>;  // operator, input shapes

// Self times of each operator's calls, in microseconds: each thread's push and pop events
// paired into calls, a call's self time its duration less its direct children's.
std::map<Key, std::vector<double>> calls_by_operator(const profiler::thread_event_lists& lists) {
  std::map<Key, std::vector<double>> calls;
  for (const auto& events : lists) {
    struct Open {
      const profiler::LegacyEvent* push;
      double children_us;
    };
    std::vector<Open> open;
    for (const auto& event : events) {
      if (event.kind() == profiler::EventKind::PushRange) {
        open.push_back({&event, 0.0});
      } else if (event.kind() == profiler::EventKind::PopRange && !open.empty()) {
        const Open call = open.back();
        open.pop_back();
        const double us = call.push->cpuElapsedUs(event);
        if (!open.empty()) open.back().children_us += us;
        calls[{call.push->name(), shapes_text(call.push->shapes())}].push_back(us - call.children_us);
      }
    }
  }
  return calls;
}

}  // namespace

OperatorProfile::OperatorProfile(std::string path) : path_(std::move(path)) {
  if (path_.empty()) return;
  const std::filesystem::path parent = std::filesystem::absolute(path_).parent_path();
  if (!std::filesystem::is_directory(parent))
    throw UsageError("--profile " + path_ + ": the folder " + parent.string() + " does not exist");
  profiler::enableProfilerLegacy(torch::profiler::impl::ProfilerConfig(torch::profiler::impl::ProfilerState::CPU,
                                                                      /*report_input_shapes=*/true));
  active_ = true;
}

OperatorProfile::~OperatorProfile() {
  if (active_) profiler::disableProfilerLegacy();
}

void OperatorProfile::write(const std::string& per, double units) {
  if (!active_) return;
  active_ = false;
  const auto calls = calls_by_operator(profiler::disableProfilerLegacy());
  struct Row {
    const Key* key;
    size_t count;
    double median_us, total_us;
  };
  std::vector<Row> rows;
  for (const auto& [key, self_us] : calls) {
    double total = 0;
    for (double us : self_us) total += us;
    rows.push_back({&key, self_us.size(), percentile(self_us, 0.5), total});
  }
  std::sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) {
    return a.median_us * static_cast<double>(a.count) > b.median_us * static_cast<double>(b.count);
  });
  write_file_atomic(path_, [&](std::ostream& out) {
    out << fmt::format("operator\tinput shapes\tcalls per {0}\tmedian self us\ttypical self ms per {0}\t"
                       "summed self ms per {0}\n",
                       per);
    for (const Row& r : rows)
      out << fmt::format("{}\t{}\t{:.1f}\t{:.2f}\t{:.3f}\t{:.3f}\n", r.key->first, r.key->second,
                         static_cast<double>(r.count) / units, r.median_us,
                         r.median_us * static_cast<double>(r.count) / units / 1e3, r.total_us / units / 1e3);
  });
}

}  // namespace ms::bench
