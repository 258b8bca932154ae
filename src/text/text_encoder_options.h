// Options of the text encoder every transformer stage conditions on (paper §3.2 and §4.1.3:
// CLIP's ViT-B/32 text encoder, frozen as in MoMask; the small encoder is the same architecture at smaller sizes). Each
// default is written here once; declare() gives them their `text.*` keys.
#pragma once
#include <cstdint>
#include <string>

#include "src/util/option_declarations.h"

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

  void declare(const OptionDeclarations& d) {
    d.add("encoder", &encoder,
          "Text encoder: clip (frozen ViT-B/32 text tower) or small (the same architecture, smaller).",
          {{}, {}, {"clip", "small"}});
    d.add("clip_weights", &clip_weights, "OpenAI's ViT-B-32.pt (TorchScript archive); required by text.encoder=clip.");
    d.add("merges", &merges,
          "CLIP's bpe_simple_vocab_16e6.txt.gz; required by clip; small: empty = a word vocabulary "
          "built from the training captions.");
    d.add("context_length", &context_length, "Text tokens, start and end included.", {{3}, {}});
    d.add("width", &width, "Small encoder: width of its transformer.", {{8}, {}});
    d.add("layers", &layers, "Small encoder: transformer layers.", {{1}, {}});
    d.add("heads", &heads, "Small encoder: attention heads (must divide text.width).", {{1}, {}});
    d.add("embed_dim", &embed_dim, "Small encoder: size of the pooled text feature.", {{1}, {}});
    d.add("trainable", &trainable, "Small encoder: train it jointly with each transformer (CLIP is always frozen).");
    d.add("cache", &cache, "Frozen encoder: compute every caption's features once into RUN_DIR/text/features.h5.");
  }
};

}  // namespace ms::text
