// Every test starts from LibTorch's generator seeded with a hash of its own full name, so
// a test's random draws do not depend on which tests ran before it, on the order, or on
// hand-numbered seeds kept apart by convention. A test that needs two equal runs reseeds
// inside itself.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <string>

#include "src/util/hash.h"

namespace ms::test {
namespace {

class SeedEachTest : public ::testing::EmptyTestEventListener {
  void OnTestStart(const ::testing::TestInfo& info) override {
    const std::string name = std::string(info.test_suite_name()) + "." + info.name();
    torch::manual_seed(fnv1a64(name.data(), name.size()));
  }
};

const bool registered = [] {
  ::testing::UnitTest::GetInstance()->listeners().Append(new SeedEachTest);
  return true;
}();

}  // namespace
}  // namespace ms::test
