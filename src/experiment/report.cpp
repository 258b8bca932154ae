#include "src/experiment/report.h"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>

#include "eval/metrics.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::experiment {

namespace {

namespace fs = std::filesystem;

// A protocol's generated-motion metrics of one run: {metric: (mean, ci95)}. Files with
// "generated" rows (t2m, composition) or flat numbers (reconstruction: no interval).
using Metrics = std::map<std::string, std::pair<double, double>>;

Metrics read_metrics(const fs::path& file, const char* row) {
  Metrics out;
  if (!fs::exists(file)) return out;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_file(file));
  } catch (const nlohmann::json::exception& e) {
    throw DataError(file.string() + ": not JSON (" + e.what() + ")");
  }
  if (j.contains("generated")) {
    if (!j.contains(row)) return out;
    for (const auto& [k, v] : j[row].items())
      if (v.is_object() && v.contains("mean")) out[k] = {v["mean"].get<double>(), v.value("ci95", 0.0)};
  } else if (std::string(row) == "generated") {
    for (const auto& [k, v] : j.items())
      if (v.is_number()) out[k] = {v.get<double>(), 0.0};
  }
  return out;
}

// `metric` over the runs of one variant: the mean over seeds ± 1.96·σ/√n, or with one
// run its own interval; nullopt where no run has it.
std::optional<eval::MeanCi> summarise(const std::vector<Metrics>& runs, const std::string& metric) {
  std::vector<double> means;
  double ci = 0;
  for (const auto& m : runs)
    if (auto it = m.find(metric); it != m.end()) means.push_back(it->second.first), ci = it->second.second;
  if (means.empty()) return std::nullopt;
  return means.size() > 1 ? eval::mean_ci(means) : eval::MeanCi{means[0], ci};
}

// The commit of the binary that wrote an evaluation ("" where the file has none).
std::string commit_of(const fs::path& file) {
  if (!fs::exists(file)) return "";
  const auto j = nlohmann::json::parse(read_file(file), nullptr, false);
  return j.is_object() && j.contains("commit") && j["commit"].is_string() ? j["commit"].get<std::string>() : "";
}

// "Evaluations made at commit C." or, for several binaries, each commit with its count.
std::string commits_line(const Sweep& sweep, const std::vector<int64_t>& seeds) {
  std::map<std::string, int> commits;
  int evaluations = 0;
  for (const auto& protocol : sweep.protocols)
    for (const auto& v : sweep.variants)
      for (int64_t seed : seeds) {
        const fs::path file = variant_run_dir(sweep, v, seed) / "eval" / (protocol + ".json");
        if (!fs::exists(file)) continue;
        ++evaluations;
        const std::string commit = commit_of(file);
        ++commits[commit.empty() ? "not recorded" : commit];
      }
  if (evaluations == 0) return "";
  if (commits.size() == 1)
    return commits.count("not recorded") ? "The evaluations do not record the commit of their binary.\n"
                                         : "Evaluations made by the binary of commit " + commits.begin()->first + ".\n";
  std::string line = "Evaluations made by the binaries of several commits:";
  for (const auto& [commit, n] : commits) line += fmt::format(" {} ({} evaluations);", commit, n);
  line.back() = '.';
  return line + "\n";
}

std::string cell(double mean, double ci) {
  return ci > 0 ? fmt::format("{:.3f} ± {:.3f}", mean, ci) : fmt::format("{:.3f}", mean);
}

const char* kColours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2"};

