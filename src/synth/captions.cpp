#include "src/synth/captions.h"

#include <cctype>
#include <map>
#include <stdexcept>

namespace ms::synth {

namespace {

// Paraphrases, indexed by Family. Each surface word has one meaning across all of
// them (e.g. "steps" is always the noun, "sidesteps" the verb), so that the lexicon
// below can tag without a parser.
const std::vector<std::vector<std::string>> kCaptions = {
    {"a person walks forward.", "someone strolls ahead.", "a man walks straight forward.",
     "a person takes several steps forward.", "the person walks forward at a steady pace.",
     "a woman walks ahead in a straight line."},
    {"a person walks backward.", "someone moves backwards carefully.", "a man walks backwards slowly.",
     "the person takes a few steps back.", "a woman retreats by walking backward."},
    {"a person runs forward.", "someone jogs ahead.", "a man is running quickly.", "the person runs forward fast.",
     "a woman sprints straight ahead."},
    {"a person jumps up.", "someone jumps in place.", "a man jumps up and lands.", "the person hops up and down.",
     "a woman jumps into the air."},
    {"a person turns to the left.", "someone turns left.", "a man turns around to his left.",
     "the person turns left in place.", "a woman rotates her body to the left."},
    {"a person turns to the right.", "someone turns right.", "a man turns around to his right.",
     "the person turns right in place.", "a woman rotates her body to the right."},
    {"a person waves with the right hand.", "someone raises the right hand and waves.",
     "a man waves his right hand above his head.", "the person waves hello with the right arm.",
     "a woman lifts her right arm and waves."},
    {"a person waves with the left hand.", "someone raises the left hand and waves.",
     "a man waves his left hand above his head.", "the person waves hello with the left arm.",
     "a woman lifts her left arm and waves."},
    {"a person raises both arms.", "someone lifts both arms over the head.", "a man raises his arms up and lowers them.",
     "the person puts both hands up in the air.", "a woman lifts both arms above her head."},
    {"a person kicks with the left leg.", "someone kicks forward with the left foot.",
     "a man does a kick with his left leg.", "the person kicks out the left foot.",
     "a woman lifts her left leg and kicks."},
    {"a person kicks with the right leg.", "someone kicks forward with the right foot.",
     "a man does a kick with his right leg.", "the person kicks out the right foot.",
     "a woman lifts her right leg and kicks."},
    {"a person squats down.", "someone does a squat.", "a man squats and stands back up.",
     "the person bends the knees and squats.", "a woman crouches down and rises."},
    {"a person sits down and stands up.", "someone sits down on a chair and gets up.",
     "a man sits down then stands back up.", "the person takes a seat and rises again.",
     "a woman sits for a moment and then stands."},
    {"a person spins around.", "someone turns around in a full circle.", "a man spins in place.",
     "the person twirls around once.", "a woman does a full turn."},
    {"a person stands still.", "someone stands in place.", "a man is standing and waiting.",
     "the person stands idle and looks around.", "a woman stays standing."},
    {"a person sidesteps to the left.", "someone takes side steps to the left.", "a man shuffles sideways to the left.",
     "the person moves sideways to the left.", "a woman walks sideways to her left."},
    {"a person sidesteps to the right.", "someone takes side steps to the right.",
     "a man shuffles sideways to the right.", "the person moves sideways to the right.",
     "a woman walks sideways to her right."},
};

struct LexiconEntry {
  std::string lemma;
  std::string tag;
  // A few words change part of speech with their neighbours, as spaCy tags them:
  // "left hand" (ADJ), "to the left" (NOUN), "turns left" (ADV).
  std::string tag_before_noun = {};
  std::string tag_after_determiner = {};
};

const std::map<std::string, LexiconEntry>& lexicon() {
  static const std::map<std::string, LexiconEntry> kLexicon = {
      // determiners, pronouns, conjunctions, auxiliaries, interjections
      {"a", {"a", "DET"}}, {"the", {"the", "DET"}}, {"his", {"his", "DET"}}, {"her", {"her", "DET"}},
      {"both", {"both", "DET"}}, {"someone", {"someone", "PRON"}}, {"them", {"they", "PRON"}},
      {"and", {"and", "CCONJ"}}, {"is", {"is", "AUX"}}, {"hello", {"hello", "INTJ"}},
      // adpositions and particles
      {"to", {"to", "ADP"}}, {"with", {"with", "ADP"}}, {"in", {"in", "ADP"}}, {"into", {"into", "ADP"}},
      {"on", {"on", "ADP"}}, {"at", {"at", "ADP"}}, {"by", {"by", "ADP"}}, {"for", {"for", "ADP"}},
      {"over", {"over", "ADP"}}, {"above", {"above", "ADP"}}, {"up", {"up", "ADP"}}, {"down", {"down", "ADP"}},
      {"out", {"out", "ADP"}},
      // adverbs
      {"forward", {"forward", "ADV"}}, {"ahead", {"ahead", "ADV"}}, {"backward", {"backward", "ADV"}},
      {"backwards", {"backwards", "ADV"}}, {"back", {"back", "ADV"}}, {"around", {"around", "ADV"}},
      {"sideways", {"sideways", "ADV"}}, {"slowly", {"slowly", "ADV"}}, {"quickly", {"quickly", "ADV"}},
      {"fast", {"fast", "ADV"}}, {"carefully", {"carefully", "ADV"}}, {"still", {"still", "ADV"}},
      {"then", {"then", "ADV"}}, {"again", {"again", "ADV"}}, {"once", {"once", "ADV"}},
      {"straight", {"straight", "ADV", "ADJ"}},
      {"left", {"left", "ADV", "ADJ", "NOUN"}}, {"right", {"right", "ADV", "ADJ", "NOUN"}},
      // adjectives
      {"several", {"several", "ADJ"}}, {"few", {"few", "ADJ"}}, {"steady", {"steady", "ADJ"}},
      {"full", {"full", "ADJ"}}, {"idle", {"idle", "ADJ"}},
      // nouns
      {"person", {"person", "NOUN"}}, {"man", {"man", "NOUN"}}, {"woman", {"woman", "NOUN"}},
      {"steps", {"step", "NOUN"}}, {"pace", {"pace", "NOUN"}}, {"line", {"line", "NOUN"}},
      {"place", {"place", "NOUN"}}, {"air", {"air", "NOUN"}}, {"body", {"body", "NOUN"}},
      {"hand", {"hand", "NOUN"}}, {"hands", {"hand", "NOUN"}}, {"arm", {"arm", "NOUN"}},
      {"arms", {"arm", "NOUN"}}, {"head", {"head", "NOUN"}}, {"leg", {"leg", "NOUN"}},
      {"foot", {"foot", "NOUN"}}, {"knees", {"knee", "NOUN"}}, {"kick", {"kick", "NOUN"}},
      {"squat", {"squat", "NOUN"}}, {"chair", {"chair", "NOUN"}}, {"seat", {"seat", "NOUN"}},
      {"moment", {"moment", "NOUN"}}, {"circle", {"circle", "NOUN"}}, {"turn", {"turn", "NOUN"}},
      {"side", {"side", "NOUN"}},
      // verbs
      {"walks", {"walk", "VERB"}}, {"walking", {"walk", "VERB"}}, {"strolls", {"stroll", "VERB"}},
      {"takes", {"take", "VERB"}}, {"moves", {"move", "VERB"}}, {"retreats", {"retreat", "VERB"}},
      {"runs", {"run", "VERB"}}, {"running", {"run", "VERB"}}, {"jogs", {"jog", "VERB"}},
      {"sprints", {"sprint", "VERB"}}, {"jumps", {"jump", "VERB"}}, {"lands", {"land", "VERB"}},
      {"hops", {"hop", "VERB"}}, {"turns", {"turn", "VERB"}}, {"rotates", {"rotate", "VERB"}},
      {"waves", {"wave", "VERB"}}, {"raises", {"raise", "VERB"}}, {"lifts", {"lift", "VERB"}},
      {"lowers", {"lower", "VERB"}}, {"puts", {"put", "VERB"}}, {"kicks", {"kick", "VERB"}},
      {"does", {"do", "VERB"}}, {"squats", {"squat", "VERB"}}, {"bends", {"bend", "VERB"}},
      {"crouches", {"crouch", "VERB"}}, {"rises", {"rise", "VERB"}}, {"sits", {"sit", "VERB"}},
      {"gets", {"get", "VERB"}}, {"stands", {"stand", "VERB"}}, {"standing", {"stand", "VERB"}},
      {"spins", {"spin", "VERB"}}, {"twirls", {"twirl", "VERB"}}, {"looks", {"look", "VERB"}},
      {"stays", {"stay", "VERB"}}, {"waiting", {"wait", "VERB"}}, {"sidesteps", {"sidestep", "VERB"}},
      {"shuffles", {"shuffle", "VERB"}},
  };
  return kLexicon;
}

std::vector<std::string> words_of(const std::string& caption) {
  std::vector<std::string> words;
  std::string word;
  for (char c : caption) {
    if (std::isalpha(static_cast<unsigned char>(c))) {
      word += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (!word.empty()) {
      words.push_back(word);
      word.clear();
    }
  }
  if (!word.empty()) words.push_back(word);
  return words;
}

const LexiconEntry& lookup(const std::string& word, const std::string& caption) {
  const auto it = lexicon().find(word);
  if (it == lexicon().end())
    throw std::invalid_argument("caption lexicon has no entry for '" + word + "' (in \"" + caption + "\")");
  return it->second;
}

}  // namespace

const std::vector<std::string>& captions(Family family) { return kCaptions.at(static_cast<size_t>(family)); }

std::vector<std::string> tag_caption(const std::string& caption) {
  const std::vector<std::string> words = words_of(caption);
  std::vector<std::string> tokens;
  for (size_t i = 0; i < words.size(); ++i) {
    const LexiconEntry& entry = lookup(words[i], caption);
    std::string tag = entry.tag;
    if (!entry.tag_before_noun.empty() && i + 1 < words.size() && lookup(words[i + 1], caption).tag == "NOUN")
      tag = entry.tag_before_noun;
    else if (!entry.tag_after_determiner.empty() && i > 0 && lookup(words[i - 1], caption).tag == "DET")
      tag = entry.tag_after_determiner;
    tokens.push_back(entry.lemma + "/" + tag);
  }
  return tokens;
}

std::string caption_line(const std::string& caption) {
  std::string line = caption + "#";
  const std::vector<std::string> tokens = tag_caption(caption);
  for (size_t i = 0; i < tokens.size(); ++i) line += (i ? " " : "") + tokens[i];
  return line + "#0.0#0.0";
}

}  // namespace ms::synth
