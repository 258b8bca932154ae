// `bench eval`'s measurement: the whole text-to-motion protocol (`eval t2m`, generation
// included) on a random test split of HumanML3D's size, scored with paper-size models at
// random weights, both the generator and the evaluator. The work does not depend on the
// weights' values, so this is what scoring a trained run costs; against the compute bound
// of its generation.
#pragma once
#include <c10/core/Device.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>

#include "train/run_config.h"

namespace ms::bench {

constexpr int kHumanMl3dTestMotions = 4384;  // HumanML3D's test.txt, mirrored motions included

struct EvalBenchmarkOptions {
  int motions = kHumanMl3dTestMotions;
  int64_t repeats = 0;   // 0 or less: the config's eval.repeats
  std::string profile;   // LibTorch's operator profile of the protocol; "" for none
};

// Writes the random split and the evaluator's vocabulary below `scratch`, runs the
// protocol with `c`'s sizes on `device` in `c.precision` (already fitted to the device)
// on the threads the caller set, and returns its time, split into the evaluator's and
// the generation's, with the compute bound: the JSON `bench eval` prints.
nlohmann::json benchmark_eval(train::RunConfig c, const c10::Device& device, const EvalBenchmarkOptions& options,
                              const std::filesystem::path& scratch);

}  // namespace ms::bench
