// The shared training machinery on a toy stage: a small MLP with dropout regressing a
// fixed random dataset. Every run takes milliseconds per step on one thread.
#include "train/trainer.h"

#include <ATen/CPUGeneratorImpl.h>
#include <google/protobuf/io/coded_stream.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <csignal>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/compute_settings.h"
#include "tests/expect_error.h"
#include "tests/test_support.h"
#include "src/runtime/checkpoint.h"
#include "train/lr_schedule.h"
#include "train/sampler.h"
#include "train/tensorboard.h"
#include "tests/humanml3d_fixture.h"

namespace ms::train {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

constexpr int64_t kItems = 64;
constexpr int64_t kFeatures = 4;
constexpr int64_t kFramesPerItem = 10;  // pretend every item is a 10-frame clip

struct ToyNetImpl : torch::nn::Module {
  ToyNetImpl(int64_t hidden, bool extra_head)
      : fc1(register_module("fc1", torch::nn::Linear(kFeatures, hidden))),
        dropout(register_module("dropout", torch::nn::Dropout(0.2))),
        fc2(register_module("fc2", torch::nn::Linear(hidden, 1))) {
    if (extra_head) register_module("head2", torch::nn::Linear(hidden, 1));
  }
  torch::Tensor forward(const torch::Tensor& x) { return fc2(dropout(torch::relu(fc1(x)))).squeeze(1); }
  torch::nn::Linear fc1;
  torch::nn::Dropout dropout;
  torch::nn::Linear fc2;
};
TORCH_MODULE(ToyNet);

struct ToyConfig {
  int64_t hidden = 16;
  bool extra_head = false;
  int64_t nan_at_step = -1;      // loss becomes NaN at this step
  int64_t sigterm_at_step = -1;  // raise(SIGTERM) inside this step
  bool validates = false;
  std::map<int64_t, double> scripted_scores;  // step -> val score (else the real val MSE)
};

class ToyStage : public Stage {
 public:
  explicit ToyStage(ToyConfig config = {}) : config_(config), net_(config.hidden, config.extra_head) {
    // The data come from a private generator: they must not depend on the global seed.
    auto gen = at::make_generator<at::CPUGeneratorImpl>(1234);
    inputs_ = torch::randn({kItems, kFeatures}, gen);
    const auto weights = torch::randn({kFeatures}, gen);
    targets_ = torch::matmul(inputs_, weights) + 0.05 * torch::randn({kItems}, gen);
  }

  NamedModules modules() override { return {{"toy", net_.ptr()}}; }
  int64_t num_train_items() const override { return kItems; }

  StepResult train_step(const Batch& batch) override {
    ++steps_seen_;
    items_seen_.push_back(batch.items);
    if (batch.step == config_.sigterm_at_step) std::raise(SIGTERM);
    const auto index = torch::tensor(batch.items, torch::kLong);
    const auto prediction = net_->forward(inputs_.index_select(0, index));
    auto mse = torch::mse_loss(prediction, targets_.index_select(0, index));
    if (batch.step == config_.nan_at_step) mse = mse * std::numeric_limits<float>::quiet_NaN();
    const auto abs_error = (prediction - targets_.index_select(0, index)).abs().mean();
    return {mse, {{"mse", mse.detach()}}, {{"abs_err", abs_error.detach()}},
            static_cast<int64_t>(batch.items.size()) * kFramesPerItem};
  }

  std::optional<Validation> validate(int64_t step) override {
    if (!config_.validates) return std::nullopt;
    // A random subset: validation draws from the global RNG, which the trainer must
    // shield training from.
    const auto subset = torch::randint(kItems, {16}, torch::kLong);
    const double mse =
        torch::mse_loss(net_->forward(inputs_.index_select(0, subset)), targets_.index_select(0, subset)).item<double>();
    const auto scripted = config_.scripted_scores.find(step);
    return Validation{{{"val_mse", scripted == config_.scripted_scores.end() ? mse : scripted->second}}, "val_mse", false};
  }

  void save_extra_state(torch::serialize::OutputArchive& archive) const override {
    archive.write("steps_seen", c10::IValue(steps_seen_));
  }
  void load_extra_state(torch::serialize::InputArchive& archive) override {
    c10::IValue value;
    archive.read("steps_seen", value);
    steps_seen_ = value.toInt();
  }

