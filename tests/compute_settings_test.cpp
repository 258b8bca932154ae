#include "src/util/compute_settings.h"

#include <torch/torch.h>

#include "src/util/error.h"
#include "tests/test_support.h"

namespace ms {
namespace {

TEST(ComputeSettings, ResolvesDeviceSpecs) {
  EXPECT_EQ(resolve_device("cpu"), c10::Device(c10::kCPU));
  const bool cuda = torch::cuda::is_available();
  EXPECT_EQ(resolve_device("auto").is_cuda(), cuda);
  if (!cuda) {
    EXPECT_THROW(resolve_device("cuda"), UsageError);
    EXPECT_THROW(resolve_device("cuda:0"), UsageError);
  } else {
    EXPECT_EQ(resolve_device("cuda:0"), c10::Device(c10::kCUDA, 0));
  }
  EXPECT_THROW(resolve_device("gpu"), UsageError);
}

TEST(ComputeSettings, ConfiguresThreadsAndSeeds) {
  configure_threads(1);
  EXPECT_EQ(torch::get_num_threads(), 1);
  seed_everything(5);
  auto a = torch::rand({4});
  seed_everything(5);
  EXPECT_TRUE(torch::equal(a, torch::rand({4})));
}

}  // namespace
}  // namespace ms
