// `motionstream text tokenize`: CLIP BPE token ids of text lines (src/text/clip_tokenizer.h).
// `motionstream text encode`: the configured text encoder's features of caption lines.
#include <fstream>
#include <iostream>
#include <optional>
#include <string>

#include "src/cli/command_context.h"
#include "src/pipeline/text_to_motion.h"
#include "src/runtime/model_factory.h"
#include "src/text/clip_tokenizer.h"
#include "src/text/text_encoder.h"
#include "src/util/error.h"
#include "src/util/text_lines.h"
#include "src/util/npy.h"

namespace {

int text_tokenize(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "CLIP token ids of each input line: <|startoftext|> ids <|endoftext|>, truncated to 77 "
                           "like clip.tokenize(truncate=True), unpadded, space-separated, one line per line");
  options.add_options()("merges", "CLIP merges file (bpe_simple_vocab_16e6.txt.gz)", cxxopts::value<std::string>())(
      "file", "text file to read (default: stdin)", cxxopts::value<std::string>());
  auto args = ms::cli::parse_or_throw(options, argc, argv);
  const std::string merges = ms::cli::required(args, "merges");

  std::ifstream file;
  std::istream* in = &std::cin;
  std::string source = "stdin";
  if (args.count("file")) {
    source = args["file"].as<std::string>();
    file.open(source, std::ios::binary);
    if (!file) throw ms::DataError(source + ": cannot open the text file");
    in = &file;
  }
  const auto tokenizer = ms::text::ClipTokenizer::load(merges);
  std::string line, out;
  while (std::getline(*in, line)) {
    out.clear();
    for (int64_t id : tokenizer.tokenize(line)) out += (out.empty() ? "" : " ") + std::to_string(id);
    std::cout << out << '\n';
  }
  if (in->bad()) throw ms::DataError(source + ": read error");
  return 0;
}

int text_encode(int argc, char** argv) {
  cxxopts::Options options(argv[0],
                           "The configured text encoder's features of each caption line: the pooled features (N, d) "
                           "and, with --tokens-out, the token states (N, L, width), zero after each caption's end. "
                           "A trainable encoder is the one trained with the run's mask stage.");
  ms::cli::add_config_options(options);
  options.add_options()("file", "Captions, one per line", cxxopts::value<std::string>())(
      "out", "Pooled features (.npy, float32)", cxxopts::value<std::string>())(
      "tokens-out", "Token states (.npy, float32)", cxxopts::value<std::string>());
  auto args = ms::cli::parse_or_throw(options, argc, argv);
  const std::vector<std::string> captions = ms::read_nonblank_lines(ms::cli::required(args, "file"));
  const std::string out = ms::cli::required(args, "out");
  const ms::cli::CommandContext context(args);
  const ms::train::RunConfig& c = context.config();

  std::unique_ptr<ms::pipeline::TextToMotion> trained;
  std::shared_ptr<ms::text::TextEncoder> frozen;
  if (c.text.trainable) {
    trained = std::make_unique<ms::pipeline::TextToMotion>(ms::train::text_to_motion_options(c), context.device());
  } else {
    // A frozen small encoder is the run's own: never make (and write) a new random one here.
    const std::filesystem::path artifacts = std::filesystem::path(c.run_dir) / "text";
    if (c.text.encoder == "small" && !std::filesystem::exists(artifacts / "frozen_encoder.pt"))
      throw ms::UsageError((artifacts / "frozen_encoder.pt").string() +
                           ": no frozen text encoder in this run (train one of its stages first)");
    frozen = ms::runtime::create_text_encoder(ms::train::run_models(c), {}, context.device());
  }
  ms::text::TextEncoder& encoder = trained ? trained->mask_text() : *frozen;

  torch::InferenceMode inference;
  // A trained run's encoder runs as generation runs it, in the run's precision.
  std::optional<ms::model::PrecisionScope> precision;
  if (trained) precision.emplace(c.precision, context.device());
  constexpr size_t kBatch = 64;
  std::vector<torch::Tensor> pooled, tokens;
  int64_t longest = 0;
  for (size_t first = 0; first < captions.size(); first += kBatch) {
    const std::vector<std::string> batch(captions.begin() + first,
                                         captions.begin() + std::min(captions.size(), first + kBatch));
    const ms::text::TextFeatures f = encoder.encode(batch);
    pooled.push_back(f.pooled.to(torch::kCPU, torch::kFloat32));
    tokens.push_back(f.tokens.to(torch::kCPU, torch::kFloat32));
    longest = std::max<int64_t>(longest, f.tokens.size(1));
  }
  const torch::Tensor all = torch::cat(pooled).contiguous();
  ms::write_npy<float>(out, {all.size(0), all.size(1)}, all.data_ptr<float>());
  if (args.count("tokens-out")) {
    for (auto& t : tokens) t = torch::constant_pad_nd(t, {0, 0, 0, longest - t.size(1)});
    const torch::Tensor states = torch::cat(tokens).contiguous();
    ms::write_npy<float>(args["tokens-out"].as<std::string>(), {states.size(0), states.size(1), states.size(2)},
                         states.data_ptr<float>());
  }
  std::cout << "wrote " << out << " (" << all.size(0) << " x " << all.size(1) << ")\n";
  return 0;
}

ms::cli::CommandRegistration encode_registration("text encode", "The text encoder's features of caption lines",
                                                 text_encode);
ms::cli::CommandRegistration tokenize_registration("text tokenize", "CLIP BPE token ids of text lines",
                                                   text_tokenize);

}  // namespace
