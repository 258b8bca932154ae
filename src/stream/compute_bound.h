// The compute bound of streaming: the floating-point work from an instruction to its
// first frame, counted from the model sizes (`motionstream bench stream` reports latency
// against it divided by runtime::matmul_gflops).
#pragma once
#include <cstdint>

#include "src/pipeline/text_to_motion.h"

namespace ms::stream {

// Multiply-adds of `generator`'s work from an instruction to its first frame: the text
// encoder on `text_tokens` real tokens, the mask transformer's iterations and the residual
// passes (conditional + unconditional rows) over `memory` + `tokens` tokens, the first
// decoded chunk of `chunk_tokens` tokens.
double first_frame_macs(int64_t text_tokens, int64_t tokens, int64_t memory, pipeline::TextToMotion& generator,
                        int64_t chunk_tokens);

}  // namespace ms::stream
