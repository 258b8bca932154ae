#include "src/data/humanml3d.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <unordered_set>

#include "src/data/feature_file.h"
#include "src/util/error.h"

namespace ms::data {
namespace fs = std::filesystem;

namespace {

// Python's str.strip(): the official parser strips every line.
std::string strip(const std::string& s) {
  const auto is_space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  const auto begin = std::find_if_not(s.begin(), s.end(), is_space);
  const auto end = std::find_if_not(s.rbegin(), s.rend(), is_space).base();
  return begin < end ? std::string(begin, end) : std::string();
}

// Python's str.split(sep): empty fields are kept.
std::vector<std::string> split(const std::string& s, char separator) {
  std::vector<std::string> fields;
  size_t start = 0;
  for (size_t at; (at = s.find(separator, start)) != std::string::npos; start = at + 1)
    fields.push_back(s.substr(start, at - start));
  fields.push_back(s.substr(start));
  return fields;
}

// nullopt with a problem when `path` cannot be opened.
std::optional<std::vector<std::string>> read_lines(const fs::path& path, DataProblems& problems) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    problems.push_back({path, 0, "missing file"});
    return std::nullopt;
  }
  std::ifstream in(path);
  if (!in) {
    problems.push_back({path, 0, "cannot read file"});
    return std::nullopt;
  }
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  if (in.bad()) {
    problems.push_back({path, 0, "read error"});
    return std::nullopt;
  }
  return lines;
}

// Caption times in seconds; "nan" is 0 as in the official loader.
std::optional<double> parse_seconds(const std::string& field, const std::string& name, const fs::path& file,
                                    int line_number, DataProblems& problems) {
  const std::string text = strip(field);
  char* end = nullptr;
  const double value = text.empty() ? 0.0 : std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size()) {
    problems.push_back({file, line_number, name + " time '" + field + "' is not a number"});
    return std::nullopt;
  }
  if (std::isnan(value)) return 0.0;
  if (!std::isfinite(value) || value < 0.0) {
    problems.push_back({file, line_number, name + " time " + text + " must be finite and >= 0"});
    return std::nullopt;
  }
  return value;
}

// An id as listed in a split file, remembered for messages about its files.
struct ListedId {
  std::string id;
  fs::path split_file;
  int line = 0;
};

struct SplitListing {
  std::vector<ListedId> clips;  // unique ids, order of first appearance
  std::map<std::string, std::vector<std::string>> splits;
};

SplitListing read_splits(const fs::path& root, const DataOptions& options, DataProblems& problems) {
  SplitListing listing;
  std::unordered_set<std::string> seen;
  for (const auto& name : options.splits) {
    const fs::path file = root / (name + ".txt");
    auto lines = read_lines(file, problems);
    if (!lines) continue;
    auto& ids = listing.splits[name];
    for (size_t i = 0; i < lines->size(); ++i) {
      const std::string id = strip((*lines)[i]);
      const int line_number = static_cast<int>(i + 1);
      if (id.empty()) continue;
      if (!is_plain_name(id)) {
        problems.push_back({file, line_number, "invalid clip id '" + id + "' (letters, digits, '_', '-')"});
        continue;
      }
      ids.push_back(id);
      if (seen.insert(id).second) listing.clips.push_back({id, file, line_number});
    }
  }
  return listing;
}

std::optional<FeatureStatistics> read_statistics(const fs::path& root, DataProblems& problems) {
  auto mean = read_statistic_file(root / "Mean.npy", false, problems);
  auto std = read_statistic_file(root / "Std.npy", true, problems);
  if (!mean || !std) return std::nullopt;
  return FeatureStatistics{*mean, *std};
}

std::optional<std::vector<Caption>> read_captions(const fs::path& path, DataProblems& problems) {
  auto lines = read_lines(path, problems);
  if (!lines) return std::nullopt;
  std::vector<Caption> captions;
  bool ok = true;
  for (size_t i = 0; i < lines->size(); ++i) {
    if (strip((*lines)[i]).empty()) continue;  // blank lines carry nothing
    auto caption = parse_caption_line((*lines)[i], path, static_cast<int>(i + 1), problems);
    if (caption) captions.push_back(std::move(*caption));
    else ok = false;
  }
  if (ok && captions.empty()) {
    problems.push_back({path, 0, "no captions"});
    ok = false;
  }
  if (!ok) return std::nullopt;
  return captions;
}

struct ClipReading {
  std::optional<Clip> clip;
  DataProblems problems;
};

