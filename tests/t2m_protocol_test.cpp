// The text-to-motion protocol's draws, generation and batch metrics (eval/t2m_protocol.h):
// the crop rule and shuffled drop-last sets of T2M's evaluation loader, the order motions
// are generated in, and the batch metrics against values the reference formulas computed
// (scripts/make_protocol_reference.py).
#include "eval/t2m_protocol.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <regex>
#include <nlohmann/json.hpp>
#include <set>

#include "src/util/build_commit.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "tests/test_support.h"
#include "train/run_config.h"

namespace ms::eval {
namespace {

// A protocol's JSON names the commit of the binary that wrote it, which sweep reports print.
TEST(T2mProtocolReport, NamesTheCommitOfItsBinary) {
  EXPECT_TRUE(std::regex_match(std::string(build_commit()), std::regex("[0-9a-f]{12}\\+?|unknown"))) << build_commit();
  test::ScratchDir dir("t2m_report");
  ProtocolReport report;
  report.repeats = 2;
  report.samples = 32;
  report.generated["fid"] = {1.5, 0.25};
  write_report(report, dir.path(), "t2m");
  const auto json = nlohmann::json::parse(read_file(dir / "t2m.json"));
  EXPECT_EQ(json["commit"], build_commit());
  EXPECT_DOUBLE_EQ(json["generated"]["fid"]["mean"].get<double>(), 1.5);
}

TEST(T2mProtocolCrop, WholeUnitsOneShorterAThirdOfTheTime) {
  std::mt19937_64 rng(7);
  int shorter = 0, at_start = 0, at_end = 0;
  const int draws = 6000;
  for (int i = 0; i < draws; ++i) {
    const Crop crop = draw_crop(103, 4, rng);  // 25 whole units of 4, 3 frames over
    ASSERT_TRUE(crop.length == 100 || crop.length == 96) << crop.length;
    ASSERT_GE(crop.start, 0);
    ASSERT_LE(crop.start + crop.length, 103);
    shorter += crop.length == 96;
    at_start += crop.start == 0;
    at_end += crop.start + crop.length == 103;
  }
  EXPECT_NEAR(static_cast<double>(shorter) / draws, 1.0 / 3.0, 0.02);
  EXPECT_GT(at_start, 0);  // randint's bounds are both reachable
  EXPECT_GT(at_end, 0);
}

TEST(T2mProtocolCrop, NeverBelowOneUnit) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(draw_crop(7, 4, rng).length, 4);
  EXPECT_THROW(draw_crop(3, 4, rng), DataError);
}

TEST(T2mProtocolSet, ShuffledWholeBatchesDifferEachRepetition) {
  const std::vector<int64_t> frames(100, 120), captions(100, 3);
  std::mt19937_64 rng(11);
  const EvaluationSet a = draw_evaluation_set(frames, captions, 32, 4, rng);
  const EvaluationSet b = draw_evaluation_set(frames, captions, 32, 4, rng);
  for (const EvaluationSet* set : {&a, &b}) {
    ASSERT_EQ(set->items.size(), 96u);  // the last 4 items make no batch and are dropped
    EXPECT_EQ(std::set<size_t>(set->items.begin(), set->items.end()).size(), 96u);
    EXPECT_FALSE(std::is_sorted(set->items.begin(), set->items.end()));
    for (size_t c : set->captions) EXPECT_LT(c, 3u);
    EXPECT_EQ(set->crops.size(), 96u);
  }
  EXPECT_NE(a.items, b.items);
  EXPECT_NE(a.captions, b.captions);
  std::mt19937_64 same(11);
  EXPECT_EQ(draw_evaluation_set(frames, captions, 32, 4, same).items, a.items);
  EXPECT_THROW(draw_evaluation_set(std::vector<int64_t>(31, 120), std::vector<int64_t>(31, 1), 32, 4, rng), DataError);
}

// Batches of neighbours in longest-first order, each motion handed back at its caption's
// place: the same draws as generating those batches one after the other.
TEST(T2mProtocolGeneration, GeneratesLongestFirstAndReturnsTheCaptionsOrder) {
  test::ScratchDir dir("t2m_generate_order");
  const std::vector<std::string> captions = {"a", "b", "c", "d", "e", "f"};
  auto generator = pipeline::TextToMotion::untrained(train::text_to_motion_options(test::tiny_config(dir.path())), c10::Device(c10::kCPU), captions);
  const std::vector<int64_t> tokens = {3, 9, 2, 12, 5, 7};
  torch::manual_seed(5);
  const std::vector<motion::FeatureMatrix> motions = generate_motions(*generator, captions, tokens, 2);
  torch::manual_seed(5);
  std::vector<motion::FeatureMatrix> expected(captions.size());
  for (const auto& [first, second] : std::vector<std::pair<size_t, size_t>>{{3, 1}, {5, 4}, {0, 2}}) {
    auto pair = generator->generate({captions[first], captions[second]}, torch::tensor({tokens[first], tokens[second]}));
    expected[first] = pair[0];
    expected[second] = pair[1];
  }
  ASSERT_EQ(motions.size(), captions.size());
  for (size_t i = 0; i < captions.size(); ++i) {
    EXPECT_EQ(motions[i].rows(), tokens[i] * generator->frames_per_token()) << i;
    EXPECT_TRUE(motions[i] == expected[i]) << i;
  }
  EXPECT_THROW(generate_motions(*generator, captions, {3, 9}, 2), std::invalid_argument);
  EXPECT_THROW(generate_motions(*generator, captions, tokens, 0), std::invalid_argument);
}

TEST(T2mProtocolScores, MatchTheReferenceBatchingOfAShuffledDropLastLoader) {
  std::ifstream file(test::source_dir() / "tests" / "fixtures" / "t2m_batching.json");
  const nlohmann::json ref = nlohmann::json::parse(file);
  const auto matrix = [](const nlohmann::json& rows) {
    Eigen::MatrixXd m(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows[0].size()));
    for (Eigen::Index i = 0; i < m.rows(); ++i)
      for (Eigen::Index j = 0; j < m.cols(); ++j) m(i, j) = rows[static_cast<size_t>(i)][static_cast<size_t>(j)];
    return m;
  };
  const Eigen::MatrixXd text = matrix(ref["text"]), motion = matrix(ref["motion"]);
  const std::vector<int64_t> order = ref["order"];
  const int64_t scored = ref["rows_scored"];
  Eigen::MatrixXd text_in_order(scored, text.cols()), motion_in_order(scored, motion.cols());
  for (int64_t i = 0; i < scored; ++i) {
    text_in_order.row(i) = text.row(order[static_cast<size_t>(i)]);
    motion_in_order.row(i) = motion.row(order[static_cast<size_t>(i)]);
  }
  const auto scores = matching_scores(text_in_order, motion_in_order, ref["batch"].get<int>(), 20, 3);
  for (int k = 0; k < 3; ++k)
    EXPECT_DOUBLE_EQ(scores.at("r_precision_top" + std::to_string(k + 1)), ref["r_precision"][k].get<double>());
  EXPECT_NEAR(scores.at("mm_dist"), ref["mm_dist"].get<double>(), 1e-12);
  EXPECT_GT(scores.at("diversity"), 0.0);
}

}  // namespace
}  // namespace ms::eval