  std::vector<torch::Tensor> parameters() const {
    std::vector<torch::Tensor> copies;
    for (const auto& p : net_->parameters()) copies.push_back(p.detach().clone());
    return copies;
  }
  int64_t steps_seen() const { return steps_seen_; }
  const std::vector<std::vector<int64_t>>& items_seen() const { return items_seen_; }

 private:
  ToyConfig config_;
  ToyNet net_;
  torch::Tensor inputs_, targets_;
  int64_t steps_seen_ = 0;
  std::vector<std::vector<int64_t>> items_seen_;
};

TrainerOptions toy_options(int64_t steps) {
  TrainerOptions o;
  o.steps = steps;
  o.batch_size = 16;
  o.lr = 1e-2;
  o.weight_decay = 1e-4;
  o.grad_clip = 1.0;
  o.log_every = 4;
  o.checkpoint_every = 4;
  o.keep_checkpoints = 3;
  o.seed = 7;
  o.warmup_steps = 0;
  o.validate_every = 0;
  return o;
}

// Builds a toy stage the way a stage command does: seed first, then construct.
std::unique_ptr<ToyStage> make_stage(ToyConfig config = {}, int64_t torch_seed = 1) {
  seed_everything(torch_seed);
  return std::make_unique<ToyStage>(config);
}

std::vector<json> read_lines(const fs::path& path) {
  std::vector<json> lines;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) lines.push_back(json::parse(line));
  return lines;
}

std::vector<json> lines_of_split(const fs::path& path, const std::string& split) {
  std::vector<json> selected;
  for (auto& line : read_lines(path))
    if (line["split"] == split) selected.push_back(line);
  return selected;
}

int64_t checkpoint_step(const fs::path& path) {
  auto archive = runtime::read_archive(path, c10::Device(c10::kCPU));
  c10::IValue step;
  archive.read("step", step);
  return step.toInt();
}

bool all_equal(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!torch::equal(a[i], b[i])) return false;
  return true;
}

// The parameters a run of the toy stage ends with when nothing interrupts it (in a fresh
// run directory named `name`): what a resumed run must reach exactly.
std::vector<torch::Tensor> uninterrupted_parameters(const TrainerOptions& options, const std::string& name) {
  test::ScratchDir straight(name);
  auto uninterrupted = make_stage();
  Trainer(*uninterrupted, options, straight.path()).train();
  return uninterrupted->parameters();
}