// A chart's page and axes: `x_ends` written under the x axis's ends, y's ends beside the
// y axis, the labels; px and py map values into the plot.
struct Chart {
  double width, height, left, right, top, bottom;
  double x0, x1, y0, y1;
  double px(double x) const { return left + (x - x0) / (x1 - x0) * (width - left - right); }
  double py(double y) const { return height - bottom - (y - y0) / (y1 - y0) * (height - top - bottom); }
  std::string frame(const std::string& title, const std::pair<std::string, std::string>& x_ends,
                    const std::string& x_label, const std::string& y_label) const {
    std::string svg = fmt::format(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
        "font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{0}\" height=\"{1}\" fill=\"white\"/>\n"
        "<text x=\"{2}\" y=\"18\" font-size=\"14\">{3}</text>\n",
        width, height, left, title);
    svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"black\"/>\n", left, height - bottom,
                       width - right);
    svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"black\"/>\n", left, top,
                       height - bottom);
    svg += fmt::format("<text x=\"{}\" y=\"{}\">{}</text><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", left,
                       height - bottom + 16, x_ends.first, width - right, height - bottom + 16, x_ends.second);
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{:.4g}</text><text x=\"{}\" y=\"{}\" "
                       "text-anchor=\"end\">{:.4g}</text>\n",
                       left - 4, height - bottom, y0, left - 4, top + 10, y1);
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", (left + width - right) / 2,
                       height - 8, x_label);
    svg += fmt::format("<text x=\"14\" y=\"{0}\" transform=\"rotate(-90 14 {0})\" text-anchor=\"middle\">{1}</text>\n",
                       (top + height - bottom) / 2, y_label);
    return svg;
  }
};

}  // namespace

std::string line_chart_svg(const std::string& title, const std::string& y_label, const std::vector<Series>& series) {
  Chart c{640, 360, 70, 170, 30, 45, std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(),
          std::numeric_limits<double>::max(), -std::numeric_limits<double>::max()};
  for (const auto& s : series)
    for (const auto& [x, y] : s.points) {
      c.x0 = std::min(c.x0, x), c.x1 = std::max(c.x1, x), c.y0 = std::min(c.y0, y), c.y1 = std::max(c.y1, y);
    }
  if (c.x0 > c.x1) c.x0 = 0, c.x1 = 1, c.y0 = 0, c.y1 = 1;  // no points: empty axes
  if (c.x1 == c.x0) c.x1 = c.x0 + 1;
  if (c.y1 == c.y0) c.y1 = c.y0 + 1;
  std::string svg = c.frame(title, {fmt::format("{:g}", c.x0), fmt::format("{:g}", c.x1)}, "step", y_label);
  for (size_t i = 0; i < series.size(); ++i) {
    const char* colour = kColours[i % (sizeof(kColours) / sizeof(kColours[0]))];
    std::string points;
    for (const auto& [x, y] : series[i].points) points += fmt::format("{:.1f},{:.1f} ", c.px(x), c.py(y));
    svg += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>\n", colour, points);
    const double ly = c.top + 14 + 18.0 * static_cast<double>(i), legend = c.width - c.right;
    svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"{3}\" stroke-width=\"3\"/>"
                       "<text x=\"{4}\" y=\"{5}\">{6}</text>\n",
                       legend + 10, ly, legend + 30, colour, legend + 36, ly + 4, series[i].name);
  }
  return svg + "</svg>\n";
}

