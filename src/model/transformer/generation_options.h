// Decoding settings of text-to-motion generation (paper §3.2-3.3, after MoMask). Each
// default is written here once; src/config binds them to the `generate.*` keys.
#pragma once
#include <cstdint>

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
};

}  // namespace ms::model