std::string data_error_of(const std::function<void()>& action) {
  try {
    action();
  } catch (const DataError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a DataError";
  return {};
}

// One thread (bit-exact resume) and no info chatter in the test log.
class QuietTraining : public ::testing::Test {
 protected:
  void SetUp() override {
    configure_threads(1);
    spdlog::set_level(spdlog::level::warn);
  }
  void TearDown() override { spdlog::set_level(spdlog::level::info); }
};
class TrainerTest : public QuietTraining {};
class CheckpointTest : public QuietTraining {};

// ---------------------------------------------------------------- sampler

std::vector<int64_t> sorted(std::vector<int64_t> v) {
  std::sort(v.begin(), v.end());
  return v;
}

std::vector<int64_t> iota_vector(int64_t n) {
  std::vector<int64_t> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[static_cast<size_t>(i)] = i;
  return v;
}

TEST(Sampler, EveryEpochIsAPermutationAndTheOrderFollowsTheSeed) {
  EpochSampler sampler(10, 42);
  std::vector<std::vector<int64_t>> epochs;
  for (int epoch = 0; epoch < 3; ++epoch) {
    auto first = sampler.next_batch(5), second = sampler.next_batch(5);
    first.insert(first.end(), second.begin(), second.end());
    EXPECT_EQ(sorted(first), iota_vector(10)) << "epoch " << epoch;
    EXPECT_EQ(first, sampler.permutation(epoch));
    epochs.push_back(first);
  }
  EXPECT_EQ(sampler.state().epoch, 2);
  EXPECT_EQ(sampler.state().position, 10);
  EXPECT_NE(epochs[0], epochs[1]);
  EXPECT_NE(epochs[1], epochs[2]);
  EXPECT_NE(epochs[0], iota_vector(10));
  EXPECT_EQ(EpochSampler(10, 42).permutation(1), epochs[1]);
  EXPECT_NE(EpochSampler(10, 43).permutation(0), epochs[0]);
}

TEST(Sampler, BatchesRunAcrossEpochEnds) {
  EpochSampler sampler(10, 3);
  const auto batch = sampler.next_batch(14);
  std::vector<int64_t> expected = sampler.permutation(0);
  const auto next = sampler.permutation(1);
  expected.insert(expected.end(), next.begin(), next.begin() + 4);
  EXPECT_EQ(batch, expected);
  EXPECT_EQ(sampler.state().epoch, 1);
  EXPECT_EQ(sampler.state().position, 4);
}

TEST(Sampler, ResumesFromSavedState) {
  EpochSampler original(10, 9);
  for (int i = 0; i < 4; ++i) original.next_batch(3);  // stops mid-epoch 1
  torch::serialize::OutputArchive saved;
  original.save(saved);
  std::stringstream bytes;
  saved.save_to(bytes);

  torch::serialize::InputArchive loaded;
  loaded.load_from(bytes);
  EpochSampler resumed(10, 9);
  resumed.load(loaded);
  EXPECT_EQ(resumed.state().epoch, 1);
  EXPECT_EQ(resumed.state().position, 2);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(resumed.next_batch(3), original.next_batch(3)) << "batch " << i;

  bytes.seekg(0);
  torch::serialize::InputArchive again;
  again.load_from(bytes);
  EpochSampler other_dataset(11, 9);
  EXPECT_THROW(other_dataset.load(again), DataError);
}

TEST(Sampler, MicroBatchesAreEqualContiguousSlicesOfTheGlobalBatch) {
  const std::vector<int64_t> global = {7, 3, 9, 1, 4, 8};
  EXPECT_EQ(micro_batch_items(global, 0, 3), (std::vector<int64_t>{7, 3}));
  EXPECT_EQ(micro_batch_items(global, 2, 3), (std::vector<int64_t>{4, 8}));
  EXPECT_EQ(micro_batch_items(global, 0, 1), global);
  EXPECT_THROW(micro_batch_items(global, 0, 4), std::logic_error);
  EXPECT_THROW(micro_batch_items(global, 3, 3), std::logic_error);
}

// ---------------------------------------------------------------- schedule

TEST(Trainer, LearningRateWarmsUpLinearlyThenDecaysAtMilestones) {
  const WarmupStepDecay schedule(1e-3, 10, {20, 30}, 0.5);
  EXPECT_DOUBLE_EQ(schedule.lr_at(1), 1e-4);
  EXPECT_DOUBLE_EQ(schedule.lr_at(5), 5e-4);
  EXPECT_DOUBLE_EQ(schedule.lr_at(10), 1e-3);
  EXPECT_DOUBLE_EQ(schedule.lr_at(20), 1e-3);
  EXPECT_DOUBLE_EQ(schedule.lr_at(21), 5e-4);
  EXPECT_DOUBLE_EQ(schedule.lr_at(30), 5e-4);
  EXPECT_DOUBLE_EQ(schedule.lr_at(31), 2.5e-4);
  EXPECT_DOUBLE_EQ(WarmupStepDecay(2e-4, 0, {}, 0.1).lr_at(1), 2e-4);
}

TEST_F(TrainerTest, UsesTheScheduledRateAtEveryStep) {
  test::ScratchDir run("lr");
  auto stage = make_stage();
  auto options = toy_options(8);
  options.warmup_steps = 4;
  options.lr_milestones = {6};
  options.lr_gamma = 0.1;
  options.log_every = 1;
  Trainer(*stage, options, run.path()).train();
  const auto lines = lines_of_split(run / "metrics.jsonl", "train");
  const std::vector<double> expected{0.25e-2, 0.5e-2, 0.75e-2, 1e-2, 1e-2, 1e-2, 1e-3, 1e-3};
  ASSERT_EQ(lines.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(lines[i]["step"], static_cast<int64_t>(i + 1));
    EXPECT_DOUBLE_EQ(lines[i]["lr"].get<double>(), expected[i]) << "step " << i + 1;
  }
}

// ---------------------------------------------------------------- training loop

TEST_F(TrainerTest, LossDecreases) {
  test::ScratchDir run("loss");
  auto stage = make_stage();
  const auto result = Trainer(*stage, toy_options(80), run.path()).train();
  EXPECT_EQ(result.status, TrainStatus::kCompleted);
  EXPECT_EQ(result.step, 80);
  EXPECT_EQ(stage->steps_seen(), 80);
  const auto lines = lines_of_split(run / "metrics.jsonl", "train");
  ASSERT_EQ(lines.size(), 20u);
  const double first = lines.front()["loss"], last = lines.back()["loss"];
  EXPECT_LT(last, 0.2 * first) << "first window " << first << ", last " << last;
}

TEST_F(TrainerTest, DrawsEveryItemOncePerEpochThroughTheSampler) {
  test::ScratchDir run("items");
  auto stage = make_stage();
  Trainer(*stage, toy_options(8), run.path()).train();  // 8 * 16 = 2 epochs of 64
  std::vector<int64_t> epoch0, epoch1;
  for (size_t s = 0; s < 8; ++s)
    (s < 4 ? epoch0 : epoch1).insert((s < 4 ? epoch0 : epoch1).end(), stage->items_seen()[s].begin(),
                                     stage->items_seen()[s].end());
  EXPECT_EQ(epoch0, EpochSampler(kItems, 7).permutation(0));
  EXPECT_EQ(epoch1, EpochSampler(kItems, 7).permutation(1));
}

TEST_F(TrainerTest, MetricsLogHasTrainAndValidationLines) {
  test::ScratchDir run("metrics");
  auto stage = make_stage({.validates = true});
  auto options = toy_options(10);
  options.log_every = 5;
  options.validate_every = 5;
  Trainer(*stage, options, run.path()).train();
  const auto lines = read_lines(run / "metrics.jsonl");
  ASSERT_EQ(lines.size(), 4u);
  const std::vector<std::pair<int64_t, std::string>> expected{{5, "train"}, {5, "val"}, {10, "train"}, {10, "val"}};
  for (size_t i = 0; i < lines.size(); ++i) {
    EXPECT_EQ(lines[i]["step"], expected[i].first);
    EXPECT_EQ(lines[i]["split"], expected[i].second);
  }
  for (const auto& line : {lines[0], lines[2]}) {
    for (const char* key : {"epoch", "lr", "loss", "grad_norm", "mse", "abs_err", "frames_per_s", "steps_per_s"})
      EXPECT_TRUE(line.contains(key)) << key;
    EXPECT_DOUBLE_EQ(line["lr"].get<double>(), 1e-2);
    // The loss is the mse term: both are means over the same five steps.
    EXPECT_NEAR(line["mse"].get<double>(), line["loss"].get<double>(), 1e-9);
    EXPECT_GT(line["frames_per_s"].get<double>(), 0);
  }
  EXPECT_EQ(lines[0]["epoch"], 1);  // 5 steps * 16 items: into the second epoch of 64
  EXPECT_EQ(lines[2]["epoch"], 2);
  EXPECT_TRUE(lines[1].contains("val_mse"));
  EXPECT_TRUE(lines[1]["is_best"].get<bool>());
  EXPECT_EQ(lines[1]["selected_by"], "val_mse");
  EXPECT_EQ(lines[3]["is_best"].get<bool>(), lines[3]["val_mse"] < lines[1]["val_mse"]);
}

// An Event record read back with protobuf's coded stream: its step and scalar values.
struct DecodedEvent {
  int64_t step = -1;
  std::string file_version;
  std::map<std::string, float> scalars;
};

DecodedEvent decode_event(const std::string& bytes) {
  using google::protobuf::io::CodedInputStream;
  DecodedEvent event;
  CodedInputStream in(reinterpret_cast<const uint8_t*>(bytes.data()), static_cast<int>(bytes.size()));
  for (uint32_t tag; (tag = in.ReadTag()) != 0;) {
    uint64_t u64;
    uint32_t length;
    switch (tag) {
      case (1 << 3) | 1: in.ReadLittleEndian64(&u64); break;  // wall_time
      case (2 << 3) | 0: in.ReadVarint64(&u64), event.step = static_cast<int64_t>(u64); break;
      case (3 << 3) | 2: in.ReadVarint32(&length), in.ReadString(&event.file_version, static_cast<int>(length)); break;
      case (5 << 3) | 2: {  // Summary: repeated Value {tag = 1, simple_value = 2}
        in.ReadVarint32(&length);
        const auto summary = in.PushLimit(static_cast<int>(length));
        while (in.ReadTag() == ((1 << 3) | 2)) {
          in.ReadVarint32(&length);
          const auto value = in.PushLimit(static_cast<int>(length));
          std::string name;
          float number = 0;
          for (uint32_t field; (field = in.ReadTag()) != 0;) {
            if (field == ((1 << 3) | 2)) in.ReadVarint32(&length), in.ReadString(&name, static_cast<int>(length));
            if (field == ((2 << 3) | 5)) {
              uint32_t bits;
              in.ReadLittleEndian32(&bits);
              std::memcpy(&number, &bits, sizeof number);
            }
          }
          in.PopLimit(value);
          event.scalars[name] = number;
        }
        in.PopLimit(summary);
        break;
      }
      default: ADD_FAILURE() << "unexpected field tag " << tag; return event;
    }
  }
  return event;
}

TEST(TensorBoard, Crc32cOfTheStandardCheckInput) {
  EXPECT_EQ(crc32c("123456789"), 0xE3069283u);  // the CRC-32C check value
  EXPECT_EQ(crc32c(""), 0u);
}

TEST_F(TrainerTest, TensorBoardEventsMirrorTheMetricsLog) {
  test::ScratchDir run("tensorboard");
  auto stage = make_stage({.validates = true});
  auto options = toy_options(10);
  options.log_every = 5;
  options.validate_every = 5;
  options.tensorboard = true;
  Trainer(*stage, options, run.path()).train();
  const auto lines = read_lines(run / "metrics.jsonl");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(run / "tensorboard")) files.push_back(entry.path());
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].filename().string().rfind("events.out.tfevents.", 0), 0u);
  const std::vector<std::string> records = read_tfrecords(files[0]);
  ASSERT_EQ(records.size(), 1 + lines.size());
  EXPECT_EQ(decode_event(records[0]).file_version, "brain.Event:2");
  const DecodedEvent train = decode_event(records[1]), val = decode_event(records[2]);
  EXPECT_EQ(train.step, 5);
  EXPECT_FLOAT_EQ(train.scalars.at("train/loss"), lines[0]["loss"].get<float>());
  EXPECT_FLOAT_EQ(train.scalars.at("train/lr"), 1e-2f);
  EXPECT_EQ(train.scalars.count("train/step"), 0u);
  EXPECT_FLOAT_EQ(val.scalars.at("val/val_mse"), lines[1]["val_mse"].get<float>());
  // A damaged file is named, with the record.
  std::string bytes = read_file(files[0]);
  bytes[bytes.size() - 6] ^= 0x40;
  test::write_text(run / "damaged", bytes);
  EXPECT_THROW(read_tfrecords(run / "damaged"), DataError);
}

