// train/fused_adamw.h: the same parameters, moments and step counts as LibTorch's AdamW
// over several steps (weight decay, two groups, a changed rate, a parameter without a
// gradient), archives that either optimizer reads, and AdamW's own step where it cannot fuse.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <sstream>

#include "src/util/libtorch_compat.h"
#include "train/fused_adamw.h"

namespace ms::train {
namespace {

using torch::optim::AdamWOptions;
using torch::optim::AdamWParamState;

// Parameters of a few shapes (one large enough to split across threads) and their copies.
struct Twins {
  std::vector<torch::Tensor> a, b;
  Twins() {
    torch::manual_seed(5);
    for (const auto& shape : std::vector<std::vector<int64_t>>{{70000}, {33, 17}, {5}, {4, 3}}) {
      a.push_back(torch::randn(shape).set_requires_grad(true));
      b.push_back(a.back().detach().clone().set_requires_grad(true));
    }
  }
  // The same random gradients on both, except the last parameter, which gets none.
  void give_gradients(int64_t seed) {
    torch::manual_seed(seed);
    for (size_t i = 0; i + 1 < a.size(); ++i) {
      const torch::Tensor g = torch::randn_like(a[i]) * (1.0 + static_cast<double>(i));
      a[i].mutable_grad() = g.clone();
      b[i].mutable_grad() = g.clone();
    }
  }
};

std::vector<torch::optim::OptimizerParamGroup> two_groups(const std::vector<torch::Tensor>& p) {
  std::vector<torch::optim::OptimizerParamGroup> groups;
  groups.emplace_back(std::vector<torch::Tensor>{p[0], p[1]},
                      std::make_unique<AdamWOptions>(AdamWOptions(3e-3).weight_decay(0.1)));
  groups.emplace_back(std::vector<torch::Tensor>{p[2], p[3]},
                      std::make_unique<AdamWOptions>(AdamWOptions(1e-2).betas({0.8, 0.99})));
  return groups;
}

const AdamWParamState& state_of(const torch::optim::Optimizer& o, const torch::Tensor& p) {
  return static_cast<const AdamWParamState&>(*o.state().at(compat::optimizer_state_key(p)));
}

double relative_difference(const torch::Tensor& x, const torch::Tensor& y) {
  return ((x - y).abs().max() / y.abs().max().clamp_min(1e-30)).item<double>();
}

void expect_same_optimizers(const torch::optim::Optimizer& stock, const Twins& t, const torch::optim::Optimizer& fused,
                            double tolerance) {
  for (size_t i = 0; i < t.a.size(); ++i) {
    EXPECT_LE(relative_difference(t.b[i], t.a[i]), tolerance) << "parameter " << i;
    const bool has_state = stock.state().count(compat::optimizer_state_key(t.a[i])) > 0;
    ASSERT_EQ(fused.state().count(compat::optimizer_state_key(t.b[i])) > 0, has_state) << i;
    if (!has_state) continue;
    const AdamWParamState &s = state_of(stock, t.a[i]), &f = state_of(fused, t.b[i]);
    EXPECT_EQ(f.step(), s.step()) << i;
    EXPECT_LE(relative_difference(f.exp_avg(), s.exp_avg()), tolerance) << "first moment " << i;
    EXPECT_LE(relative_difference(f.exp_avg_sq(), s.exp_avg_sq()), tolerance) << "second moment " << i;
  }
}

TEST(FusedAdamW, MatchesLibTorchsAdamWStepByStep) {
  Twins t;
  const std::vector<torch::Tensor> start = {t.a[0].detach().clone(), t.a[3].detach().clone()};
  torch::optim::AdamW stock(two_groups(t.a));
  FusedAdamW fused(two_groups(t.b));
  for (int64_t step = 1; step <= 6; ++step) {
    if (step == 4)  // the trainer's schedule changes the rate between steps
      for (auto* o : std::vector<torch::optim::Optimizer*>{&stock, &fused})
        static_cast<AdamWOptions&>(o->param_groups()[0].options()).lr(1e-3);
    t.give_gradients(100 + step);
    const uint32_t version = t.b[0]._version();
    stock.step();
    fused.step();
    EXPECT_GT(t.b[0]._version(), version);  // changed in place, as AdamW's operations say
  }
  // Within 1e-6 of each tensor's largest value (float32 roundings apart): a wrong bias
  // correction, decay or order of moments is off by far more.
  expect_same_optimizers(stock, t, fused, 1e-6);
  EXPECT_GT((t.b[0] - start[0]).abs().max().item<double>(), 1e-3);  // it did move
  EXPECT_TRUE(torch::equal(t.b[3], start[1]));                      // no gradient: untouched
}

TEST(FusedAdamW, ArchivesMoveBetweenTheTwoOptimizers) {
  Twins t;
  FusedAdamW fused(two_groups(t.b));
  for (int64_t step = 1; step <= 3; ++step) {
    t.give_gradients(200 + step);
    fused.step();
  }
  std::stringstream archive;
  {
    torch::serialize::OutputArchive out;
    fused.save(out);
    out.save_to(archive);
  }
  for (size_t i = 0; i < t.a.size(); ++i) t.a[i].detach().copy_(t.b[i].detach());
  torch::optim::AdamW stock(two_groups(t.a));
  torch::serialize::InputArchive in;
  in.load_from(archive);
  stock.load(in);
  expect_same_optimizers(stock, t, fused, 0.0);  // the loaded state is the saved one
  t.give_gradients(204);
  stock.step();
  fused.step();
  expect_same_optimizers(stock, t, fused, 1e-6);
  EXPECT_EQ(state_of(stock, t.a[0]).step(), 4);
}

TEST(FusedAdamW, RunsTheClosureBeforeReadingTheGradients) {
  Twins t;
  torch::optim::AdamW stock(two_groups(t.a));
  FusedAdamW fused(two_groups(t.b));
  // The closure computes the gradients, as LBFGS-style callers do: none exist before it.
  const auto closure_of = [](const std::vector<torch::Tensor>& p) {
    return [&p] {
      torch::Tensor loss = torch::zeros({});
      for (size_t i = 0; i + 1 < p.size(); ++i) {
        if (p[i].grad().defined()) p[i].mutable_grad().zero_();
        loss = loss + (p[i] * p[i]).sum() * (1.0 + static_cast<double>(i));
      }
      loss.backward();
      return loss;
    };
  };
  for (int64_t step = 1; step <= 3; ++step) {
    const torch::Tensor a = stock.step(closure_of(t.a)), b = fused.step(closure_of(t.b));
    EXPECT_NEAR(b.item<double>(), a.item<double>(), 1e-6 * std::abs(a.item<double>())) << step;
  }
  expect_same_optimizers(stock, t, fused, 1e-6);
  EXPECT_EQ(state_of(fused, t.b[0]).step(), 3);
}

TEST(FusedAdamW, AmsGradRunsAdamWsOwnStep) {
  Twins t;
  const auto amsgrad = [](const std::vector<torch::Tensor>& p) {
    return std::vector<torch::optim::OptimizerParamGroup>{
        torch::optim::OptimizerParamGroup(p, std::make_unique<AdamWOptions>(AdamWOptions(1e-2).amsgrad(true)))};
  };
  torch::optim::AdamW stock(amsgrad(t.a));
  FusedAdamW fused(amsgrad(t.b));
  for (int64_t step = 1; step <= 3; ++step) {
    t.give_gradients(300 + step);
    stock.step();
    fused.step();
  }
  expect_same_optimizers(stock, t, fused, 0.0);  // bit for bit: the same code ran
  EXPECT_TRUE(state_of(fused, t.b[0]).max_exp_avg_sq().defined());
}

}  // namespace
}  // namespace ms::train
