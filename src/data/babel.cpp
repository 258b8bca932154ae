#include "src/data/babel.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <tuple>

#include "src/data/feature_file.h"
#include "src/util/error.h"

namespace ms::data {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kTransition = "transition";

int to_frame(double seconds, double fps, int frames) {
  const double frame = std::floor(seconds * fps + 0.5);
  return static_cast<int>(std::clamp(frame, 0.0, static_cast<double>(frames)));
}

// Field access with errors naming the file, the sequence and the key path.
class EntryReader {
 public:
  EntryReader(const fs::path& file, std::string sid_key) : file_(file), sid_key_(std::move(sid_key)) {}

  const json& field(const json& object, const std::string& key, const std::string& where) const {
    if (!object.is_object()) fail(where, "expected an object");
    const auto it = object.find(key);
    if (it == object.end()) fail(join(where, key), "missing");
    return *it;
  }
  double number(const json& object, const std::string& key, const std::string& where) const {
    const json& value = field(object, key, where);
    if (!value.is_number() || !std::isfinite(value.get<double>())) fail(join(where, key), "expected a number");
    return value.get<double>();
  }
  const json& labels(const json& annotation, const std::string& where) const {
    const json& value = field(annotation, "labels", where);
    if (!value.is_array()) fail(join(where, "labels"), "expected an array");
    return value;
  }
  std::string text(const json& label, const std::string& where) const {
    for (const char* key : {"proc_label", "raw_label"}) {
      const auto it = label.find(key);
      if (it != label.end() && it->is_string() && !it->get<std::string>().empty()) return it->get<std::string>();
    }
    fail(where, "no proc_label or raw_label text");
  }
  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw DataError(file_.string() + ": sequence '" + sid_key_ + "': " + key + ": " + what);
  }
  static std::string join(const std::string& where, const std::string& key) {
    return where.empty() ? key : where + "." + key;
  }

 private:
  fs::path file_;
  std::string sid_key_;
};

json parse_json_file(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw DataError(path.string() + ": cannot open");
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(path.string() + ": invalid JSON: " + e.what());
  }
}

std::optional<fs::path> find_feature_file(const fs::path& dir, int sid) {
  std::string padded = std::to_string(sid);
  if (padded.size() < 6) padded.insert(0, 6 - padded.size(), '0');
  std::error_code ec;
  for (const auto& name : {std::to_string(sid), padded})
    if (fs::is_regular_file(dir / (name + ".npy"), ec)) return dir / (name + ".npy");
  return std::nullopt;
}

std::vector<BabelLabel> frame_labels(const EntryReader& reader, const json& frame_ann, bool keep_transitions) {
  std::vector<BabelLabel> labels;
  const json& list = reader.labels(frame_ann, "frame_ann");
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string where = "frame_ann.labels[" + std::to_string(i) + "]";
    BabelLabel label{reader.text(list[i], where), reader.number(list[i], "start_t", where),
                     reader.number(list[i], "end_t", where)};
    if (keep_transitions || label.text != kTransition) labels.push_back(std::move(label));
  }
  return labels;
}

// The text of a sequence that only has seq_ann: its labels, deduplicated, joined by
// " and "; empty when it has none.
std::string sequence_text(const EntryReader& reader, const json& seq_ann, bool keep_transitions) {
  if (seq_ann.is_null()) return {};
  const json& list = reader.labels(seq_ann, "seq_ann");
  std::vector<std::string> texts;
  for (size_t i = 0; i < list.size(); ++i) {
    std::string text = reader.text(list[i], "seq_ann.labels[" + std::to_string(i) + "]");
    if ((keep_transitions || text != kTransition) && std::find(texts.begin(), texts.end(), text) == texts.end())
      texts.push_back(std::move(text));
  }
  std::string joined;
  for (const auto& text : texts) joined += (joined.empty() ? "" : " and ") + text;
  return joined;
}

}  // namespace

