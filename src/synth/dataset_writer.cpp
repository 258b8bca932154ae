#include "src/synth/dataset_writer.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <vector>

#include "src/data/statistics.h"
#include "src/synth/captions.h"
#include "src/synth/generator.h"
#include "src/util/error.h"
#include "src/util/files.h"
#include "src/util/npy.h"

namespace ms::synth {

namespace {

namespace fsys = std::filesystem;
using nlohmann::json;

// Independent random streams of one dataset seed.
constexpr uint64_t kClipStream = 1;
constexpr uint64_t kSequenceStream = 2;
constexpr uint64_t kAnnotationStream = 3;

const char* const kSplits[] = {"train", "val", "test"};
constexpr const char* kManifest = "synth.json";

std::string clip_id(int index) {
  char id[16];
  std::snprintf(id, sizeof id, "%06d", index);
  return id;
}

void prepare_output(const fsys::path& out) {
  if (fsys::exists(out) && !fsys::is_directory(out))
    throw UsageError("--out " + out.string() + " exists and is not a directory");
  if (!fsys::exists(out) || fsys::is_empty(out)) return;
  if (!fsys::exists(out / kManifest))
    throw UsageError("--out " + out.string() + " is not empty and holds no " + kManifest +
                     ": refusing to write a synthetic dataset into it");
  // A previous synthetic dataset: clear what it wrote, so no stale clip outlives a
  // smaller rerun.
  for (const char* folder : {"new_joint_vecs", "new_joints", "texts", "sequences"}) fsys::remove_all(out / folder);
}

void write_features(const fsys::path& path, const motion::FeatureMatrix& features) {
  write_npy<float>(path, {features.rows(), motion::kFeatureDim}, features.data());
}

void write_lines(const fsys::path& path, const std::vector<std::string>& lines) {
  write_file_atomic(path, [&](std::ostream& out) {
    for (const auto& line : lines) out << line << '\n';
  });
}

void write_json(const fsys::path& path, const json& value) {
  write_file_atomic(path, [&](std::ostream& out) { out << value.dump(1) << '\n'; });
}

// A random version-4 UUID string, the form of BABEL's babel_lid and seg_id.
std::string uuid(Random& random) {
  const uint64_t high = (random.bits() & 0xFFFFFFFFFFFF0FFFull) | 0x4000ull;
  const uint64_t low = (random.bits() & 0x3FFFFFFFFFFFFFFFull) | 0x8000000000000000ull;
  char text[40];
  std::snprintf(text, sizeof text, "%08x-%04x-%04x-%04x-%012llx", static_cast<unsigned>(high >> 32),
                static_cast<unsigned>((high >> 16) & 0xFFFF), static_cast<unsigned>(high & 0xFFFF),
                static_cast<unsigned>(low >> 48), static_cast<unsigned long long>(low & 0xFFFFFFFFFFFFull));
  return text;
}

std::string without_final_period(std::string text) {
  if (!text.empty() && text.back() == '.') text.pop_back();
  return text;
}

// One sequence as a BABEL v1.0 entry: seq_ann lists each action once, frame_ann
// every segment with its times; raw_label is the caption, proc_label the caption
// without punctuation (BABEL's processed form is what loaders feed to text encoders).
json babel_entry(int sid, const GeneratedSequence& sequence, Random& random) {
  json frame_labels = json::array(), sequence_labels = json::array();
  std::vector<std::string> listed;
  for (const Segment& segment : sequence.segments) {
    const json label = {{"raw_label", segment.caption},
                        {"proc_label", without_final_period(segment.caption)},
                        {"seg_id", uuid(random)},
                        {"act_cat", json::array({info(segment.family).action_category})}};
    json timed = label;
    timed["start_t"] = segment.start_frame / motion::kFps;
    timed["end_t"] = segment.end_frame / motion::kFps;
    frame_labels.push_back(timed);
    if (std::find(listed.begin(), listed.end(), segment.caption) == listed.end()) {
      listed.push_back(segment.caption);
      sequence_labels.push_back(label);
    }
  }
  const bool multiple = sequence.segments.size() > 1;
  return {{"babel_sid", sid},
          {"url", ""},
          {"feat_p", "features/" + std::to_string(sid) + ".npy"},
          {"dur", sequence.motion.features.rows() / motion::kFps},
          {"seq_ann", {{"babel_lid", uuid(random)}, {"anntr_id", "synthetic"}, {"mul_act", multiple},
                       {"labels", sequence_labels}}},
          {"frame_ann", {{"babel_lid", uuid(random)}, {"anntr_id", "synthetic"}, {"mul_act", multiple},
                         {"labels", frame_labels}}}};
}

}  // namespace

uint64_t clip_seed(uint64_t dataset_seed, int index) {
  return derive_seed(dataset_seed, kClipStream, static_cast<uint64_t>(index));
}

uint64_t sequence_seed(uint64_t dataset_seed, int index) {
  return derive_seed(dataset_seed, kSequenceStream, static_cast<uint64_t>(index));
}

std::string split_of(int index, int cycle) {
  // 8/1/1 per ten instances of a family, with val and test early in each ten so that
  // small datasets (a few instances per family) still have both.
  const int rank = (index / cycle) % 10;
  return rank == 2 ? "val" : rank == 5 ? "test" : "train";
}

SynthSummary write_dataset(const fsys::path& out, const SynthOptions& options) {
  if (options.clips < 1) throw UsageError("synth: need at least 1 clip, got " + std::to_string(options.clips));
  if (options.sequences < 0)
    throw UsageError("synth: the number of sequences cannot be negative, got " + std::to_string(options.sequences));
  prepare_output(out);

  SynthSummary summary;
  const int family_count = static_cast<int>(families().size());
  std::map<std::string, std::vector<std::string>> split_ids;
  std::vector<std::unique_ptr<motion::FeatureMatrix>> train_features;
  json clip_families = json::object();
  for (int i = 0; i < options.clips; ++i) {
    // Families in turn, so every split holds every family in proportion.
    const Family family = static_cast<Family>(i % family_count);
    GeneratedClip clip = generate_clip(family, clip_seed(options.seed, i));
    const std::string id = clip_id(i);
    write_features(out / "new_joint_vecs" / (id + ".npy"), clip.motion.features);
    write_npy<float>(out / "new_joints" / (id + ".npy"), {clip.motion.joints.rows(), motion::kJoints, 3},
                     clip.motion.joints.data());
    std::vector<std::string> lines;
    for (const auto& caption : clip.captions) lines.push_back(caption_line(caption));
    write_lines(out / "texts" / (id + ".txt"), lines);

    const std::string split = split_of(i, family_count);
    split_ids[split].push_back(id);
    if (split == "train") train_features.push_back(std::make_unique<motion::FeatureMatrix>(std::move(clip.motion.features)));
    clip_families[id] = info(family).name;
    summary.clips += 1;
    summary.captions += static_cast<int>(clip.captions.size());
    summary.clip_frames += static_cast<int>(clip.motion.joints.rows());
  }
  for (const char* split : kSplits) write_lines(out / (std::string(split) + ".txt"), split_ids[split]);

  // Clip 0 is always in train, so the statistics always have data.
  std::vector<const motion::FeatureMatrix*> train;
  for (const auto& features : train_features) train.push_back(features.get());
  const data::FeatureStatistics statistics = data::compute_statistics(train);
  write_npy<float>(out / "Mean.npy", {motion::kFeatureDim}, statistics.mean.data());
  write_npy<float>(out / "Std.npy", {motion::kFeatureDim}, statistics.std.data());

  std::map<std::string, json> split_entries;
  for (const char* split : kSplits) split_entries[split] = json::object();
  for (int sid = 0; sid < options.sequences; ++sid) {
    const GeneratedSequence sequence = generate_sequence(sequence_seed(options.seed, sid));
    write_features(out / "sequences" / "features" / (std::to_string(sid) + ".npy"), sequence.motion.features);
    Random annotation_random(derive_seed(options.seed, kAnnotationStream, static_cast<uint64_t>(sid)));
    split_entries[split_of(sid, 1)][std::to_string(sid)] = babel_entry(sid, sequence, annotation_random);
    summary.sequences += 1;
    summary.segments += static_cast<int>(sequence.segments.size());
    summary.sequence_frames += static_cast<int>(sequence.motion.features.rows());
  }
  for (const char* split : kSplits) write_json(out / "sequences" / (std::string(split) + ".json"), split_entries[split]);

  json family_names = json::array();
  for (const auto& f : families()) family_names.push_back(f.name);
  write_json(out / kManifest, {{"generator", "motionstream synth"},
                               {"seed", options.seed},
                               {"clips", options.clips},
                               {"sequences", options.sequences},
                               {"fps", motion::kFps},
                               {"families", family_names},
                               {"clip_families", clip_families}});
  return summary;
}

}  // namespace ms::synth
