// The numeric precision of the models' forward passes (model/nn/precision.h runs it).
#pragma once
#include <string>
#include <utility>
#include <vector>

namespace ms::model {

enum class Precision { kFloat32, kBFloat16 };
// The names configs use.
inline const std::vector<std::pair<std::string, Precision>> kPrecisions = {{"float32", Precision::kFloat32},
                                                                            {"bfloat16", Precision::kBFloat16}};

}  // namespace ms::model
