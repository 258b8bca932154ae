// motionstream report: a sweep's results as the paper lays them out. For every protocol
// one table: a row per variant — the mean over the seeds of each metric ± 1.96·σ/√n
// across seeds (with one seed, the protocol's own interval over its repetitions) — the
// real motions' row, and the paper's own numbers beside ours (the sweep file names the
// table they come from); then each variant's difference to the first, paired by seed.
// Also a CSV of the same numbers and, for each training stage, SVGs of every variant's
// training loss and of the validation metric that chose its best checkpoint (its first
// seed's metrics.jsonl), and the trade-off figures the sweep file asks for (one metric
// against another across the variants). Missing results are shown as such, never invented.
#pragma once
#include <filesystem>
#include <string>
#include <vector>

#include "src/experiment/sweep.h"

namespace ms::experiment {

struct Report {
  std::string markdown, csv;
  std::vector<std::pair<std::string, std::string>> figures;  // file name, SVG text
};

Report sweep_report(const Sweep& sweep, const std::vector<int64_t>& seeds);

// The mean of per-seed differences (n >= 2) and the half-width of its 95 % Student-t
// interval, t(0.975, n-1)·s/√n with s the sample standard deviation.
struct PairedDifference {
  double mean = 0, half_width = 0;
};
PairedDifference paired_difference(const std::vector<double>& differences);

// Writes <dir>/<sweep>.md, <dir>/<sweep>.csv and the figures (atomically).
void write_report(const Report& report, const Sweep& sweep, const std::filesystem::path& dir);

// A line chart of (step, value) series: axes with their ranges, one coloured polyline
// and legend entry per series.
struct Series {
  std::string name;
  std::vector<std::pair<double, double>> points;
};
std::string line_chart_svg(const std::string& title, const std::string& y_label, const std::vector<Series>& series);

// A scatter chart: one labelled point per variant at (x, y) with its intervals as bars.
struct ScatterPoint {
  std::string name;
  double x = 0, x_ci = 0, y = 0, y_ci = 0;
};
std::string scatter_svg(const std::string& title, const std::string& x_label, const std::string& y_label,
                        const std::vector<ScatterPoint>& points);

}  // namespace ms::experiment
