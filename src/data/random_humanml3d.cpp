#include "src/data/random_humanml3d.h"

#include <array>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "src/motion/skeleton.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"

namespace ms::data {
namespace fs = std::filesystem;

namespace {

struct Word {
  const char* text;
  const char* pos;
};

// Caption = subject verb [adverb] [object phrase]: enough variety for realistic
// string sizes.
constexpr std::array<Word, 4> kSubjects = {{{"person", "NOUN"}, {"man", "NOUN"}, {"woman", "NOUN"}, {"figure", "NOUN"}}};
constexpr std::array<Word, 8> kVerbs = {{{"walk", "VERB"}, {"run", "VERB"}, {"jump", "VERB"}, {"kick", "VERB"},
                                        {"wave", "VERB"}, {"turn", "VERB"}, {"crouch", "VERB"}, {"throw", "VERB"}}};
constexpr std::array<Word, 5> kAdverbs = {{{"slowly", "ADV"}, {"quickly", "ADV"}, {"forward", "ADV"},
                                          {"backwards", "ADV"}, {"around", "ADV"}}};
constexpr std::array<Word, 4> kObjects = {{{"ball", "NOUN"}, {"arm", "NOUN"}, {"leg", "NOUN"}, {"circle", "NOUN"}}};

std::string random_caption_line(std::mt19937& rng, int frames, bool sub_clip) {
  const auto pick = [&](const auto& words) { return words[rng() % words.size()]; };
  std::vector<Word> words = {{"a", "DET"}, pick(kSubjects), pick(kVerbs)};
  if (rng() % 2) words.push_back(pick(kAdverbs));
  if (rng() % 2) {
    words.push_back({"with", "ADP"});
    words.push_back({"the", "DET"});
    words.push_back(pick(kObjects));
  }
  std::string text, tokens;
  for (size_t i = 0; i < words.size(); ++i) {
    text += (i ? " " : "") + std::string(words[i].text);
    tokens += (i ? " " : "") + std::string(words[i].text) + "/" + words[i].pos;
  }
  std::string times = "0.0#0.0";
  if (sub_clip) {
    const double seconds = frames / motion::kFps;
    const double start = std::uniform_real_distribution<double>(0.0, seconds / 2)(rng);
    char buffer[64];
    std::snprintf(buffer, sizeof buffer, "%.2f#%.2f", start, seconds);
    times = buffer;
  }
  return text + "." + "#" + tokens + "#" + times;
}

std::string clip_id(int index) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "%06d", index);
  return buffer;
}

}  // namespace

RandomFolderSummary write_random_humanml3d(const fs::path& root, const RandomFolderSpec& spec) {
  if (spec.clips < 1 || spec.captions_per_clip < 1 || spec.min_frames < 2 || spec.max_frames < spec.min_frames)
    throw UsageError("random dataset: need clips >= 1, captions per clip >= 1 and 2 <= min <= max frames");
  std::mt19937 rng(spec.seed);
  std::uniform_int_distribution<int> length(spec.min_frames, spec.max_frames);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  RandomFolderSummary summary;
  std::ostringstream splits[3];  // train, val, test
  std::vector<float> features;
  for (int c = 0; c < spec.clips; ++c) {
    const std::string id = clip_id(c);
    const int frames = length(rng);
    features.resize(static_cast<size_t>(frames) * motion::kFeatureDim);
    for (float& v : features) v = noise(rng);
    write_npy(root / "new_joint_vecs" / (id + ".npy"), {frames, motion::kFeatureDim}, features.data());
    write_file_atomic(root / "texts" / (id + ".txt"), [&](std::ostream& out) {
      for (int k = 0; k < spec.captions_per_clip; ++k)
        out << random_caption_line(rng, frames, (summary.captions + k) % 10 == 9) << "\n";
    });
    const int bucket = c % 20;  // 16/20 train, 1/20 val, 3/20 test
    splits[bucket < 16 ? 0 : bucket < 17 ? 1 : 2] << id << "\n";
    summary.clips += 1;
    summary.captions += spec.captions_per_clip;
    summary.frames += frames;
  }
  const char* names[3] = {"train.txt", "val.txt", "test.txt"};
  for (int s = 0; s < 3; ++s)
    write_file_atomic(root / names[s], [&](std::ostream& out) { out << splits[s].str(); });
  const std::vector<float> zeros(motion::kFeatureDim, 0.0f), ones(motion::kFeatureDim, 1.0f);
  write_npy(root / "Mean.npy", {motion::kFeatureDim}, zeros.data());
  write_npy(root / "Std.npy", {motion::kFeatureDim}, ones.data());
  return summary;
}

}  // namespace ms::data
