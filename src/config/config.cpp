#include "src/config/config.h"

#include <algorithm>
#include <set>
#include <sstream>

#include "src/config/schema.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::config {
namespace fs = std::filesystem;
namespace {

// The key, help and range of every option; defaults are the fields' initial values.
void declare_stage(Schema& s, const std::string& name, train::TrainerOptions& stage) {
  const std::string p = "train." + name + ".";
  s.add<int64_t>(p + "steps", &stage.steps, "Optimisation steps of the " + name + " stage.", {{1}, {}});
  s.add<int64_t>(p + "batch_size", &stage.batch_size, "Samples per step (summed over all ranks).", {{1}, {}});
  s.add<int64_t>(p + "accumulation", &stage.accumulation,
                 "Micro-batches per rank and step (gradient accumulation); ranks x accumulation must divide batch_size.",
                 {{1}, {}});
  s.add<double>(p + "lr", &stage.lr, "Peak learning rate (AdamW).", {{0.0}, {1.0}});
  s.add<int64_t>(p + "checkpoint_every", &stage.checkpoint_every, "Steps between checkpoints; the last step always saves.",
                 {{1}, {}});
  s.add<int64_t>(p + "warmup_steps", &stage.warmup_steps, "Linear learning-rate warm-up steps.", {{0}, {}});
  s.add<std::vector<int64_t>>(p + "lr_milestones", &stage.lr_milestones,
                              "Steps after which the learning rate is multiplied by lr_gamma (increasing).");
  s.add<double>(p + "lr_gamma", &stage.lr_gamma, "Step-decay factor at each milestone.", {{0.0}, {1.0}});
  s.add<double>(p + "weight_decay", &stage.weight_decay, "AdamW decoupled weight decay.", {{0.0}, {1.0}});
  s.add<double>(p + "grad_clip", &stage.grad_clip, "Max global gradient L2 norm (0 = off).", {{0.0}, {}});
  s.add<int64_t>(p + "keep_checkpoints", &stage.keep_checkpoints,
                 "Newest step checkpoints kept (best.pt is kept besides).", {{1}, {}});
  s.add<int64_t>(p + "validate_every", &stage.validate_every, "Steps between validations (0 = never).", {{0}, {}});
  s.add<int64_t>(p + "log_every", &stage.log_every, "Steps between metrics-log lines.", {{1}, {}});
}

void declare_transformer(Schema& s, const std::string& name, model::TransformerOptions& t, double& condition_drop) {
  const std::string p = name + ".";
  s.add<int64_t>(p + "width", &t.width(), "Model width d of the " + name + " transformer.", {{8}, {}});
  s.add<int64_t>(p + "layers", &t.layers(), "Transformer blocks.", {{1}, {}});
  s.add<int64_t>(p + "heads", &t.heads(), "Attention heads (must divide the width).", {{1}, {}});
  s.add<int64_t>(p + "ffn_width", &t.ffn_width(), "Hidden width of each block's feed-forward layer.", {{1}, {}});
  s.add<double>(p + "dropout", &t.dropout(), "Dropout in attention, feed-forward and embeddings.", {{0.0}, {1.0}});
  s.add_choice(p + "condition", &t.condition(), model::kConditionModes,
               "Text injection: cross_attention, in_context (pooled text as a token) or adaln_zero.");
  s.add<int64_t>(p + "compression", &t.compression(),
                 "Token compression R: tokens merged per position (the paper: 1, 2 or 4).", {{1}, {8}});
  s.add<double>(p + "condition_drop", &condition_drop,
                "Probability of training without the text (classifier-free guidance).", {{0.0}, {1.0}});
}

void declare(Config& c, Schema& s) {
  s.add<std::string>("run_dir", &c.run_dir, "Directory of this run: resolved config, logs, checkpoints, evaluations.");
  s.add<std::string>("device", &c.device, "Compute device: auto (CUDA when available), cpu, cuda or cuda:N.",
                     {{}, {}, {}, "auto|cpu|cuda(:[0-9]+)?", "auto, cpu, cuda or cuda:N"});
  s.add_choice("precision", &c.precision, model::kPrecisions,
               "Forward passes of training and inference: float32, or bfloat16 autocast (float32 weights, optimiser "
               "state, losses, softmax, layer norms and codebook distances); float32 where the device has no fast "
               "bfloat16.");
  s.add_choice("kernels", &c.kernels, kernels::kKernelChoices,
               "The hand-written CPU kernels: auto (where the build and the CPU support them), reference (LibTorch's "
               "operators only) or cpu (as auto; an error on a CPU without AVX-512 BF16): docs/performance.md, "
               "\"CPU kernels\".");
  s.add<int64_t>("threads", &c.threads,
                 "Intra-op CPU threads (and OpenBLAS's). More pay for paper-size models, hardly for the tiny ones: "
                 "docs/performance.md, \"Threads\".",
                 {{1}, {1024}});
  s.add<int64_t>("seed", &c.seed, "Seed of every random number generator of the run.", {{0}, {}});

  s.add<std::string>("data.root", &c.data.root,
                     "A HumanML3D-layout folder or a file packed by `motionstream data pack` (.h5).");
  s.add<std::string>("data.sequences", &c.data.sequences,
                     "Composition sequences: a folder holding <split>.json (BABEL v1.0 format) and "
                     "features/<sid>.npy; empty for none.");
  s.add<int>("data.min_frames", &c.data.min_frames, "Shortest motion (frames) used.", {{1}, {}});
  s.add<int>("data.max_frames", &c.data.max_frames, "Longest motion (frames) used.", {{1}, {}});
  s.add<double>("data.fps", &c.data.fps, "Frame rate of the features (HumanML3D 20, BABEL 30).", {{1.0}, {1000.0}});
  s.add_choice("data.on_bad_clip", &c.data.on_bad_clip, data::kBadClipPolicies,
               "A clip that cannot be read: fail (stop, naming it) or skip (count and go on).");
  s.add<double>("data.feat_bias", &c.data.feat_bias,
                "Std divisor for the root (0..3) and foot-contact dims before normalising (1 = none).",
                {{1e-6}, {1e6}});

  model::MotionConvOptions& conv = c.tokenizer.conv();
  model::ResidualVQOptions& vq = c.tokenizer.quantizer();
  s.add<int64_t>("tokenizer.width", &conv.width(), "Channels of the causal conv encoder/decoder.", {{1}, {}});
  s.add<int64_t>("tokenizer.down_t", &conv.down_t(),
                 "Downsampling blocks (each by `stride`): stride^down_t frames per token.", {{1}, {6}});
  s.add<int64_t>("tokenizer.stride", &conv.stride(), "Temporal stride of each downsampling block.", {{2}, {4}});
  s.add<int64_t>("tokenizer.depth", &conv.depth(), "Residual blocks per ResNet1D.", {{1}, {}});
  s.add<int64_t>("tokenizer.dilation_growth", &conv.dilation_growth(),
                 "Dilation ratio between residual blocks (3: dilations 9, 3, 1).", {{1}, {}});
  s.add<double>("tokenizer.dropout", &conv.dropout(), "Dropout in each residual block (MoMask: 0.2).", {{0.0}, {1.0}});
  s.add<int64_t>("tokenizer.code_dim", &conv.code_dim(), "Dimension of each code (latent projected down).", {{1}, {}});
  s.add<int64_t>("tokenizer.num_quantizers", &vq.num_quantizers(), "Residual VQ layers.", {{1}, {}});
  s.add<int64_t>("tokenizer.codebook_size", &vq.codebook_size(), "Codes per layer.", {{2}, {}});
  s.add_choice("tokenizer.codebook_mode", &vq.codebook_mode(), model::kCodebookModes,
               "Codebook update: ema (EMA + dead-code reset) or loss (the paper's L_emb term).");
  s.add<double>("tokenizer.ema_decay", &vq.ema_decay(), "EMA decay of the codebooks.", {{0.0}, {1.0}});
  s.add<double>("tokenizer.commitment_weight", &vq.commitment_weight(), "Weight of the commitment loss.", {{0.0}, {}});
  s.add<double>("tokenizer.quantizer_dropout_prob", &vq.quantizer_dropout_prob(),
                "Probability per batch of keeping only the first k+1 RVQ layers.", {{0.0}, {1.0}});
  s.add<double>("tokenizer.code_mask_fraction", &vq.code_mask_fraction(),
                "Code masking: fraction of token positions per layer replaced by random codes in training "
                "(0 = off; the paper gives no value).",
                {{0.0}, {1.0}});
  s.add<std::string>("tokenizer.checkpoint", &c.tokenizer.checkpoint,
                     "Tokenizer weights the later stages use; empty = RUN_DIR/tokenizer/checkpoints/best.pt.",
                     {{}, {}, {}, "", "", true});

  declare_transformer(s, "mask", c.mask.backbone(), c.mask.condition_drop());
  declare_transformer(s, "residual", c.residual.backbone(), c.residual.condition_drop());
  s.add<int64_t>("length.hidden", &c.length.hidden(), "Width of the length estimator's first layer (then /2, /4).", {{4}, {}});

  model::GenerationOptions& g = c.generate;
  s.add<int64_t>("generate.iterations", &g.iterations, "Mask-transformer decoding iterations M.", {{1}, {}});
  s.add<double>("generate.mask_guidance", &g.mask_guidance,
                "Classifier-free guidance scale of the mask transformer (1 = conditional only).", {{0.0}, {}});
  s.add<double>("generate.residual_guidance", &g.residual_guidance,
                "Classifier-free guidance scale of the residual transformer.", {{0.0}, {}});
  s.add<double>("generate.temperature", &g.sampling.temperature, "Sampling temperature.", {{0.0}, {}});
  s.add<double>("generate.top_k_fraction", &g.sampling.top_k_fraction,
                "Keep this fraction of the highest logits before sampling (0 = all).", {{0.0}, {1.0}});
  s.add<bool>("generate.gumbel", &g.sampling.gumbel, "Gumbel-max sampling (false: multinomial).");
  s.add<int64_t>("generate.memory_tokens", &g.memory_tokens,
                 "Memory tokens (the end of the motion so far) a new segment continues from; the "
                 "transformers are trained with up to this many. A multiple of mask/residual.compression.",
                 {{0}, {}});

  eval::EvaluatorOptions& net = c.evaluator.network;
  s.add<std::string>("evaluator.glove", &c.evaluator.glove,
                     "GloVe subset folder (our_vab_data.npy, our_vab_words.pkl, our_vab_idx.pkl); empty = a word "
                     "embedding learned over the training captions.", {{}, {}, {}, "", "", true});
  s.add<double>("evaluator.feat_bias", &c.evaluator.feat_bias,
                "The evaluator's own normalisation: root and foot-contact std divided by this (T2M: 25).",
                {{1e-6}, {1e6}});
  s.add<int64_t>("evaluator.movement_width", &net.movement_width(), "Movement encoder width (T2M: 512).", {{4}, {}});
  s.add<int64_t>("evaluator.text_hidden", &net.text_hidden(), "Text bi-GRU hidden size (T2M: 512).", {{4}, {}});
  s.add<int64_t>("evaluator.motion_hidden", &net.motion_hidden(), "Motion bi-GRU hidden size (T2M: 1024).", {{4}, {}});
  s.add<int64_t>("evaluator.embedding_dim", &net.embedding_dim(), "Embedding size (T2M: 512).", {{2}, {}});

  eval::ProtocolOptions& e = c.eval;
  s.add<std::string>("eval.evaluator", &e.evaluator,
                     "Evaluator run directory or checkpoint scoring this run (empty = RUN_DIR/evaluator), so one "
                     "evaluator can score every variant of a sweep.");
  s.add<int64_t>("eval.repeats", &e.repeats, "Repetitions of a protocol (mean and 95% interval).", {{1}, {}});
  s.add<int64_t>("eval.batch_size", &e.batch_size, "R-precision batch (rows per distance matrix).", {{2}, {}});
  s.add<int64_t>("eval.diversity_pairs", &e.diversity_pairs, "Random pairs for Diversity.", {{1}, {}});
  s.add<int64_t>("eval.mm_samples", &e.mm_samples, "Captions used for MultiModality (0 = skip it).", {{0}, {}});
  s.add<int64_t>("eval.mm_repeats", &e.mm_repeats, "Motions generated per MultiModality caption.", {{2}, {}});
  s.add<int64_t>("eval.mm_pairs", &e.mm_pairs, "Pairs per caption for MultiModality.", {{1}, {}});
  s.add<int64_t>("eval.composition_repeats", &e.composition_repeats, "Repetitions of the composition protocol.",
                 {{1}, {}});
  s.add<int64_t>("eval.transition_window", &e.transition_window,
                 "Frames of each transition window, centred on a boundary (HumanML3D 60 at 20 fps, BABEL 30).",
                 {{4}, {}});
  s.add_choice("eval.composition_data", &e.composition_data, eval::kCompositionData,
               "Composition segments and real references: humanml3d (data.root's split: clips and sub-clips) or "
               "babel (data.sequences/<split>.json, frame labels without 'transition').");
  s.add<std::string>("eval.compositions", &e.compositions,
                     "FlowMDM evaluation file (JSON list of {id, text[], lengths[], scenario}) to generate; empty = "
                     "draw eval.composition_count compositions from the data with the run's seed.",
                     {{}, {}, {}, "", "", true});
  s.add<std::string>("eval.scenario", &e.scenario, "Only the evaluation file's entries of this scenario (empty = all).");
  s.add<int64_t>("eval.composition_count", &e.composition_count, "Compositions drawn when no file is given.", {{1}, {}});
  s.add<int64_t>("eval.composition_segments", &e.composition_segments, "Segments per drawn composition.", {{2}, {}});
  s.add<int64_t>("eval.reference_min_frames", &e.reference_min_frames,
                 "Shortest real subsequence and drawn segment (FlowMDM: HumanML3D 70, BABEL 30).", {{4}, {}});
  s.add<int64_t>("eval.reference_max_frames", &e.reference_max_frames,
                 "Longest real subsequence and drawn segment (FlowMDM: HumanML3D 199, BABEL 200).", {{4}, {}});
  s.add<double>("eval.gt_jerk", &e.gt_jerk,
                "AUJ's reference jerk; 0 = the mean jerk of the real transition windows (FlowMDM's constants: "
                "0.033031363 HumanML3D, 0.016383045 BABEL).",
                {{0.0}, {}});

  text::TextEncoderOptions& t = c.text;
  s.add<std::string>("text.encoder", &t.encoder,
                     "Text encoder: clip (frozen ViT-B/32 text tower) or small (the same architecture, smaller).",
                     {{}, {}, {"clip", "small"}});
  s.add<std::string>("text.clip_weights", &t.clip_weights,
                     "OpenAI's ViT-B-32.pt (TorchScript archive); required by text.encoder=clip.");
  s.add<std::string>("text.merges", &t.merges,
                     "CLIP's bpe_simple_vocab_16e6.txt.gz; required by clip; small: empty = a word vocabulary "
                     "built from the training captions.");
  s.add<int64_t>("text.context_length", &t.context_length, "Text tokens, start and end included.", {{3}, {}});
  s.add<int64_t>("text.width", &t.width, "Small encoder: width of its transformer.", {{8}, {}});
  s.add<int64_t>("text.layers", &t.layers, "Small encoder: transformer layers.", {{1}, {}});
  s.add<int64_t>("text.heads", &t.heads, "Small encoder: attention heads (must divide text.width).", {{1}, {}});
  s.add<int64_t>("text.embed_dim", &t.embed_dim, "Small encoder: size of the pooled text feature.", {{1}, {}});
  s.add<bool>("text.trainable", &t.trainable,
              "Small encoder: train it jointly with each transformer (CLIP is always frozen).");
  s.add<bool>("text.cache", &t.cache, "Frozen encoder: compute every caption's features once into RUN_DIR/text/features.h5.");

  train::TokenizerTrainingOptions& tt = c.train.tokenizer;
  declare_stage(s, "tokenizer", tt);
  s.add<int64_t>("train.tokenizer.window", &tt.window, "Frames per training window (a multiple of the frames per token).",
                 {{8}, {}});
  s.add<bool>("train.tokenizer.double_round", &tt.double_round,
              "Double-round training: the window's tail is encoded afresh while the decoder continues.");
  s.add<double>("train.tokenizer.position_loss_weight", &tt.position_loss_weight,
                "Extra SmoothL1 weight on the root-relative joint positions (dims 4..66).", {{0.0}, {}});
  for (auto [name, stage] : {std::pair{"mask", &c.train.mask}, std::pair{"residual", &c.train.residual}}) {
    declare_stage(s, name, *stage);
    s.add<double>(std::string("train.") + name + ".memory_prob", &stage->memory_prob,
                  "Share of samples with memory tokens in front (context from earlier in the motion or the "
                  "previous segment of a composition sequence).", {{0.0}, {1.0}});
  }
  declare_stage(s, "length", c.train.length);
  declare_stage(s, "evaluator", c.train.evaluator);
  s.add<int64_t>("distributed.timeout", &c.distributed.timeout,
                 "Seconds a rank waits in a collective for the others (rank 0 writing a checkpoint included) "
                 "before the run stops with an error naming the ranks behind.", {{1}, {}});
  s.add<std::string>("distributed.backend", &c.distributed.backend,
                     "c10d's process group: nccl reduces on the GPUs (CUDA devices, a LibTorch built with NCCL), gloo "
                     "on the CPU (any device), auto nccl where it can.",
                     {{}, {}, {}, "auto|gloo|nccl", "auto, gloo or nccl"});
  s.add<bool>("log.tensorboard", &c.log.tensorboard,
              "Also write TensorBoard event files (RUN_DIR/<stage>/tensorboard) beside metrics.jsonl.");
}

// What one key's range cannot say: relations between keys. Messages name the keys.
void check_relations(const Config& c, const std::string& source) {
  const auto fail = [&](const std::string& message) { throw UsageError(source + ": " + message); };
  if (c.data.min_frames > c.data.max_frames)
    fail("data.min_frames (" + std::to_string(c.data.min_frames) + ") is larger than data.max_frames (" +
         std::to_string(c.data.max_frames) + ")");
  const int64_t per_token = c.tokenizer.frames_per_token();
  if (c.train.tokenizer.window % per_token != 0 || c.train.tokenizer.window < 2 * per_token)
    fail("train.tokenizer.window (" + std::to_string(c.train.tokenizer.window) +
         ") must be a multiple of the tokenizer's frames per token (tokenizer.stride^down_t = " +
         std::to_string(per_token) + ") and hold at least 2 tokens");
  if (c.data.max_frames < 2 * per_token)
    fail("data.max_frames (" + std::to_string(c.data.max_frames) + ") holds fewer than 2 tokens of " +
         std::to_string(per_token) + " frames");
  for (const auto& [name, t] : {std::pair{"mask", c.mask.backbone()}, std::pair{"residual", c.residual.backbone()}}) {
    const std::string key(name);
    if (t.width() % t.heads() != 0)
      fail(key + ".heads (" + std::to_string(t.heads()) + ") does not divide " + key + ".width (" +
           std::to_string(t.width()) + ")");
    if (c.generate.memory_tokens % t.compression() != 0)
      fail("generate.memory_tokens (" + std::to_string(c.generate.memory_tokens) + ") is not a multiple of " + key +
           ".compression (" + std::to_string(t.compression()) + ")");
  }
  if (c.eval.reference_min_frames > c.eval.reference_max_frames)
    fail("eval.reference_min_frames (" + std::to_string(c.eval.reference_min_frames) +
         ") exceeds eval.reference_max_frames (" + std::to_string(c.eval.reference_max_frames) + ")");
  if (c.text.width % c.text.heads != 0)
    fail("text.heads (" + std::to_string(c.text.heads) + ") does not divide text.width (" +
         std::to_string(c.text.width) + ")");
  for (const auto& [name, stage] :
       std::vector<std::pair<std::string, const train::TrainerOptions*>>{{"tokenizer", &c.train.tokenizer},
                                                                         {"mask", &c.train.mask},
                                                                         {"residual", &c.train.residual},
                                                                         {"length", &c.train.length},
                                                                         {"evaluator", &c.train.evaluator}}) {
    const std::vector<int64_t>& m = stage->lr_milestones;
    for (size_t i = 0; i < m.size(); ++i)
      if (m[i] < 1 || (i > 0 && m[i] <= m[i - 1]))
        fail("train." + name + ".lr_milestones must be positive and strictly increasing");
  }
}

YAML::Node parse_yaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw UsageError(source + ":" + std::to_string(e.mark.line + 1) + ": invalid YAML: " + e.msg);
  }
}

