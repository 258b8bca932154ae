// What a product's result goes through before it is stored: the reference path applies it
// after the product (model/nn/linear.h), a backend inside it (model/nn/backend.h).
#pragma once

namespace ms::model {

enum class Epilogue {
  kNone,
  kGelu,       // GELU with erf, torch::gelu's default
  kQuickGelu,  // x · sigmoid(1.702 x), CLIP's
};

}  // namespace ms::model