std::string scatter_svg(const std::string& title, const std::string& x_label, const std::string& y_label,
                        const std::vector<ScatterPoint>& points) {
  Chart c{640, 400, 70, 30, 30, 50, std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(),
          std::numeric_limits<double>::max(), -std::numeric_limits<double>::max()};
  for (const auto& p : points) {
    c.x0 = std::min(c.x0, p.x - p.x_ci), c.x1 = std::max(c.x1, p.x + p.x_ci);
    c.y0 = std::min(c.y0, p.y - p.y_ci), c.y1 = std::max(c.y1, p.y + p.y_ci);
  }
  if (c.x0 > c.x1) c.x0 = 0, c.x1 = 1, c.y0 = 0, c.y1 = 1;  // no points: empty axes
  // A margin of a tenth of each range, so no point sits on an axis.
  const double dx = c.x1 > c.x0 ? (c.x1 - c.x0) / 10 : 0.5, dy = c.y1 > c.y0 ? (c.y1 - c.y0) / 10 : 0.5;
  c.x0 -= dx, c.x1 += dx, c.y0 -= dy, c.y1 += dy;
  std::string svg = c.frame(title, {fmt::format("{:.4g}", c.x0), fmt::format("{:.4g}", c.x1)}, x_label, y_label);
  for (size_t i = 0; i < points.size(); ++i) {
    const ScatterPoint& p = points[i];
    const char* colour = kColours[i % (sizeof(kColours) / sizeof(kColours[0]))];
    const double cx = c.px(p.x), cy = c.py(p.y);
    svg += fmt::format("<g class=\"point\"><line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\"/>",
                       c.px(p.x - p.x_ci), cy, c.px(p.x + p.x_ci), cy, colour);
    svg += fmt::format("<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\"/>", cx,
                       c.py(p.y - p.y_ci), cx, c.py(p.y + p.y_ci), colour);
    svg += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"4\" fill=\"{}\"/>", cx, cy, colour);
    svg += fmt::format("<text x=\"{:.1f}\" y=\"{:.1f}\">{}</text></g>\n", cx + 6, cy - 6, p.name);
  }
  return svg + "</svg>\n";
}