TEST_F(TrainerTest, ResumeGivesBitIdenticalParameters) {
  auto options = toy_options(20);
  options.validate_every = 5;  // validation draws random numbers; training must not notice

  test::ScratchDir straight("straight");
  auto uninterrupted = make_stage({.validates = true});
  Trainer(*uninterrupted, options, straight.path()).train();

  test::ScratchDir pieces("pieces");
  {
    auto first_half = make_stage({.validates = true});
    auto first_options = options;
    first_options.steps = 8;
    EXPECT_EQ(Trainer(*first_half, first_options, pieces.path()).train().step, 8);
  }
  auto resumed = make_stage({.validates = true}, /*torch_seed=*/99);  // another init and RNG stream
  torch::rand({13});
  const auto result = Trainer(*resumed, options, pieces.path()).resume();
  EXPECT_EQ(result.status, TrainStatus::kCompleted);
  EXPECT_EQ(result.step, 20);
  EXPECT_EQ(resumed->steps_seen(), 20) << "stage extra state was not restored";
  EXPECT_TRUE(all_equal(resumed->parameters(), uninterrupted->parameters()));

  // The same log as the uninterrupted run: lines after step 8 were not duplicated.
  const auto a = lines_of_split(straight / "metrics.jsonl", "train");
  const auto b = lines_of_split(pieces / "metrics.jsonl", "train");
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i]["step"], b[i]["step"]);
    EXPECT_EQ(a[i]["loss"], b[i]["loss"]) << "step " << a[i]["step"];
  }

  // Training's random draws follow from the options' seed alone (each micro-batch is
  // seeded from it), not from the generator's state when training starts ...
  test::ScratchDir control("control");
  seed_everything(1);
  auto other_stream = std::make_unique<ToyStage>(ToyConfig{.validates = true});
  seed_everything(2);
  Trainer(*other_stream, options, control.path()).train();
  EXPECT_TRUE(all_equal(other_stream->parameters(), uninterrupted->parameters()));
  // ... and that seed matters, so the equalities above are not vacuous.
  test::ScratchDir other_seed("other_seed");
  auto reseeded = make_stage({.validates = true});
  auto reseeded_options = options;
  reseeded_options.seed = options.seed + 1;
  Trainer(*reseeded, reseeded_options, other_seed.path()).train();
  EXPECT_FALSE(all_equal(reseeded->parameters(), uninterrupted->parameters()));
}

