#include "src/experiment/sweep.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <set>

#include "src/config/schema.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "train/run_config.h"

namespace ms::experiment {

namespace {

namespace fs = std::filesystem;

class Reader {
 public:
  explicit Reader(fs::path file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const YAML::Node& node, const std::string& key, const std::string& what) const {
    throw UsageError(config::where(file_.string(), node) + ": " + key + ": " + what);
  }
  void require_keys(const YAML::Node& map, const std::string& key, const std::set<std::string>& known) const {
    if (!map.IsMap()) fail(map, key, "expected a map");
    for (const auto& entry : map) {
      const std::string name = entry.first.as<std::string>();
      if (!known.count(name)) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        fail(entry.first, key.empty() ? name : key + "." + name, "unknown key (known: " + list + ")");
      }
    }
  }
  template <typename T>
  T scalar(const YAML::Node& node, const std::string& key) const {
    try {
      return node.as<T>();
    } catch (const YAML::Exception&) {
      fail(node, key, "wrong type");
    }
  }
  std::vector<std::string> names(const YAML::Node& node, const std::string& key,
                                 const std::vector<std::string>& allowed) const {
    if (!node.IsSequence()) fail(node, key, "expected a list");
    std::vector<std::string> out;
    for (const auto& item : node) {
      const std::string name = scalar<std::string>(item, key);
      if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), name) == allowed.end()) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        fail(item, key, "'" + name + "' is not one of " + list);
      }
      out.push_back(name);
    }
    return out;
  }
  // {key: value, ...} as "key=value" overrides (values as written; lists in flow form).
  std::vector<std::string> overrides(const YAML::Node& node, const std::string& key) const {
    if (!node.IsMap()) fail(node, key, "expected a map of config keys to values");
    std::vector<std::string> out;
    for (const auto& entry : node) {
      YAML::Emitter value;
      value << YAML::Flow << entry.second;
      out.push_back(entry.first.as<std::string>() + "=" + value.c_str());
    }
    return out;
  }

 private:
  fs::path file_;
};

}  // namespace

