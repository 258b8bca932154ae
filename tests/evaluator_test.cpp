// The T2M matching model: the official layout and sizes, padding-independent packed
// GRUs, and the contrastive loss.
#include "eval/evaluator_model.h"

#include "eval/python_pickle.h"
#include "eval/t2m_weights.h"
#include "src/util/files.h"
#include "src/util/error.h"
#include "tests/test_support.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <cmath>
#include <map>
#include <set>
#include <fstream>
#include <string>

namespace ms::eval {
namespace {

EvaluatorOptions small() {
  return EvaluatorOptions().vocabulary(20).word_dim(8).movement_width(16).text_hidden(12).motion_hidden(10).embedding_dim(6);
}

std::map<std::string, int64_t> sizes_by_prefix(Evaluator& model) {
  std::map<std::string, int64_t> sizes;
  for (const auto& p : model->named_parameters()) sizes[p.key().substr(0, p.key().find('.'))] += p.value().numel();
  return sizes;
}

TEST(Evaluator, HasTheOfficialNamesAndSizes) {
  Evaluator model(EvaluatorOptions{});
  std::set<std::string> names;
  for (const auto& p : model->named_parameters()) names.insert(p.key());
  for (const char* name : {"text_encoder.pos_emb.weight", "text_encoder.input_emb.weight", "text_encoder.gru.weight_ih_l0",
                           "text_encoder.gru.weight_hh_l0_reverse", "text_encoder.output_net.0.weight",
                           "text_encoder.output_net.1.weight", "text_encoder.output_net.3.bias", "text_encoder.hidden",
                           "motion_encoder.input_emb.weight", "motion_encoder.gru.bias_hh_l0_reverse",
                           "motion_encoder.hidden", "movement_encoder.main.0.weight", "movement_encoder.main.3.bias",
                           "movement_encoder.out_net.weight"})
    EXPECT_TRUE(names.count(name)) << name;
  // Counted by hand from the published shapes (T2M's networks): e.g. the motion encoder is
  // Linear(512,1024) 525,312 + bi-GRU(1024) 2 x 6,297,600 + output net 2,625,024 + h0 2,048.
  const auto sizes = sizes_by_prefix(model);
  EXPECT_EQ(sizes.at("movement_encoder"), 1842688);
  EXPECT_EQ(sizes.at("text_encoder"), 4100288);
  EXPECT_EQ(sizes.at("motion_encoder"), 15747584);
  EXPECT_EQ(sizes.at("word_embedding"), 4199 * 300);
}

TEST(Evaluator, EmbeddingsDoNotDependOnTheOtherRowsOfABatch) {
  // As in T2M, motions are zero-padded to a fixed length (the movement encoder's convs see
  // the padding next to the last frames, so the padded length matters; not the batch).
  Evaluator model(small());
  model->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor short_motion = torch::cat({torch::randn({1, 24, 263}), torch::zeros({1, 16, 263})}, 1);
  const torch::Tensor alone = model->motion_embedding(short_motion, torch::tensor({24}, torch::kInt64));
  const torch::Tensor both = model->motion_embedding(torch::cat({short_motion, torch::randn({1, 40, 263})}),
                                                     torch::tensor({24, 40}, torch::kInt64));
  EXPECT_LT((both[0] - alone[0]).abs().max().item<double>(), 1e-5);

  const torch::Tensor words = torch::randint(20, {2, 22}, torch::kInt64), pos = torch::randint(15, {2, 22}, torch::kInt64);
  const torch::Tensor text = model->text_embedding(words, pos, torch::tensor({5, 9}, torch::kInt64));
  torch::Tensor changed = words.clone();
  changed[0][7] = (words[0][7].item<int64_t>() + 1) % 20;  // beyond caption 0's 5 tokens
  EXPECT_LT((model->text_embedding(changed, pos, torch::tensor({5, 9}, torch::kInt64))[0] - text[0]).abs().max().item<double>(), 1e-6);
}

TEST(Evaluator, MatchingLossOnAKnownCase) {
  const torch::Tensor text = torch::tensor({{0.0, 0.0}, {3.0, 4.0}});
  // Matching pairs at distance 0; each text 5 away from the other motion: (10 - 5)^2 = 25.
  EXPECT_NEAR(matching_loss(text, text.clone(), 1).item<double>(), 25.0, 1e-4);
  // Motions 1 away from their texts: positive terms 1; text 0 vs motion 1, text 1 vs motion 0.
  const torch::Tensor motion = torch::tensor({{1.0, 0.0}, {3.0, 5.0}});
  const double d01 = std::sqrt(9.0 + 25.0), d10 = std::sqrt(4.0 + 16.0);
  const double expected = 1.0 + 0.5 * (std::pow(10 - d01, 2) + std::pow(10 - d10, 2));
  EXPECT_NEAR(matching_loss(text, motion, 1).item<double>(), expected, 1e-4);
}

// A torch.save-style file with finest.tar's structure: a dict of three state dicts and
// other entries, written by torch::pickle_save (readable by Python's torch.load too).
void save_finest_like(Evaluator& model, const std::filesystem::path& path, const std::string& drop = "") {
  c10::impl::GenericDict top(c10::StringType::get(), c10::AnyType::get());
  for (const auto& [key, module] : {std::pair<std::string, std::shared_ptr<torch::nn::Module>>{"text_encoder", model->text_encoder.ptr()},
                                    {"motion_encoder", model->motion_encoder.ptr()},
                                    {"movement_encoder", model->movement_encoder.ptr()}}) {
    c10::Dict<std::string, torch::Tensor> state;
    for (const auto& p : module->named_parameters())
      if (key + "." + p.key() != drop) state.insert(p.key(), p.value().detach().clone());
    top.insert(key, state);
  }
  top.insert("epoch", int64_t{49});
  const std::vector<char> bytes = torch::pickle_save(top);
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(T2mWeights, ImportsTheThreeStateDictsByName) {
  test::ScratchDir dir("finest");
  Evaluator source(small());
  save_finest_like(source, dir / "finest.tar");
  Evaluator target(small());
  load_t2m_weights(dir / "finest.tar", target);
  source->eval();
  target->eval();
  torch::NoGradGuard no_grad;
  const torch::Tensor motion = torch::randn({2, 16, 263});
  EXPECT_TRUE(target->motion_embedding(motion, torch::tensor({16, 12}, torch::kInt64))
                  .equal(source->motion_embedding(motion, torch::tensor({16, 12}, torch::kInt64))));

  save_finest_like(source, dir / "missing.tar", "motion_encoder.gru.weight_hh_l0");
  try {
    load_t2m_weights(dir / "missing.tar", target);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("missing tensor 'motion_encoder.gru.weight_hh_l0'"), std::string::npos) << e.what();
  }
  Evaluator wider(small().embedding_dim(7));
  EXPECT_THROW(load_t2m_weights(dir / "finest.tar", wider), DataError);
  std::ofstream(dir / "junk.tar") << "junk";
  try {
    load_t2m_weights(dir / "junk.tar", target);
    FAIL() << "junk accepted";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("junk.tar: not a torch.save file"), std::string::npos) << e.what();
  }
}

// The layout the official trainer writes (state dicts as OrderedDicts with _metadata, the
// optimisers' state dicts, epoch, iter), made by Python's own torch.save
// (scripts/make_t2m_fixture.py); every tensor arrives with the value Python saved.
TEST(T2mWeights, LoadsTheOfficialTrainerLayoutWrittenByTorchSave) {
  const std::filesystem::path fixtures = test::source_dir() / "tests" / "fixtures";
  Evaluator model(small());
  load_t2m_weights(fixtures / "t2m_finest_small.tar", model);
  std::ifstream file(fixtures / "t2m_finest_small.json");
  const nlohmann::json expected = nlohmann::json::parse(file);
  size_t checked = 0;
  for (const auto& p : model->named_parameters()) {
    if (p.key().rfind("word_embedding", 0) == 0) continue;  // not part of finest.tar: GloVe rows
    ASSERT_TRUE(expected.contains(p.key())) << p.key();
    const auto& e = expected[p.key()];
    EXPECT_EQ(p.value().sizes().vec(), e["shape"].get<std::vector<int64_t>>()) << p.key();
    EXPECT_NEAR(p.value().to(torch::kFloat64).sum().item<double>(), e["sum"].get<double>(), 1e-5) << p.key();
    EXPECT_EQ(p.value().flatten()[0].item<float>(), static_cast<float>(e["first"].get<double>())) << p.key();
    ++checked;
  }
  EXPECT_EQ(checked, expected.size());
}

// What the torch.save reader refuses: a pickle that would run code, and a truncated one.
TEST(T2mWeights, ForeignOrDamagedArchivesAreDataErrors) {
  const std::string foreign = std::string("\x80\x02") + "cos\nsystem\n" + "X\x02\x00\x00\x00ls" + "\x85R.";
  try {
    parse_pickle(foreign, "evil.pkl", PickleKind::kTorchSave);
    FAIL() << "os.system accepted";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("'os.system' is not a state-dict value"), std::string::npos) << e.what();
  }
  // The plain-data reader (GloVe pickles) still refuses every global.
  EXPECT_THROW(parse_pickle("\x80\x02" "ccollections\nOrderedDict\n)R.", "plain.pkl"), DataError);
  EXPECT_TRUE(parse_pickle("\x80\x02" "ccollections\nOrderedDict\n)R.", "od.pkl", PickleKind::kTorchSave)
                  .is<PyValue::Dict>());
  test::ScratchDir dir("finest_damaged");
  const std::string bytes = ms::read_file(test::source_dir() / "tests" / "fixtures" / "t2m_finest_small.tar");
  std::ofstream(dir / "cut.tar", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  Evaluator model(small());
  EXPECT_THROW(load_t2m_weights(dir / "cut.tar", model), DataError);
}

}  // namespace
}  // namespace ms::eval
