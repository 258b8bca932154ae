#include "src/data/dataset.h"

#include <algorithm>
#include <cmath>
#include <cctype>
#include <cstring>
#include <unordered_map>

#include "src/util/error.h"

namespace ms::data {

std::ptrdiff_t MotionDataset::index_of(const std::string& id) const {
  for (size_t i = 0; i < clips.size(); ++i)
    if (clips[i].id == id) return static_cast<std::ptrdiff_t>(i);
  return -1;
}

size_t MotionDataset::caption_count() const {
  size_t n = 0;
  for (const auto& clip : clips) n += clip.captions.size();
  return n;
}

size_t MotionDataset::frame_count() const {
  size_t n = 0;
  for (const auto& clip : clips) n += static_cast<size_t>(clip.features.rows());
  return n;
}

BadClipPolicy parse_bad_clip_policy(const std::string& value, const std::string& key) {
  for (const auto& [name, policy] : kBadClipPolicies)
    if (value == name) return policy;
  throw UsageError(key + ": expected 'fail' or 'skip', got '" + value + "'");
}

bool is_plain_name(const std::string& name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-';
  });
}

void validate(const DataOptions& options) {
  if (options.min_frames < 1) throw UsageError("min_frames must be >= 1, got " + std::to_string(options.min_frames));
  if (options.max_frames < options.min_frames)
    throw UsageError("max_frames (" + std::to_string(options.max_frames) + ") must be >= min_frames (" +
                     std::to_string(options.min_frames) + ")");
  if (options.max_source_frames < options.max_frames)
    throw UsageError("max_source_frames (" + std::to_string(options.max_source_frames) +
                     ") must be >= max_frames (" + std::to_string(options.max_frames) + ")");
  if (!(options.fps > 0.0) || !std::isfinite(options.fps))
    throw UsageError("fps must be a positive number, got " + std::to_string(options.fps));
  for (const auto& split : options.splits)
    if (!is_plain_name(split)) throw UsageError("split name '" + split + "' must be letters, digits, '_' or '-'");
}

std::vector<TrainingItem> training_items(const MotionDataset& dataset, const std::string& split,
                                         const DataOptions& options) {
  validate(options);
  const auto found = dataset.splits.find(split);
  if (found == dataset.splits.end()) throw UsageError("unknown split '" + split + "'");
  std::unordered_map<std::string, size_t> index;
  for (size_t i = 0; i < dataset.clips.size(); ++i) index.emplace(dataset.clips[i].id, i);

  const auto length_ok = [&](int length) {
    return length >= options.min_frames && length <= options.max_source_frames;
  };
  std::vector<TrainingItem> items;
  for (const auto& id : found->second) {
    const auto at = index.find(id);
    if (at == index.end()) continue;  // cannot happen for a loaded dataset; be lenient
    const Clip& clip = dataset.clips[at->second];
    const int frames = static_cast<int>(clip.features.rows());
    if (!length_ok(frames)) continue;

    TrainingItem whole{at->second, 0, frames, {}};
    std::vector<TrainingItem> crops;
    for (const auto& caption : clip.captions) {
      if (caption.whole_clip()) {
        whole.captions.push_back(caption);
        continue;
      }
      // Python's int() truncates toward zero; times are >= 0 (checked on load).
      const int start = static_cast<int>(caption.start_s * options.fps);
      const int end = std::min(static_cast<int>(caption.end_s * options.fps), frames);
      if (length_ok(end - start)) crops.push_back({at->second, start, end, {caption}});
    }
    if (!whole.captions.empty()) items.push_back(std::move(whole));
    for (auto& crop : crops) items.push_back(std::move(crop));
  }
  return items;
}

TrainingItem item_window(const TrainingItem& item, int max_frames, int offset) {
  TrainingItem window = item;
  const int length = std::min(item.length(), std::max(max_frames, 0));
  const int slack = item.length() - length;
  window.start_frame = item.start_frame + std::clamp(offset, 0, slack);
  window.end_frame = window.start_frame + length;
  return window;
}

motion::FeatureMatrix item_features(const MotionDataset& dataset, const TrainingItem& item) {
  const auto& features = dataset.clips.at(item.clip_index).features;
  if (item.start_frame < 0 || item.end_frame > features.rows() || item.length() < 0)
    throw DataError("training item [" + std::to_string(item.start_frame) + ", " +
                    std::to_string(item.end_frame) + ") is outside clip '" +
                    dataset.clips[item.clip_index].id + "' of " + std::to_string(features.rows()) +
                    " frames");
  return features.middleRows(item.start_frame, item.length());
}

namespace {

bool same_bits(const float* a, const float* b, size_t count) {
  return std::memcmp(a, b, count * sizeof(float)) == 0;
}

bool same_bits(const Eigen::VectorXf& a, const Eigen::VectorXf& b) {
  return a.size() == b.size() && same_bits(a.data(), b.data(), static_cast<size_t>(a.size()));
}

std::string clip_difference(const Clip& a, const Clip& b) {
  if (a.id != b.id) return "id '" + a.id + "' vs '" + b.id + "'";
  const std::string where = "clip '" + a.id + "': ";
  if (a.features.rows() != b.features.rows())
    return where + std::to_string(a.features.rows()) + " vs " + std::to_string(b.features.rows()) + " frames";
  if (!same_bits(a.features.data(), b.features.data(), static_cast<size_t>(a.features.size())))
    return where + "features differ";
  if (a.captions.size() != b.captions.size())
    return where + std::to_string(a.captions.size()) + " vs " + std::to_string(b.captions.size()) + " captions";
  for (size_t c = 0; c < a.captions.size(); ++c)
    if (!(a.captions[c] == b.captions[c]))
      return where + "caption " + std::to_string(c) + " '" + a.captions[c].text + "' vs '" + b.captions[c].text + "'";
  return {};
}

}  // namespace

std::string first_difference(const MotionDataset& a, const MotionDataset& b) {
  if (a.clips.size() != b.clips.size())
    return std::to_string(a.clips.size()) + " vs " + std::to_string(b.clips.size()) + " clips";
  for (size_t i = 0; i < a.clips.size(); ++i)
    if (auto diff = clip_difference(a.clips[i], b.clips[i]); !diff.empty())
      return "clip " + std::to_string(i) + ": " + diff;
  if (a.splits != b.splits) return "splits differ";
  if (!same_bits(a.statistics.mean, b.statistics.mean)) return "mean differs";
  if (!same_bits(a.statistics.std, b.statistics.std)) return "std differs";
  if (a.skipped != b.skipped) return "skipped clips differ";
  return {};
}

}  // namespace ms::data