Sweep load_sweep(const fs::path& file) {
  if (!fs::exists(file)) throw UsageError(file.string() + ": sweep file not found");
  YAML::Node root;
  try {
    root = YAML::Load(read_file(file));
  } catch (const YAML::ParserException& e) {
    throw UsageError(file.string() + ":" + std::to_string(e.mark.line + 1) + ": invalid YAML: " + e.msg);
  }
  const Reader r(file);
  r.require_keys(root, "", {"config", "run_root", "seeds", "set", "data", "protocols", "split", "variants", "report", "paper", "tradeoffs", "slurm"});
  Sweep sweep;
  sweep.file = file;
  sweep.name = file.stem().string();
  if (root["config"] && !r.scalar<std::string>(root["config"], "config").empty())
    sweep.config = file.parent_path() / r.scalar<std::string>(root["config"], "config");
  sweep.run_root = root["run_root"] ? fs::path(r.scalar<std::string>(root["run_root"], "run_root"))
                                    : fs::path("runs/sweeps") / sweep.name;
  if (!root["seeds"] || !root["seeds"].IsSequence() || root["seeds"].size() == 0)
    r.fail(root["seeds"] ? root["seeds"] : root, "seeds", "a non-empty list of seeds is required");
  for (const auto& seed : root["seeds"]) sweep.seeds.push_back(r.scalar<int64_t>(seed, "seeds"));
  if (root["set"]) sweep.overrides = r.overrides(root["set"], "set");
  if (root["data"]) {
    r.require_keys(root["data"], "data", {"clips", "sequences"});
    sweep.data.clips = r.scalar<int64_t>(root["data"]["clips"], "data.clips");
    if (root["data"]["sequences"]) sweep.data.sequences = r.scalar<int64_t>(root["data"]["sequences"], "data.sequences");
    if (sweep.data.clips < 1) r.fail(root["data"]["clips"], "data.clips", "must be >= 1");
  }
  sweep.protocols = root["protocols"] ? r.names(root["protocols"], "protocols", kProtocols)
                                      : std::vector<std::string>{"t2m"};
  if (root["split"]) sweep.split = r.scalar<std::string>(root["split"], "split");
  if (!root["variants"] || !root["variants"].IsSequence() || root["variants"].size() == 0)
    r.fail(root["variants"] ? root["variants"] : root, "variants", "a non-empty list of variants is required");
  std::set<std::string> seen;
  for (const auto& node : root["variants"]) {
    r.require_keys(node, "variants", {"name", "set", "train"});
    if (!node["name"]) r.fail(node, "variants", "every variant needs a name");
    Variant v;
    v.name = r.scalar<std::string>(node["name"], "variants.name");
    if (v.name.empty() || v.name.find_first_of("/ \t") != std::string::npos)
      r.fail(node["name"], "variants.name", "'" + v.name + "' must be non-empty, without '/' or spaces");
    if (!seen.insert(v.name).second) r.fail(node["name"], "variants.name", "'" + v.name + "' appears twice");
    if (node["set"]) v.overrides = r.overrides(node["set"], "variants." + v.name + ".set");
    if (sweep.variants.empty()) {
      if (node["train"]) r.fail(node["train"], "variants." + v.name + ".train", "the first variant trains every stage");
      v.train = kModelStages;
    } else if (node["train"]) {
      v.train = r.names(node["train"], "variants." + v.name + ".train", kModelStages);
    }
    sweep.variants.push_back(std::move(v));
  }
  if (root["report"]) {
    r.require_keys(root["report"], "report", {kProtocols.begin(), kProtocols.end()});
    for (const auto& entry : root["report"])
      sweep.report_columns[entry.first.as<std::string>()] =
          r.names(entry.second, "report." + entry.first.as<std::string>(), {});
  }
  if (root["paper"]) {
    std::set<std::string> keys(kProtocols.begin(), kProtocols.end());
    keys.insert("source");
    r.require_keys(root["paper"], "paper", keys);
    if (!root["paper"]["source"]) r.fail(root["paper"], "paper.source", "name the document the numbers come from");
    sweep.paper_source = r.scalar<std::string>(root["paper"]["source"], "paper.source");
    for (const auto& protocol : root["paper"]) {
      const std::string name = protocol.first.as<std::string>();
      if (name == "source") continue;
      if (!protocol.second.IsMap()) r.fail(protocol.second, "paper." + name, "expected a map of variants");
      for (const auto& row : protocol.second) {
        const std::string variant = row.first.as<std::string>(), key = "paper." + name + "." + variant;
        if (!seen.count(variant)) r.fail(row.first, "paper." + name, "'" + variant + "' is not a variant");
        if (!row.second.IsMap()) r.fail(row.second, key, "expected a map of metrics");
        if (!row.second["from"]) r.fail(row.second, key + ".from", "name the table and row the numbers are read from");
        Sweep::PaperRow& paper_row = sweep.paper_rows[name][variant];
        for (const auto& metric : row.second) {
          const std::string metric_name = metric.first.as<std::string>();
          if (metric_name == "from")
            paper_row.from = r.scalar<std::string>(metric.second, key + ".from");
          else
            paper_row.metrics[metric_name] = r.scalar<double>(metric.second, key + "." + metric_name);
        }
      }
    }
  }
  if (root["tradeoffs"]) {
    if (!root["tradeoffs"].IsSequence()) r.fail(root["tradeoffs"], "tradeoffs", "expected a list of {x, y}");
    for (size_t i = 0; i < root["tradeoffs"].size(); ++i) {
      const YAML::Node figure = root["tradeoffs"][i];
      const std::string key = "tradeoffs[" + std::to_string(i) + "]";
      r.require_keys(figure, key, {"x", "y"});
      const auto axis = [&](const char* name, std::string& protocol, std::string& metric) {
        if (!figure[name]) r.fail(figure, key + "." + name, "expected protocol.metric");
        const std::string text = r.scalar<std::string>(figure[name], key + "." + name);
        const size_t dot = text.find('.');
        protocol = text.substr(0, dot);
        if (dot == std::string::npos || dot + 1 == text.size() ||
            std::find(sweep.protocols.begin(), sweep.protocols.end(), protocol) == sweep.protocols.end())
          r.fail(figure[name], key + "." + name, "'" + text + "' is not protocol.metric of one of the sweep's protocols");
        metric = text.substr(dot + 1);
      };
      TradeOff t;
      axis("x", t.x_protocol, t.x_metric);
      axis("y", t.y_protocol, t.y_metric);
      sweep.tradeoffs.push_back(std::move(t));
    }
  }
  if (root["slurm"]) sweep.slurm_options = r.names(root["slurm"], "slurm", {});
  // Every variant's config must resolve: a wrong key fails now, not hours into the sweep.
  for (const Variant& v : sweep.variants) {
    try {
      train::load_config(sweep.config, variant_overrides(sweep, v, sweep.seeds.front()));
    } catch (const UsageError& e) {
      throw UsageError(file.string() + ": variant " + v.name + ": " + e.what());
    }
  }
  return sweep;
}

fs::path variant_run_dir(const Sweep& sweep, const Variant& variant, int64_t seed) {
  return sweep.run_root / variant.name / ("seed" + std::to_string(seed));
}

fs::path evaluator_run_dir(const Sweep& sweep) { return sweep.run_root / "evaluator"; }

bool trains_evaluator(const Sweep& sweep) {
  return std::none_of(sweep.overrides.begin(), sweep.overrides.end(),
                      [](const std::string& o) { return o.rfind("eval.evaluator=", 0) == 0; });
}

std::vector<std::string> variant_overrides(const Sweep& sweep, const Variant& variant, int64_t seed,
                                           const fs::path& run_dir) {
  std::vector<std::string> out = sweep.overrides;
  out.insert(out.end(), variant.overrides.begin(), variant.overrides.end());
  out.push_back("run_dir=" + (run_dir.empty() ? variant_run_dir(sweep, variant, seed) : run_dir).string());
  out.push_back("seed=" + std::to_string(seed));
  if (sweep.data.clips > 0) {
    out.push_back("data.root=" + (sweep.run_root / "data" / "synthetic.h5").string());
    out.push_back("data.sequences=" + (sweep.run_root / "data" / "synthetic" / "sequences").string());
  }
  if (trains_evaluator(sweep)) out.push_back("eval.evaluator=" + (evaluator_run_dir(sweep) / "evaluator").string());
  return out;
}

}  // namespace ms::experiment