TEST_F(TrainerTest, FreshTrainRefusesARunDirectoryWithCheckpoints) {
  test::ScratchDir run("fresh");
  auto stage = make_stage();
  Trainer(*stage, toy_options(4), run.path()).train();
  auto again = make_stage();
  EXPECT_THROW(Trainer(*again, toy_options(8), run.path()).train(), UsageError);
  auto options = toy_options(4);
  options.keep_checkpoints = 0;
  EXPECT_THROW(Trainer(*again, options, run.path()), UsageError);
}

TEST_F(TrainerTest, NonFiniteLossStopsAndKeepsTheLastGoodCheckpoint) {
  test::ScratchDir run("nan");
  auto stage = make_stage({.nan_at_step = 7});
  auto options = toy_options(20);
  options.checkpoint_every = 5;
  const std::string message = data_error_of([&] { Trainer(*stage, options, run.path()).train(); });
  EXPECT_NE(message.find("step 7"), std::string::npos) << message;
  EXPECT_NE(message.find("'mse'"), std::string::npos) << message;
  EXPECT_NE(message.find("step_00000005.pt"), std::string::npos) << message;

  const runtime::CheckpointDirectory checkpoints(run / "checkpoints");
  ASSERT_EQ(checkpoints.step_checkpoints().size(), 1u);
  EXPECT_EQ(checkpoints.step_checkpoints()[0].first, 5);
  for (const auto& p : stage->parameters()) EXPECT_TRUE(torch::isfinite(p).all().item<bool>());
  auto reloaded = make_stage({}, 3);
  runtime::load_module_weights(checkpoints.step_path(5), reloaded->modules(), c10::Device(c10::kCPU));
  for (const auto& p : reloaded->parameters()) EXPECT_TRUE(torch::isfinite(p).all().item<bool>());
}