PairedDifference paired_difference(const std::vector<double>& differences) {
  // Two-sided 97.5 % quantiles of Student's t for 1..30 degrees of freedom.
  static const double kT[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                              2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                              2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  const size_t n = differences.size();
  double mean = 0;
  for (double d : differences) mean += d / static_cast<double>(n);
  double squares = 0;
  for (double d : differences) squares += (d - mean) * (d - mean);
  const double sd = std::sqrt(squares / static_cast<double>(n - 1));
  const double t = n - 1 <= 30 ? kT[n - 2] : 1.96;
  return {mean, t * sd / std::sqrt(static_cast<double>(n))};
}

Report sweep_report(const Sweep& sweep, const std::vector<int64_t>& seeds) {
  Report report;
  report.markdown = "# " + sweep.name + "\n\nFrom `" + sweep.file.string() + "`: " + std::to_string(seeds.size()) +
                    " seed(s) per variant; mean ± 1.96·σ/√n across seeds (T2M's convention; one seed: the protocol's "
                    "interval over its repetitions). Paper rows: " +
                    (sweep.paper_source.empty() ? "none" : "from " + sweep.paper_source + ", each named under its table") +
                    ".\n";
  if (const std::string commits = commits_line(sweep, seeds); !commits.empty()) report.markdown += "\n" + commits;
  report.csv = "protocol,row,variant,metric,mean,ci95,seeds\n";
  for (const auto& protocol : sweep.protocols) {
    const auto file_of = [&](const Variant& v, int64_t seed) {
      return variant_run_dir(sweep, v, seed) / "eval" / (protocol + ".json");
    };
    std::vector<std::string> columns;
    if (auto it = sweep.report_columns.find(protocol); it != sweep.report_columns.end()) {
      columns = it->second;
    } else {
      std::set<std::string> found;
      for (const auto& v : sweep.variants)
        for (int64_t seed : seeds)
          for (const auto& [k, value] : read_metrics(file_of(v, seed), "generated")) found.insert(k);
      columns.assign(found.begin(), found.end());
    }
    const auto table_header = [&](const std::string& first) {
      report.markdown += "| " + first + " |";
      for (const auto& c : columns) report.markdown += " " + c + " |";
      report.markdown += "\n|---|";
      for (size_t i = 0; i < columns.size(); ++i) report.markdown += "---|";
      report.markdown += "\n";
    };
    report.markdown += "\n## " + protocol + "\n\n";
    table_header("row");
    const auto add_row = [&](const std::string& row, const std::string& variant,
                             const std::vector<Metrics>& runs) {
      report.markdown += "| " + row + " |";
      for (const auto& c : columns) {
        const std::optional<eval::MeanCi> summary = summarise(runs, c);
        if (!summary) {
          report.markdown += " – |";
          continue;
        }
        const size_t count = std::count_if(runs.begin(), runs.end(), [&](const Metrics& m) { return m.count(c) > 0; });
        report.markdown += " " + cell(summary->mean, summary->ci95) + " |";
        report.csv += fmt::format("{},{},{},{},{:.6g},{:.6g},{}\n", protocol, row.substr(0, row.find(':')), variant, c,
                                  summary->mean, summary->ci95, count);
      }
      report.markdown += "\n";
    };
    for (const auto& v : sweep.variants) {
      std::vector<Metrics> runs;
      for (int64_t seed : seeds)
        if (Metrics m = read_metrics(file_of(v, seed), "generated"); !m.empty()) runs.push_back(std::move(m));
      add_row("ours: " + v.name + (runs.size() < seeds.size() ? fmt::format(" ({} of {} seeds run)", runs.size(), seeds.size()) : ""),
              v.name, runs);
      if (auto table = sweep.paper_rows.find(protocol); table != sweep.paper_rows.end())
        if (auto it = table->second.find(v.name); it != table->second.end()) {
          Metrics paper;
          for (const auto& [k, value] : it->second.metrics) paper[k] = {value, 0.0};
          add_row("paper: " + v.name, v.name, {paper});
        }
    }
    std::vector<Metrics> real;
    for (int64_t seed : seeds)
      if (Metrics m = read_metrics(file_of(sweep.variants.front(), seed), "real"); !m.empty()) real.push_back(m);
    if (!real.empty()) add_row("real motion", "real", real);
    if (auto table = sweep.paper_rows.find(protocol); table != sweep.paper_rows.end() && !table->second.empty()) {
      report.markdown += "\nPaper rows, " + sweep.paper_source + ":";
      for (const auto& v : sweep.variants)
        if (auto it = table->second.find(v.name); it != table->second.end())
          report.markdown += " " + v.name + " — " + it->second.from + ";";
      report.markdown.back() = '.';
      report.markdown += "\n";
    }

    // Each variant against the first, paired by seed: seeds share the data and the
    // stages a variant takes from the first, so the per-seed difference removes the
    // seed's own effect, which the rows above keep.
    if (sweep.variants.size() < 2 || seeds.size() < 2) continue;
    const Variant& base = sweep.variants.front();
    report.markdown += "\nDifference to " + base.name +
                       ", paired by seed: mean ± 95 % Student-t interval over the seeds both ran (* when it excludes "
                       "0)\n\n";
    table_header("variant");
    for (size_t vi = 1; vi < sweep.variants.size(); ++vi) {
      const Variant& v = sweep.variants[vi];
      report.markdown += "| " + v.name + " − " + base.name + " |";
      for (const auto& c : columns) {
        std::vector<double> differences;
        for (int64_t seed : seeds) {
          const Metrics mine = read_metrics(file_of(v, seed), "generated"), theirs = read_metrics(file_of(base, seed), "generated");
          if (mine.count(c) && theirs.count(c)) differences.push_back(mine.at(c).first - theirs.at(c).first);
        }
        if (differences.size() < 2) {
          report.markdown += " – |";
          continue;
        }
        const PairedDifference d = paired_difference(differences);
        report.markdown += fmt::format(" {:+.3f} ± {:.3f}{} |", d.mean, d.half_width, std::abs(d.mean) > d.half_width ? " *" : "");
        report.csv += fmt::format("{},paired_difference,{},{},{:.6g},{:.6g},{}\n", protocol, v.name, c, d.mean,
                                  d.half_width, differences.size());
      }
      report.markdown += "\n";
    }
  }

  // Trade-offs: each variant's mean ± interval of one metric against another's.
  if (!sweep.tradeoffs.empty()) report.markdown += "\n## Trade-offs\n";
  for (const TradeOff& t : sweep.tradeoffs) {
    std::vector<ScatterPoint> points;
    for (const auto& v : sweep.variants) {
      std::vector<Metrics> x_runs, y_runs;
      for (int64_t seed : seeds) {
        const fs::path eval = variant_run_dir(sweep, v, seed) / "eval";
        if (Metrics m = read_metrics(eval / (t.x_protocol + ".json"), "generated"); !m.empty()) x_runs.push_back(m);
        if (Metrics m = read_metrics(eval / (t.y_protocol + ".json"), "generated"); !m.empty()) y_runs.push_back(m);
      }
      const std::optional<eval::MeanCi> x = summarise(x_runs, t.x_metric), y = summarise(y_runs, t.y_metric);
      if (x && y) points.push_back({v.name, x->mean, x->ci95, y->mean, y->ci95});
    }
    const std::string x_label = t.x_protocol + " " + t.x_metric, y_label = t.y_protocol + " " + t.y_metric;
    const std::string name = sweep.name + "_" + t.y_protocol + "_" + t.y_metric + "_vs_" + t.x_protocol + "_" +
                             t.x_metric + ".svg";
    report.figures.emplace_back(name, scatter_svg(sweep.name + ": " + y_label + " against " + x_label, x_label, y_label, points));
    report.markdown += "\n![" + y_label + " against " + x_label + "](" + name + ")\n";
  }

  // Training curves, per stage, of every variant that trains it (first seed): the train
  // loss, and the validation metric that chose its best checkpoint.
  for (const auto& stage : kModelStages) {
    std::vector<Series> loss, validation;
    std::string selected_by;
    for (const auto& v : sweep.variants) {
      if (std::find(v.train.begin(), v.train.end(), stage) == v.train.end()) continue;
      const fs::path log = variant_run_dir(sweep, v, seeds.front()) / stage / "metrics.jsonl";
      if (!fs::exists(log)) continue;
      Series train{v.name, {}}, val{v.name, {}};
      std::ifstream in(log);
      for (std::string line; std::getline(in, line);) {
        const auto j = nlohmann::json::parse(line, nullptr, false);
        if (j.is_discarded() || !j.contains("step")) continue;
        const double step = j["step"].get<double>();
        if (j.value("split", "") == "train" && j.contains("loss")) train.points.emplace_back(step, j["loss"].get<double>());
        if (j.value("split", "") != "val" || !j.contains("selected_by")) continue;
        const std::string metric = j["selected_by"].get<std::string>();
        if (selected_by.empty()) selected_by = metric;
        if (metric == selected_by && j.contains(metric)) val.points.emplace_back(step, j[metric].get<double>());
      }
      if (!train.points.empty()) loss.push_back(std::move(train));
      if (!val.points.empty()) validation.push_back(std::move(val));
    }
    const std::string seed = " (seed " + std::to_string(seeds.front()) + ")";
    const auto add_figure = [&](const std::string& what, const std::string& file, const std::string& y_label,
                                const std::vector<Series>& series) {
      if (series.empty()) return;
      const std::string name = sweep.name + "_" + stage + "_" + file + ".svg";
      report.figures.emplace_back(name, line_chart_svg(sweep.name + ": " + stage + " " + what + seed, y_label, series));
      report.markdown += "\n![" + stage + " " + what + "](" + name + ")\n";
    };
    add_figure("training loss", "loss", "loss", loss);
    add_figure("validation " + selected_by, "val", selected_by, validation);
  }
  return report;
}

void write_report(const Report& report, const Sweep& sweep, const fs::path& dir) {
  fs::create_directories(dir);
  write_file_atomic(dir / (sweep.name + ".md"), [&](std::ostream& out) { out << report.markdown; });
  write_file_atomic(dir / (sweep.name + ".csv"), [&](std::ostream& out) { out << report.csv; });
  for (const auto& figure : report.figures)  // (C++17 lambdas cannot capture structured bindings)
    write_file_atomic(dir / figure.first, [&](std::ostream& out) { out << figure.second; });
}

}  // namespace ms::experiment
