// Paraphrased captions of every family and their HumanML3D token strings
// (`word/POS`, lemmatised, spaCy-style universal POS tags), from a small lexicon
// that covers exactly the caption vocabulary.
#pragma once
#include <string>
#include <vector>

#include "src/synth/families.h"

namespace ms::synth {

// At least four paraphrases per family, each a sentence ending with a period.
const std::vector<std::string>& captions(Family family);

// The tokens of a caption: words lower-cased, punctuation dropped, each looked up in
// the lexicon as `lemma/POS`. A word missing from the lexicon is a
// std::invalid_argument naming it.
std::vector<std::string> tag_caption(const std::string& caption);

// One line of texts/<id>.txt describing the whole clip: `caption#tokens#0.0#0.0`.
std::string caption_line(const std::string& caption);

}  // namespace ms::synth