TEST_F(TrainerTest, SigtermFinishesTheStepCheckpointsAndResumes) {
  struct sigaction before {};
  sigaction(SIGTERM, nullptr, &before);

  test::ScratchDir run("sigterm");
  auto stage = make_stage({.sigterm_at_step = 5});
  auto options = toy_options(12);
  options.checkpoint_every = 100;
  const auto result = Trainer(*stage, options, run.path()).train();
  EXPECT_EQ(result.status, TrainStatus::kInterrupted);
  EXPECT_EQ(result.step, 5);
  EXPECT_EQ(stage->steps_seen(), 5);
  EXPECT_EQ(result.checkpoint, run / "checkpoints" / "step_00000005.pt");
  EXPECT_EQ(checkpoint_step(result.checkpoint), 5);
  ASSERT_EQ(runtime::CheckpointDirectory(run / "checkpoints").step_checkpoints().size(), 1u);

  struct sigaction after {};
  sigaction(SIGTERM, nullptr, &after);
  EXPECT_EQ(after.sa_handler, before.sa_handler) << "the SIGTERM handler was not restored";

  auto resumed = make_stage({}, 5);
  EXPECT_EQ(Trainer(*resumed, options, run.path()).resume().status, TrainStatus::kCompleted);
  EXPECT_TRUE(all_equal(resumed->parameters(), uninterrupted_parameters(options, "sigterm_straight")));
}

// ---------------------------------------------------------------- checkpoints

TEST_F(CheckpointTest, KeepsTheLatestNAndTheBest) {
  test::ScratchDir run("retention");
  auto stage = make_stage({.validates = true, .scripted_scores = {{4, 1.0}, {8, 0.5}, {12, 0.7}, {16, 0.9}, {20, 0.6}}});
  auto options = toy_options(20);
  options.keep_checkpoints = 2;
  options.validate_every = 4;
  const auto result = Trainer(*stage, options, run.path()).train();
  ASSERT_TRUE(result.best_score.has_value());
  EXPECT_DOUBLE_EQ(*result.best_score, 0.5);

  std::set<std::string> names;
  for (const auto& entry : fs::directory_iterator(run / "checkpoints")) names.insert(entry.path().filename().string());
  EXPECT_EQ(names, (std::set<std::string>{"best.pt", "step_00000016.pt", "step_00000020.pt"}));
  EXPECT_EQ(checkpoint_step(run / "checkpoints" / "best.pt"), 8);

  std::vector<bool> is_best;
  for (const auto& line : lines_of_split(run / "metrics.jsonl", "val")) is_best.push_back(line["is_best"]);
  EXPECT_EQ(is_best, (std::vector<bool>{true, true, false, false, false}));
}

