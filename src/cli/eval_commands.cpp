// motionstream eval t2m: the text-to-motion protocol on a trained run.
#include <iostream>
#include <iterator>
#include <optional>
#include <sstream>

#include "eval/composition_protocol.h"
#include "eval/evaluator.h"
#include "eval/t2m_protocol.h"
#include "src/cli/command_context.h"
#include "src/data/feature_file.h"
#include "src/data/packed.h"
#include "src/util/error.h"
#include "src/util/text_lines.h"
#include "src/util/npy.h"

namespace ms::cli {
namespace {

int run_eval_t2m(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Text-to-motion protocol: generate for every test item, score with the evaluator "
                           "(eval.*), write RUN_DIR/eval/t2m.json and t2m.md.");
  add_config_options(options);
  options.add_options()("split", "Split to evaluate", cxxopts::value<std::string>()->default_value("test"));
  auto args = parse_or_throw(options, argc, argv);
  const CommandContext context(args);
  const train::RunConfig& c = context.config();
  const c10::Device& device = context.device();
  eval::TextMotionEvaluator evaluator = eval::TextMotionEvaluator::load(train::evaluator_location(c), c.data.max_frames, device);
  pipeline::TextToMotion generator(train::text_to_motion_options(c), device);
  const data::MotionDataset dataset = data::load_dataset(c.data.root, c.data);
  const auto items = data::training_items(dataset, args["split"].as<std::string>(), c.data);
  const eval::ProtocolReport report = eval::evaluate_text_to_motion(train::evaluation_options(c), generator, evaluator, dataset, items);
  const auto dir = std::filesystem::path(c.run_dir) / "eval";
  std::cout << eval::write_report(report, dir, "t2m") << "written to " << (dir / "t2m.json").string() << "\n";
  return 0;
}

int run_eval_composition(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Composition protocol (FlowMDM's): each composition (eval.compositions, or drawn from the "
                           "split with the seed) generated as one stream; subsequence and transition metrics "
                           "(eval.*), written to RUN_DIR/eval/composition.json and .md.");
  add_config_options(options);
  options.add_options()("split", "Sequence split to evaluate", cxxopts::value<std::string>()->default_value("test"));
  auto args = parse_or_throw(options, argc, argv);
  const CommandContext context(args);
  const train::RunConfig& c = context.config();
  const c10::Device& device = context.device();
  eval::TextMotionEvaluator evaluator = eval::TextMotionEvaluator::load(train::evaluator_location(c), c.data.max_frames, device);
  pipeline::TextToMotion generator(train::text_to_motion_options(c), device);
  const data::MotionDataset dataset = data::load_dataset(c.data.root, c.data);
  const eval::ProtocolReport report =
      eval::evaluate_composition(train::evaluation_options(c), generator, evaluator, dataset, args["split"].as<std::string>());
  const auto dir = std::filesystem::path(c.run_dir) / "eval";
  std::cout << eval::write_report(report, dir, "composition") << "written to " << (dir / "composition.json").string()
            << "\n";
  return 0;
}

int run_eval_compositions(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Write the compositions the composition protocol draws for this data, split and seed "
                           "(eval.composition_*) as a FlowMDM evaluation file, so other methods run the same ones.");
  add_config_options(options);
  options.add_options()("split", "Split to draw from", cxxopts::value<std::string>()->default_value("test"))(
      "out", "evaluation file to write (.json)", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  const CommandContext context(args);
  const train::RunConfig& c = context.config();
  const data::MotionDataset dataset = data::load_dataset(c.data.root, c.data);
  std::mt19937_64 rng(static_cast<uint64_t>(c.seed));  // the draw evaluate_composition makes
  const eval::CompositionReferences refs =
      eval::composition_references(train::evaluation_options(c), dataset, args["split"].as<std::string>(), rng);
  const auto compositions = eval::draw_compositions(refs, c.eval.composition_count, c.eval.composition_segments, rng);
  eval::write_compositions(compositions, required(args, "out"));
  std::cout << compositions.size() << " compositions of " << c.eval.composition_segments << " segments written to "
            << required(args, "out") << "\n";
  return 0;
}

const CommandRegistration compositions_registration("eval compositions",
                                                    "Write the drawn compositions as a FlowMDM evaluation file",
                                                    run_eval_compositions);

const CommandRegistration composition_registration("eval composition",
                                                   "Composition protocol: subsequence and transition metrics",
                                                   run_eval_composition);

int run_evaluator_import(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "Make an evaluator run directory from the official T2M assets; score runs with it "
                           "through --set eval.evaluator=OUT.");
  options.add_options()("finest", "text_mot_match/model/finest.tar", cxxopts::value<std::string>())(
      "glove", "folder with our_vab_data.npy, our_vab_words.pkl, our_vab_idx.pkl", cxxopts::value<std::string>())(
      "mean", "the evaluator's mean.npy (e.g. MDM's t2m_mean.npy)", cxxopts::value<std::string>())(
      "std", "the evaluator's std.npy (e.g. MDM's t2m_std.npy)", cxxopts::value<std::string>())(
      "out", "evaluator run directory to write", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  eval::TextMotionEvaluator::import_official(required(args, "finest"), required(args, "glove"), required(args, "mean"),
                                             required(args, "std"), required(args, "out"));
  std::cout << "evaluator written to " << required(args, "out") << "\n";
  return 0;
}

int run_evaluator_embed(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "The evaluator's co-embeddings (N, d): texts as HumanML3D word/POS tokens, one caption a "
                           "line, or motions as a list of raw (un-normalised) (T, 263) feature files, one path a line, "
                           "each embedded as T2M does (its own mean/std, cut to a multiple of 4, padded to 196).");
  add_config_options(options);
  options.add_options()("evaluator", "Evaluator run directory (or a checkpoint in one)", cxxopts::value<std::string>())(
      "texts", "Token lines: 'a/DET man/NOUN walk/VERB'", cxxopts::value<std::string>())(
      "motions", "Feature file paths, one a line", cxxopts::value<std::string>())(
      "out", "Embeddings (.npy, float32)", cxxopts::value<std::string>());
  auto args = parse_or_throw(options, argc, argv);
  if (args.count("texts") == args.count("motions")) throw UsageError("give exactly one of --texts and --motions");
  const std::string out = required(args, "out");
  const std::string list = args.count("texts") ? args["texts"].as<std::string>() : args["motions"].as<std::string>();
  const std::vector<std::string> lines = read_nonblank_lines(list);
  const CommandContext context(args, {"eval.evaluator=" + required(args, "evaluator")});
  eval::TextMotionEvaluator evaluator = eval::TextMotionEvaluator::load(train::evaluator_location(context.config()), context.config().data.max_frames, context.device());
  Eigen::MatrixXd embeddings;
  if (args.count("texts")) {
    std::vector<std::vector<std::string>> tokens;
    for (const auto& line : lines) {
      std::istringstream words(line);
      tokens.emplace_back(std::istream_iterator<std::string>(words), std::istream_iterator<std::string>());
    }
    embeddings = evaluator.embed_texts(tokens);
  } else {
    std::vector<motion::FeatureMatrix> motions;
    for (const auto& path : lines) {
      data::DataProblems problems;
      std::optional<motion::FeatureMatrix> features = data::read_feature_file(path, problems);
      if (!features) throw DataError(problems.front().to_string());
      motions.push_back(std::move(*features));
    }
    embeddings = evaluator.embed_motions(motions);
  }
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> rows = embeddings.cast<float>();
  write_npy<float>(out, {rows.rows(), rows.cols()}, rows.data());
  std::cout << "wrote " << out << " (" << rows.rows() << " x " << rows.cols() << ")\n";
  return 0;
}

const CommandRegistration embed_registration("evaluator embed", "The evaluator's embeddings of texts or motions",
                                             run_evaluator_embed);
const CommandRegistration import_registration("evaluator import", "Evaluator run directory from the official T2M weights",
                                              run_evaluator_import);
const CommandRegistration registration("eval t2m", "Text-to-motion protocol: FID, R-precision, MM-Dist, ... with CIs",
                                       run_eval_t2m);

}  // namespace
}  // namespace ms::cli
