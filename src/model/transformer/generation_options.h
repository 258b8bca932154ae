// Decoding settings of text-to-motion generation (paper §3.2-3.3, after MoMask). Each
// default is written here once; declare() gives them their `generate.*` keys.
#pragma once
#include <cstdint>

#include "src/util/option_declarations.h"

namespace ms::model {

struct SamplingOptions {
  double temperature = 1.0;
  double top_k_fraction = 0.1;  // keep the top 10 % of logits (0 = no filtering)
  bool gumbel = true;           // Gumbel-max sampling; false = multinomial over the softmax
};

struct GenerationOptions {
  int64_t iterations = 10;         // M: the mask transformer's decoding iterations
  double mask_guidance = 4.0;      // classifier-free guidance scale of the mask transformer
  double residual_guidance = 5.0;  // and of the residual transformer
  SamplingOptions sampling;        // both transformers sample alike
  // Memory tokens (the end of the motion so far) a new segment continues from; the
  // transformers are trained with up to this many.
  int64_t memory_tokens = 8;

  void declare(const OptionDeclarations& d) {
    d.add("iterations", &iterations, "Mask-transformer decoding iterations M.", {{1}, {}});
    d.add("mask_guidance", &mask_guidance,
          "Classifier-free guidance scale of the mask transformer (1 = conditional only).", {{0.0}, {}});
    d.add("residual_guidance", &residual_guidance, "Classifier-free guidance scale of the residual transformer.",
          {{0.0}, {}});
    d.add("temperature", &sampling.temperature, "Sampling temperature.", {{0.0}, {}});
    d.add("top_k_fraction", &sampling.top_k_fraction,
          "Keep this fraction of the highest logits before sampling (0 = all).", {{0.0}, {1.0}});
    d.add("gumbel", &sampling.gumbel, "Gumbel-max sampling (false: multinomial).");
    d.add("memory_tokens", &memory_tokens,
          "Memory tokens (the end of the motion so far) a new segment continues from; the "
          "transformers are trained with up to this many. A multiple of mask/residual.compression.",
          {{0}, {}});
  }
};

}  // namespace ms::model