TEST_F(CheckpointTest, RefusesAnotherArchitectureNamingTheTensor) {
  test::ScratchDir run("architecture");
  auto stage = make_stage();
  Trainer(*stage, toy_options(2), run.path()).train();

  auto narrower = make_stage({.hidden = 8});
  std::string message = data_error_of([&] { Trainer(*narrower, toy_options(4), run.path()).resume(); });
  EXPECT_NE(message.find("'toy.fc1.weight'"), std::string::npos) << message;
  EXPECT_NE(message.find("[16, 4]"), std::string::npos) << message;
  EXPECT_NE(message.find("[8, 4]"), std::string::npos) << message;
  EXPECT_NE(message.find("step_00000002.pt"), std::string::npos) << message;

  auto wider = make_stage({.extra_head = true});
  message = data_error_of([&] { Trainer(*wider, toy_options(4), run.path()).resume(); });
  EXPECT_NE(message.find("'toy.head2.weight'"), std::string::npos) << message;
  EXPECT_NE(message.find("missing"), std::string::npos) << message;

  test::ScratchDir wide_run("architecture_wide");
  Trainer(*wider, toy_options(2), wide_run.path()).train();
  const auto plain = make_stage();
  message = data_error_of(
      [&] { runtime::load_module_weights(wide_run / "checkpoints" / "step_00000002.pt", plain->modules(), c10::Device(c10::kCPU)); });
  EXPECT_NE(message.find("'toy.head2.weight'"), std::string::npos) << message;
  EXPECT_NE(message.find("does not exist in the model"), std::string::npos) << message;
}

TEST_F(CheckpointTest, TruncatedOrCorruptFileIsADataErrorNamingIt) {
  test::ScratchDir run("truncated");
  auto stage = make_stage();
  Trainer(*stage, toy_options(2), run.path()).train();
  const fs::path file = run / "checkpoints" / "step_00000002.pt";
  const std::string bytes = read_file(file);
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  }
  auto fresh = make_stage();
  std::string message = data_error_of([&] { Trainer(*fresh, toy_options(4), run.path()).resume(); });
  EXPECT_NE(message.find(file.string()), std::string::npos) << message;

  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out << "not a checkpoint at all";
  }
  message = data_error_of([&] { runtime::load_module_weights(file, fresh->modules(), c10::Device(c10::kCPU)); });
  EXPECT_NE(message.find(file.string()), std::string::npos) << message;
}

// One byte flipped inside a tensor: LibTorch's reader would load it silently; the
// checksum trailer makes it a DataError naming the file, and --resume --fallback sets
// the file aside and resumes from the checkpoint before it.
TEST_F(CheckpointTest, ADamagedCheckpointIsCaughtByItsChecksumAndFallsBackWhenAsked) {
  test::ScratchDir run("damaged");
  auto options = toy_options(12);
  options.checkpoint_every = 4;
  auto stage = make_stage();
  Trainer(*stage, options, run.path()).train();
  const fs::path newest = run / "checkpoints" / "step_00000012.pt";
  std::string bytes = read_file(newest);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x5a);
  write_file_atomic(newest, [&](std::ostream& out) { out << bytes; });

  auto reader = make_stage();
  std::string message = data_error_of([&] { runtime::load_module_weights(newest, reader->modules(), c10::Device(c10::kCPU)); });
  EXPECT_NE(message.find(newest.string() + ": checksum mismatch, the file is damaged"), std::string::npos) << message;

  auto resumed = make_stage();
  options.steps = 16;
  message = data_error_of([&] { Trainer(*resumed, options, run.path()).resume(); });
  EXPECT_NE(message.find("checksum mismatch"), std::string::npos) << message;
  EXPECT_NE(message.find("--resume --fallback"), std::string::npos) << message;
  EXPECT_TRUE(fs::exists(newest));  // nothing is moved unless asked

  // A readable checkpoint of another model is an error, not a reason to fall back.
  auto narrower = make_stage({.hidden = 8});
  message = data_error_of([&] { Trainer(*narrower, options, run.path()).resume(/*fall_back=*/true); });
  EXPECT_NE(message.find("'toy.fc1.weight'"), std::string::npos) << message;
  EXPECT_TRUE(fs::exists(run / "checkpoints" / "step_00000008.pt"));

  const auto result = Trainer(*resumed, options, run.path()).resume(/*fall_back=*/true);
  EXPECT_EQ(result.status, TrainStatus::kCompleted);
  EXPECT_EQ(result.step, 16);
  EXPECT_TRUE(fs::exists(run / "checkpoints" / "step_00000012.pt.damaged"));
  // Resumed from step 8: the same parameters as a run that was never damaged.
  EXPECT_TRUE(all_equal(resumed->parameters(), uninterrupted_parameters(options, "damaged_straight")));
}

