// The streaming engine on a tiny untrained pipeline (random weights, no files but the
// run's text vocabulary): what is streamed equals a one-shot decode of the same tokens,
// the state carried stays the same size however long the stream runs, instructions
// pushed from several threads are each generated once, and errors reach the caller.
#include "src/stream/motion_stream.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <set>
#include <sstream>
#include <thread>

#include "train/run_config.h"
#include "src/util/error.h"
#include "tests/test_support.h"

namespace ms::stream {
namespace {

const std::vector<std::string> kCaptions = {"a person walks forward", "a person waves", "jumps up", "sits down"};

struct Pipeline {
  explicit Pipeline(const std::string& name) : dir(name) {
    config = test::tiny_config(dir.path());
    generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(config), c10::Device(c10::kCPU), kCaptions);
  }
  test::ScratchDir dir;
  train::RunConfig config;
  std::unique_ptr<pipeline::TextToMotion> generator;
};

TEST(MotionStream, StreamedFramesEqualAOneShotDecodeOfTheSameTokens) {
  Pipeline p("stream_equal");
  pipeline::TextToMotion& g = *p.generator;
  Recording recording;
  MotionStream stream(g, {3}, [&](const FrameChunk& chunk) { recording.append(chunk); });
  torch::manual_seed(5);
  const SegmentTiming first = stream.generate({kCaptions[0], 1.2});
  const SegmentTiming second = stream.generate({kCaptions[1], 0.8});

  // The same draws by hand: segment 1 alone, segment 2 after the newest memory tokens.
  torch::manual_seed(5);
  const int64_t n1 = g.tokens_for(1.2), n2 = g.tokens_for(0.8), r = g.compression();
  const torch::Tensor codes1 = g.generate_codes({kCaptions[0]}, torch::full({1}, n1, torch::kInt64)).narrow(2, 0, n1);
  const int64_t m = std::min(g.memory_tokens(), n1 / r * r);
  const torch::Tensor memory = codes1.narrow(2, n1 - m, m);
  const torch::Tensor codes2 =
      g.generate_codes({kCaptions[1]}, torch::full({1}, n2, torch::kInt64), memory).narrow(2, m, n2);
  const motion::FeatureMatrix whole = g.decode(torch::cat({codes1, codes2}, 2)[0]);

  ASSERT_EQ(first.frames, n1 * g.frames_per_token());
  ASSERT_EQ(second.frames, n2 * g.frames_per_token());
  ASSERT_EQ(recording.features.rows(), whole.rows());
  EXPECT_LT((recording.features - whole).cwiseAbs().maxCoeff(), 1e-4);
  ASSERT_EQ(recording.segments.size(), 2u);
  EXPECT_EQ(recording.segments[1].caption, kCaptions[1]);
  EXPECT_EQ(recording.segments[1].first_frame, first.frames);
  EXPECT_EQ(recording.segment_features(1).rows(), second.frames);
}

// An interrupt's rewind: back to the end of the token holding a frame, the stream goes on
// exactly as if it had stopped there: the memory tokens, decoder and root state of the
// first k tokens, whatever was generated after them.
TEST(MotionStream, ARewindContinuesAsIfTheStreamHadStoppedAtThatToken) {
  Pipeline p("stream_rewind");
  pipeline::TextToMotion& g = *p.generator;
  Recording recording;
  MotionStream stream(g, {1}, [&](const FrameChunk& chunk) {
    if (chunk.first_frame < recording.features.rows()) {  // after a rewind: the frames replaced go
      recording.features.conservativeResize(chunk.first_frame, Eigen::NoChange);
      recording.joints.conservativeResize(chunk.first_frame, Eigen::NoChange);
    }
    recording.append(chunk);
  });
  const int64_t fpt = g.frames_per_token(), r = g.compression(), k = 3;
  torch::manual_seed(5);
  stream.generate({kCaptions[0], 2.0});
  EXPECT_EQ(stream.rewind(k * fpt - 2), k * fpt);  // a frame of token k - 1: back to its end
  EXPECT_EQ(stream.frames_emitted(), k * fpt);
  EXPECT_EQ(stream.rewind(1000), k * fpt);  // nothing beyond the end to go back to
  torch::manual_seed(9);
  const SegmentTiming second = stream.generate({kCaptions[1], 1.0});

  torch::manual_seed(5);
  const int64_t n1 = g.tokens_for(2.0), n2 = g.tokens_for(1.0);
  const torch::Tensor kept =
      g.generate_codes({kCaptions[0]}, torch::full({1}, n1, torch::kInt64)).narrow(2, 0, n1).narrow(2, 0, k);
  const int64_t m = std::min(g.memory_tokens(), k / r * r);
  ASSERT_GT(m, 0);
  torch::manual_seed(9);
  const torch::Tensor codes2 =
      g.generate_codes({kCaptions[1]}, torch::full({1}, n2, torch::kInt64), kept.narrow(2, k - m, m)).narrow(2, m, n2);
  const motion::FeatureMatrix whole = g.decode(torch::cat({kept, codes2}, 2)[0]);
  motion::RootState root;
  const motion::JointMatrix joints = motion::recover_joints(whole, root);

  EXPECT_EQ(second.frames, n2 * fpt);
  ASSERT_EQ(recording.features.rows(), whole.rows());
  EXPECT_LT((recording.features - whole).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((recording.joints - joints).cwiseAbs().maxCoeff(), 1e-3);  // the root went on from token k
}

TEST(MotionStream, LongestSegmentsFollowMemoryWhateverEachTransformersCompression) {
  // The mask transformer pads memory plus target to its R (here 2, against the residual
  // transformer's 1 or 2): the residual transformer takes memory plus target only.
  for (const char* residual_r : {"1", "2"}) {
    test::ScratchDir dir(std::string("stream_longest_") + residual_r);
    const train::RunConfig config = test::tiny_config(dir.path(), {"residual.compression=" + std::string(residual_r)});
    auto generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(config), c10::Device(c10::kCPU), kCaptions);
    Recording recording;
    MotionStream stream(*generator, {}, [&](const FrameChunk& chunk) { recording.append(chunk); });
    const double longest = 10.0 * config.data.max_frames / config.data.fps;  // clamped to the longest
    stream.generate({kCaptions[0], longest});
    stream.generate({kCaptions[1], longest});
    EXPECT_EQ(recording.features.rows(), 2 * generator->max_tokens() * generator->frames_per_token()) << residual_r;
  }
}

TEST(MotionStream, StateStaysTheSameSizeOverAHundredInstructions) {
  Pipeline p("stream_bounded");
  int64_t frames = 0;
  MotionStream stream(*p.generator, {}, [&](const FrameChunk& chunk) { frames += chunk.features.rows(); });
  std::vector<int64_t> sizes;
  for (int i = 0; i < 100; ++i) {
    const SegmentTiming t = stream.generate({kCaptions[static_cast<size_t>(i) % kCaptions.size()], 0.4 + 0.1 * (i % 5)});
    sizes.push_back(stream.state_elements());
    // The first frame's parts are each measured and lie within its time.
    for (double part : {t.codes.text_s, t.codes.base_layer_s, t.codes.residual_layers_s, t.first_chunk_s})
      EXPECT_GT(part, 0.0);
    EXPECT_LE(t.codes.text_s + t.codes.base_layer_s + t.codes.residual_layers_s + t.first_chunk_s, t.to_first_frame_s);
  }
  EXPECT_GT(frames, 100 * 2 * p.generator->frames_per_token() - 1);
  // After the first instructions fill the memory, the state never grows.
  for (size_t i = 10; i < sizes.size(); ++i) EXPECT_LE(sizes[i], sizes[9]) << "instruction " << i;
  EXPECT_GT(sizes[9], 0);
}

TEST(MotionStream, InstructionsFromConcurrentProducersAreEachGeneratedOnce) {
  Pipeline p("stream_concurrent");
  MotionStream stream(*p.generator, {}, [](const FrameChunk&) {});
  constexpr int kProducers = 4, kEach = 6;
  std::vector<std::thread> producers;
  for (int t = 0; t < kProducers; ++t)
    producers.emplace_back([&, t] {
      for (int i = 0; i < kEach; ++i) stream.push({"producer " + std::to_string(t) + " step " + std::to_string(i), 0.4});
    });
  std::thread closer([&] {
    for (auto& producer : producers) producer.join();
    stream.close();
  });
  stream.run();
  closer.join();
  std::set<std::string> texts;
  for (const auto& timing : stream.timings()) texts.insert(timing.text);
  EXPECT_EQ(stream.timings().size(), static_cast<size_t>(kProducers * kEach));
  EXPECT_EQ(texts.size(), static_cast<size_t>(kProducers * kEach));
}

TEST(MotionStream, LinesAreParsedAndBadLinesNamed) {
  Pipeline p("stream_lines");
  MotionStream stream(*p.generator, {}, [](const FrameChunk&) {});
  std::istringstream lines("# a comment\n\na person walks forward | 0.6\n   \njumps up|0.4\n");
  stream_lines(stream, lines, "story.txt", true);
  ASSERT_EQ(stream.timings().size(), 2u);
  EXPECT_EQ(stream.timings()[1].text, "jumps up");

  MotionStream again(*p.generator, {}, [](const FrameChunk&) {});
  std::istringstream bad("walks | 0.6\njumps | soon\n");
  try {
    stream_lines(again, bad, "bad.txt", true);
    FAIL() << "a bad duration must be a UsageError";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.txt:2"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(again.timings().empty()) << "a file is checked whole before any work";
}

TEST(MotionStream, AnErrorWhileGeneratingReachesTheCallerAndStopsTheStream) {
  Pipeline p("stream_error");
  int calls = 0;
  MotionStream stream(*p.generator, {}, [&](const FrameChunk&) {
    if (++calls == 2) throw DataError("the consumer failed");
  });
  static std::istringstream lines("walks | 1\njumps | 1\nsits | 1\n");  // a pipe's reader may outlive this call
  EXPECT_THROW(stream_lines(stream, lines, "story.txt", false), DataError);
  EXPECT_LE(stream.timings().size(), 1u);
}

TEST(StreamPrompts, ParsesTextAndOptionalSeconds) {
  EXPECT_EQ(parse_instruction("  a person walks  ", "p:1").text, "a person walks");
  EXPECT_EQ(parse_instruction("a person walks", "p:1").seconds, 0.0);
  const auto timed = parse_instruction("wave the right hand | 2.5", "p:2");
  EXPECT_EQ(timed.text, "wave the right hand");
  EXPECT_EQ(timed.seconds, 2.5);
  for (const std::string bad : {"walk | fast", " | 2", "walk | -1", "walk | 2 s"}) {
    try {
      parse_instruction(bad, "prompts.txt:7");
      ADD_FAILURE() << bad;
    } catch (const UsageError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("prompts.txt:7: ", 0), 0u) << e.what();
    }
  }
}

}  // namespace
}  // namespace ms::stream
