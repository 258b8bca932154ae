// Options of the text encoder every transformer stage conditions on (paper §3.2 and §4.1.3:
// CLIP's ViT-B/32 text encoder, frozen as in MoMask; the small encoder is the same architecture at smaller sizes). Each
// default is written here once; src/config binds them to the `text.*` keys.
#pragma once
#include <cstdint>
#include <string>

namespace ms::text {

struct TextEncoderOptions {
  std::string encoder = "clip";  // clip | small
  std::string clip_weights;      // OpenAI's ViT-B-32.pt (encoder: clip)
  std::string merges;            // CLIP's BPE merges file (clip: required; small: "" = word vocabulary)
  int64_t context_length = 77;   // text tokens, start and end included
  // The small encoder's sizes.
  int64_t width = 256, layers = 4, heads = 4, embed_dim = 256;
  bool trainable = false;  // small encoder trained jointly with each transformer
  bool cache = true;       // frozen encoder: compute each caption's features once
};

}  // namespace ms::text
