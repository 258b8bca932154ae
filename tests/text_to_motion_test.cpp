// TextToMotion on a tiny untrained pipeline (random weights): the motions it returns have
// the asked lengths, memory codes are kept as given, the same seed gives the same motion,
// lengths follow the tokenizer's frames per token, and a run directory without trained
// stages names the command that trains them.
#include "src/pipeline/text_to_motion.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "train/run_config.h"
#include "src/util/error.h"
#include "tests/test_support.h"

namespace ms::pipeline {
namespace {

const std::vector<std::string> kCaptions = {"a person walks forward", "a person waves", "jumps up"};

TEST(TextToMotion, GeneratesOneMotionPerCaptionOfTheAskedTokens) {
  test::ScratchDir dir("t2m_lengths");
  auto g = TextToMotion::untrained(train::text_to_motion_options(test::tiny_config(dir.path())), c10::Device(c10::kCPU), kCaptions);
  const std::vector<motion::FeatureMatrix> motions = g->generate(kCaptions, torch::tensor({2, 7, 12}, torch::kInt64));
  ASSERT_EQ(motions.size(), 3u);
  EXPECT_EQ(motions[0].rows(), 2 * g->frames_per_token());
  EXPECT_EQ(motions[1].rows(), 7 * g->frames_per_token());
  EXPECT_EQ(motions[2].rows(), 12 * g->frames_per_token());
  for (const auto& m : motions) EXPECT_TRUE(m.allFinite());
  EXPECT_EQ(g->tokens_for(1.0), 5);             // 20 frames of 4
  EXPECT_EQ(g->tokens_for(0.01), 2);            // at least 2 tokens
  EXPECT_EQ(g->tokens_for(60.0), g->max_tokens());  // at most data.max_frames
  EXPECT_EQ(g->max_tokens(), 196 / 4);
}

TEST(TextToMotion, KeepsTheMemoryCodesAndPadsBeyondEachLength) {
  test::ScratchDir dir("t2m_memory");
  auto g = TextToMotion::untrained(train::text_to_motion_options(test::tiny_config(dir.path())), c10::Device(c10::kCPU), kCaptions);
  const int64_t q = g->tokenizer()->options.quantizer().num_quantizers();
  const torch::Tensor memory = torch::randint(200, {2, q, 4}, torch::kInt64);
  const torch::Tensor codes = g->generate_codes({kCaptions[0], kCaptions[1]}, torch::tensor({3, 6}, torch::kInt64), memory);
  ASSERT_EQ(codes.size(0), 2);
  ASSERT_EQ(codes.size(1), q);
  EXPECT_TRUE(codes.narrow(2, 0, 4).equal(memory));
  EXPECT_TRUE(codes[0].narrow(1, 4 + 3, codes.size(2) - 7).eq(0).all().item<bool>());  // padding of the shorter row
  EXPECT_LT(codes.max().item<int64_t>(), 256);
}

TEST(TextToMotion, SameSeedSameMotion) {
  test::ScratchDir dir("t2m_seed");
  auto g = TextToMotion::untrained(train::text_to_motion_options(test::tiny_config(dir.path())), c10::Device(c10::kCPU), kCaptions);
  const auto draw = [&](int64_t seed) {
    torch::manual_seed(static_cast<uint64_t>(seed));
    return g->generate({kCaptions[2]}, torch::tensor({8}, torch::kInt64)).front();
  };
  const motion::FeatureMatrix a = draw(3), b = draw(3), c = draw(4);
  EXPECT_TRUE(a == b);
  EXPECT_FALSE(a == c);
}

TEST(TextToMotion, FramesPerTokenFollowTheTokenizer) {
  test::ScratchDir dir("t2m_stride");
  auto g = TextToMotion::untrained(
      train::text_to_motion_options(test::tiny_config(dir.path(), {"tokenizer.down_t=1", "train.tokenizer.window=64"})),
      c10::Device(c10::kCPU), kCaptions);
  EXPECT_EQ(g->frames_per_token(), 2);
  EXPECT_EQ(g->tokens_for(1.0), 10);
  EXPECT_EQ(g->max_tokens(), 98);
  EXPECT_EQ(g->generate({kCaptions[0]}, torch::tensor({9}, torch::kInt64)).front().rows(), 18);
}

TEST(TextToMotion, AnUntrainedRunDirectoryNamesTheCommandThatTrainsIt) {
  test::ScratchDir dir("t2m_missing");
  try {
    TextToMotion g(train::text_to_motion_options(test::tiny_config(dir.path())), c10::Device(c10::kCPU));
    FAIL() << "an empty run directory must be a UsageError";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("motionstream train tokenizer"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ms::pipeline
