// The suite runs on `kernels: auto`, the default every command applies (CommandContext):
// the kernel backend where this build and CPU have it. Tests of the reference path choose
// it themselves (kernel_choice_test.cpp's KernelsScope).
#include <gtest/gtest.h>

#include "src/kernels/kernel_choice.h"

namespace {

class KernelsAuto : public ::testing::Environment {
 public:
  void SetUp() override { ms::kernels::use_kernels(ms::kernels::Kernels::kAuto); }
};

[[maybe_unused]] const ::testing::Environment* const kKernelsAuto = ::testing::AddGlobalTestEnvironment(new KernelsAuto);

}  // namespace