ClipReading read_clip(const fs::path& root, const ListedId& listed) {
  ClipReading reading;
  const fs::path features_path = root / "new_joint_vecs" / (listed.id + ".npy");
  const fs::path texts_path = root / "texts" / (listed.id + ".txt");
  // A missing file is reported with where the id came from: the split file line is
  // what the user has to fix when the id itself is wrong.
  std::error_code ec;
  for (const auto& path : {features_path, texts_path})
    if (!fs::exists(path, ec))
      reading.problems.push_back({path, 0, "missing (id listed in " + listed.split_file.filename().string() +
                                               ":" + std::to_string(listed.line) + ")"});
  if (!reading.problems.empty()) return reading;
  auto features = read_feature_file(features_path, reading.problems);
  auto captions = read_captions(texts_path, reading.problems);
  if (features && captions) reading.clip = Clip{listed.id, std::move(*features), std::move(*captions)};
  return reading;
}

// The first problem, and how many more there are, as one error message.
std::string summarize(const DataProblems& problems) {
  std::string message = problems.front().to_string();
  if (problems.size() > 1)
    message += " (and " + std::to_string(problems.size() - 1) + " more problem(s); see `motionstream data check`)";
  return message;
}

}  // namespace

std::optional<Caption> parse_caption_line(const std::string& line, const fs::path& file, int line_number,
                                          DataProblems& problems) {
  const auto fields = split(strip(line), '#');
  if (fields.size() != 4) {
    problems.push_back({file, line_number, "expected 4 '#'-separated fields (text#tokens#start#end), found " +
                                               std::to_string(fields.size())});
    return std::nullopt;
  }
  Caption caption;
  caption.text = fields[0];
  if (strip(caption.text).empty()) {
    problems.push_back({file, line_number, "empty caption text"});
    return std::nullopt;
  }
  caption.tokens = split(fields[1], ' ');
  for (const auto& token : caption.tokens) {
    const size_t slash = token.rfind('/');
    if (slash == std::string::npos || slash == 0 || slash + 1 == token.size()) {
      problems.push_back({file, line_number, "token '" + token + "' is not word/POS"});
      return std::nullopt;
    }
  }
  const auto start = parse_seconds(fields[2], "start", file, line_number, problems);
  const auto end = parse_seconds(fields[3], "end", file, line_number, problems);
  if (!start || !end) return std::nullopt;
  caption.start_s = *start;
  caption.end_s = *end;
  if (!caption.whole_clip() && caption.end_s <= caption.start_s) {
    problems.push_back({file, line_number, "end time " + fields[3] + " is not after start time " + fields[2]});
    return std::nullopt;
  }
  return caption;
}

DataProblems check_humanml3d(const fs::path& root, const DataOptions& options) {
  validate(options);
  DataProblems problems;
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return {{root, 0, "not a directory"}};
  const SplitListing listing = read_splits(root, options, problems);
  read_statistics(root, problems);
  for (const auto& listed : listing.clips) {
    auto reading = read_clip(root, listed);
    problems.insert(problems.end(), reading.problems.begin(), reading.problems.end());
  }
  return problems;
}

MotionDataset load_humanml3d(const fs::path& root, const DataOptions& options) {
  validate(options);
  std::error_code ec;
  if (!fs::is_directory(root, ec)) throw DataError(root.string() + ": not a HumanML3D folder (not a directory)");
  DataProblems folder_problems;
  SplitListing listing = read_splits(root, options, folder_problems);
  auto statistics = read_statistics(root, folder_problems);
  if (!folder_problems.empty()) throw DataError(summarize(folder_problems));

  MotionDataset dataset;
  dataset.statistics = std::move(*statistics);
  std::unordered_set<std::string> skipped;
  for (const auto& listed : listing.clips) {
    auto reading = read_clip(root, listed);
    if (reading.clip) {
      dataset.clips.push_back(std::move(*reading.clip));
      continue;
    }
    if (options.on_bad_clip == BadClipPolicy::fail) throw DataError(summarize(reading.problems));
    dataset.skipped.push_back({listed.id, reading.problems.front().to_string()});
    skipped.insert(listed.id);
  }
  for (auto& [name, ids] : listing.splits)
    ids.erase(std::remove_if(ids.begin(), ids.end(), [&](const std::string& id) { return skipped.count(id) > 0; }),
              ids.end());
  dataset.splits = std::move(listing.splits);
  return dataset;
}

}  // namespace ms::data