// Written before checkpoints carried a trailer: refused by every reader (LibTorch's reader
// can crash on damaged bytes), until `checkpoint seal` has loaded it in a child process.
TEST_F(CheckpointTest, CheckpointsWithoutAChecksumTrailerAreRefusedUntilSealed) {
  test::ScratchDir run("legacy");
  auto stage = make_stage();
  Trainer(*stage, toy_options(2), run.path()).train();
  const fs::path file = run / "checkpoints" / "step_00000002.pt";
  const std::string sealed = read_file(file);
  const size_t trailer = sealed.rfind("\nmotionstream-crc32 ");
  ASSERT_NE(trailer, std::string::npos);
  EXPECT_EQ(sealed.size() - trailer, 51u);
  const std::string legacy = sealed.substr(0, trailer);
  write_file_atomic(file, [&](std::ostream& out) { out << legacy; });
  auto reader = make_stage({}, /*torch_seed=*/7);
  const auto load = [&] { runtime::load_module_weights(file, reader->modules(), c10::Device(c10::kCPU)); };
  EXPECT_EQ(test::error_of(load), file.string() + ": has no checksum trailer (a checkpoint from before motionstream "
                                  "wrote one, or not a checkpoint): `motionstream checkpoint seal " +
                                  file.string() + "` checks that it loads and adds one");

  // One bit flipped in a checkpoint without a trailer makes LibTorch 1.13's reader SEGV
  // (found by tests/fuzz/checkpoint_fuzz.cpp) once the process has read a valid checkpoint,
  // as the seal of the first file does (alone, LibTorch throws "ident is not a valid
  // Expr"); 2.6's reader throws instead. Either way the seal reports it and leaves the file.
  const fs::path crashing = run / "crashing.pt";
  fs::copy_file(test::source_dir() / "tests/fuzz/corpus/checkpoint/regression-libtorch-segv-without-trailer", crashing);
  const std::string crashing_bytes = read_file(crashing);
  const auto result = test::run_cli("checkpoint seal " + file.string() + " " + file.string() + " " + crashing.string());
  EXPECT_EQ(result.exit_code, 1) << result.output;
  // Line by line: under scripts/sanitize.sh the child's crash also brings AddressSanitizer's
  // report (and an abort instead of the SEGV).
  EXPECT_NE(result.output.find(file.string() + ": sealed\n" + file.string() +
                               ": already has a checksum trailer (verified)\n"),
            std::string::npos)
      << result.output;
  const bool crashed = result.output.find(crashing.string() + ": not a readable checkpoint (damaged): LibTorch's "
                                                                 "reader crashed on it (") != std::string::npos;
  const bool refused = result.output.find(crashing.string() + ": not a readable checkpoint (truncated or corrupt?): ") !=
                       std::string::npos;
  EXPECT_TRUE(crashed || refused) << result.output;
  EXPECT_NE(result.output.find("checkpoint seal: 1 of 3 file(s) could not be sealed; each was left as it was\n"),
            std::string::npos)
      << result.output;
  EXPECT_EQ(read_file(file), sealed);  // the same trailer the trainer wrote
  EXPECT_EQ(read_file(crashing), crashing_bytes);
  load();
  EXPECT_TRUE(all_equal(reader->parameters(), stage->parameters()));
  EXPECT_EQ(test::run_cli("checkpoint seal").exit_code, 2);
}

TEST_F(CheckpointTest, AtomicWritesLeaveNoTemporaryFiles) {
  test::ScratchDir run("atomic");
  auto stage = make_stage();
  auto options = toy_options(9);
  options.checkpoint_every = 1;
  Trainer(*stage, options, run.path()).train();
  std::set<std::string> names;
  for (const auto& entry : fs::recursive_directory_iterator(run.path()))
    names.insert(fs::relative(entry.path(), run.path()).string());
  EXPECT_EQ(names, (std::set<std::string>{"checkpoints", "checkpoints/step_00000007.pt", "checkpoints/step_00000008.pt",
                                          "checkpoints/step_00000009.pt", "metrics.jsonl"}));
}

}  // namespace
}  // namespace ms::train