std::vector<TextSegment> segments_from_frame_labels(const std::vector<BabelLabel>& labels, int frames,
                                                    double fps) {
  struct Span {
    int start, end;
    size_t order;  // position in the JSON: breaks start ties
  };
  std::vector<Span> spans;
  std::vector<int> boundaries;
  for (size_t i = 0; i < labels.size(); ++i) {
    const int start = to_frame(labels[i].start_s, fps, frames);
    const int end = to_frame(labels[i].end_s, fps, frames);
    if (end <= start) continue;
    spans.push_back({start, end, i});
    boundaries.push_back(start);
    boundaries.push_back(end);
  }
  std::sort(boundaries.begin(), boundaries.end());
  boundaries.erase(std::unique(boundaries.begin(), boundaries.end()), boundaries.end());

  std::vector<TextSegment> segments;
  for (size_t b = 0; b + 1 < boundaries.size(); ++b) {
    const int from = boundaries[b], to = boundaries[b + 1];
    const Span* owner = nullptr;  // the active span that started last
    for (const auto& span : spans)
      if (span.start <= from && span.end >= to &&
          (!owner || std::tie(span.start, span.order) > std::tie(owner->start, owner->order)))
        owner = &span;
    if (!owner) continue;
    const std::string& text = labels[owner->order].text;
    if (!segments.empty() && segments.back().end_frame == from && segments.back().text == text)
      segments.back().end_frame = to;
    else
      segments.push_back({text, from, to});
  }
  return segments;
}

namespace {

BabelSource source_of(const EntryReader& reader, const json& entry) {
  const json& sid = reader.field(entry, "babel_sid", "");
  if (!sid.is_number_integer()) reader.fail("babel_sid", "expected an integer");
  const json& feat_p = reader.field(entry, "feat_p", "");
  if (!feat_p.is_string()) reader.fail("feat_p", "expected a string");
  return {sid.get<int>(), feat_p.get<std::string>()};
}

json read_sequences_object(const fs::path& annotation_json) {
  json root = parse_json_file(annotation_json);
  if (!root.is_object()) throw DataError(annotation_json.string() + ": expected a JSON object of sequences");
  return root;
}

}  // namespace

std::vector<BabelSource> read_babel_sources(const fs::path& annotation_json) {
  const json root = read_sequences_object(annotation_json);
  std::vector<BabelSource> sources;
  for (const auto& [key, entry] : root.items())
    sources.push_back(source_of(EntryReader(annotation_json, key), entry));
  return sources;
}

BabelDataset load_babel(const fs::path& annotation_json, const BabelOptions& options) {
  if (!(options.fps > 0.0)) throw UsageError("BABEL fps must be > 0, got " + std::to_string(options.fps));
  const json root = read_sequences_object(annotation_json);

  BabelDataset dataset;
  for (const auto& [key, entry] : root.items()) {
    const EntryReader reader(annotation_json, key);
    BabelSequence sequence;
    const BabelSource source = source_of(reader, entry);
    sequence.sid = source.sid;
    sequence.feat_p = source.feat_p;
    sequence.duration_s = reader.number(entry, "dur", "");
    const json& frame_ann = reader.field(entry, "frame_ann", "");
    const json& seq_ann = reader.field(entry, "seq_ann", "");
    // Labels are parsed before the features are looked for, so a malformed entry is
    // reported even when its feature file is absent.
    std::optional<std::vector<BabelLabel>> labels;
    std::string whole_text;
    if (!frame_ann.is_null()) labels = frame_labels(reader, frame_ann, options.keep_transitions);
    else whole_text = sequence_text(reader, seq_ann, options.keep_transitions);

    const auto feature_path = find_feature_file(options.features_dir, sequence.sid);
    if (!feature_path) {
      dataset.missing_features.push_back(sequence.sid);
      continue;
    }
    DataProblems problems;
    auto features = read_feature_file(*feature_path, problems);
    if (!features) {
      if (options.on_bad_features == BadClipPolicy::fail) throw DataError(problems.front().to_string());
      dataset.skipped.push_back({std::to_string(sequence.sid), problems.front().to_string()});
      continue;
    }
    sequence.features = std::move(*features);
    const int frames = static_cast<int>(sequence.features.rows());
    sequence.frame_labelled = labels.has_value();
    if (labels) sequence.segments = segments_from_frame_labels(*labels, frames, options.fps);
    else if (!whole_text.empty()) sequence.segments = {{whole_text, 0, frames}};
    if (sequence.segments.empty()) {
      dataset.unlabelled.push_back(sequence.sid);
      continue;
    }
    dataset.sequences.push_back(std::move(sequence));
  }
  const auto by_sid = [](const BabelSequence& a, const BabelSequence& b) { return a.sid < b.sid; };
  std::sort(dataset.sequences.begin(), dataset.sequences.end(), by_sid);
  for (auto* list : {&dataset.missing_features, &dataset.unlabelled}) std::sort(list->begin(), list->end());
  return dataset;
}

}  // namespace ms::data