// Applies `file` after its base chain. `seen` guards against base cycles.
void apply_file(Schema& schema, const fs::path& file, std::set<fs::path>& seen) {
  if (!fs::exists(file)) throw UsageError(file.string() + ": config file not found");
  const fs::path canonical = fs::canonical(file);
  if (!seen.insert(canonical).second) throw UsageError(file.string() + ": base files form a cycle");
  YAML::Node root = parse_yaml(read_file(file), file.string());
  if (root.IsMap() && root["base"]) {
    const YAML::Node base = root["base"];
    if (!base.IsScalar()) throw UsageError(where(file.string(), base) + ": 'base' expects a file name");
    const fs::path base_path = file.parent_path() / base.Scalar();
    if (!fs::exists(base_path))
      throw UsageError(where(file.string(), base) + ": base file '" + base_path.string() + "' not found");
    apply_file(schema, base_path, seen);
    root.remove("base");
  }
  schema.apply_yaml(root, file.string());
}

}  // namespace

Resolved load(const fs::path& file, const std::vector<std::string>& overrides) {
  Resolved r;
  Schema schema;
  declare(r.config, schema);
  if (file.empty()) {
    r.source = "configs/tiny.yaml (embedded)";
    schema.apply_yaml(parse_yaml(embedded_tiny_yaml(), r.source), r.source);
  } else {
    r.source = file.string();
    std::set<fs::path> seen;
    apply_file(schema, file, seen);
  }
  for (const auto& assignment : overrides) schema.apply_override(assignment);
  schema.validate_final();
  check_relations(r.config, r.source);
  // The official loader keeps sources a little longer than the model window.
  r.config.data.max_source_frames = std::max(r.config.data.max_source_frames, r.config.data.max_frames);
  r.yaml = "# motionstream resolved config (from " + r.source + ")\n" + schema.to_yaml();
  return r;
}

Config defaults() { return Config(); }

std::string describe_keys() {
  Config c;
  Schema schema;
  declare(c, schema);
  return schema.describe();
}

std::string get_value(const Resolved& resolved, const std::string& key) {
  YAML::Node node = YAML::Load(resolved.yaml);
  std::stringstream path(key);
  for (std::string part; std::getline(path, part, '.');) {
    if (!node.IsMap() || !node[part]) throw UsageError("unknown key '" + key + "' (motionstream config --keys)");
    node.reset(node[part]);
  }
  YAML::Emitter out;
  out << node;
  return out.c_str();
}

void write_resolved(const Resolved& resolved, const fs::path& run_dir) {
  write_file_atomic(run_dir / "config.yaml", [&](std::ostream& out) { out << resolved.yaml; });
}

}  // namespace ms::config
