// An experiment: a sweep file (experiments/NAME.yaml) names a base config, variants of
// it (config overrides, and which training stages each variant trains itself), the
// seeds, the evaluation protocols and the paper's numbers to report beside ours.
//
//   config: ../configs/tiny.yaml     # base config, relative to the sweep file ("" = embedded tiny)
//   run_root: runs/sweeps/NAME       # relative to the working directory
//   seeds: [1234, 7, 11]             # every variant is trained once per seed
//   set: {eval.repeats: 3}           # overrides of every variant
//   data: {clips: 1600, sequences: 60}  # synthetic data made once for the sweep (omit: data.root as configured)
//   protocols: [t2m, composition]
//   split: test                      # the split the protocols evaluate (BABEL: val)
//   variants:
//     - name: full                   # the first variant trains every stage
//     - name: R=1
//       set: {mask.compression: 1}
//       train: [mask]                # trained anew; the other stages are the first variant's
//   report:                          # columns per protocol, in the paper table's order
//     t2m: [fid, r_precision_top1, mm_dist]
//   paper:                           # the paper's own numbers, per protocol and variant
//     source: MotionStream paper (HumanML3D test set)     # the document they are read from
//     t2m:                           # each row names its table and row there
//       R=1: {from: "Table 4, row Baseline", fid: 0.077}
//   tradeoffs:                       # figures of one metric against another, a point per variant
//     - {x: composition.peak_jerk, y: t2m.fid}
//   slurm: [--partition=gpu, --gres=gpu:1, --time=48:00:00]   # extra #SBATCH lines
//
// Every key is checked: an unknown one, a wrong type, an unknown stage or protocol,
// or a variant override the config rejects is a UsageError naming the file and key.
#pragma once
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace ms::experiment {

// The stages a variant can train, in dependency order (each needs the tokenizer).
inline const std::vector<std::string> kModelStages = {"tokenizer", "mask", "residual", "length"};
inline const std::vector<std::string> kProtocols = {"t2m", "composition", "reconstruction"};

struct Variant {
  std::string name;
  std::vector<std::string> overrides;  // "key=value"
  std::vector<std::string> train;      // stages it trains; the first variant trains all
};

struct SyntheticData {
  int64_t clips = 0, sequences = 0;  // clips 0: no synthetic data, data.root as configured
};

// A trade-off figure: each variant's `y` metric against its `x` metric (protocol.metric).
struct TradeOff {
  std::string x_protocol, x_metric, y_protocol, y_metric;
};

struct Sweep {
  std::filesystem::path file;     // the sweep file
  std::string name;               // its stem
  std::filesystem::path config;   // base config ("" = embedded tiny)
  std::filesystem::path run_root;
  std::vector<int64_t> seeds;
  std::vector<std::string> overrides;
  SyntheticData data;
  std::vector<std::string> protocols;
  std::string split = "test";
  std::vector<Variant> variants;
  std::map<std::string, std::vector<std::string>> report_columns;  // protocol -> metrics
  std::string paper_source;  // the document the paper rows are read from
  struct PaperRow {
    std::string from;                       // its table and row in paper_source
    std::map<std::string, double> metrics;  // metric -> value
  };
  std::map<std::string, std::map<std::string, PaperRow>> paper_rows;  // protocol -> variant -> row
  std::vector<TradeOff> tradeoffs;
  std::vector<std::string> slurm_options;
};

Sweep load_sweep(const std::filesystem::path& file);

// Where things of a sweep live.
std::filesystem::path variant_run_dir(const Sweep& sweep, const Variant& variant, int64_t seed);
std::filesystem::path evaluator_run_dir(const Sweep& sweep);  // one evaluator scores every variant

// Whether the sweep trains its evaluator (once, on the first variant and seed): unless
// its `set` names one (eval.evaluator, e.g. the official one imported for HumanML3D).
bool trains_evaluator(const Sweep& sweep);

// The config overrides of one variant and seed: the sweep's, the variant's, then the
// run directory (default: the variant's), the seed, the sweep's data and its evaluator.
std::vector<std::string> variant_overrides(const Sweep& sweep, const Variant& variant, int64_t seed,
                                           const std::filesystem::path& run_dir = {});

}  // namespace ms::experiment
