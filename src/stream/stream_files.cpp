#include "src/stream/stream_files.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::stream {

StreamFiles::StreamFiles(const std::filesystem::path& dir, double fps, double viewer_seconds)
    : dir_(dir),
      fps_(fps),
      viewer_limit_(static_cast<size_t>(std::max(1.0, std::round(viewer_seconds * fps)))) {}

void StreamFiles::add(const FrameChunk& chunk) {
  if (!features_) {
    features_.emplace(dir_ / "motion.npy", std::vector<int64_t>{motion::kFeatureDim});
    joints_.emplace(dir_ / "joints.npy", std::vector<int64_t>{motion::kJoints, 3});
    bvh_.emplace(dir_ / "motion.bvh", fps_);
  }
  const int64_t rows = chunk.features.rows();
  features_->append(chunk.features.data(), rows);
  joints_->append(chunk.joints.data(), rows);
  bvh_->append(chunk.joints);

  if (chunk.segment >= segments_seen_) {
    viewer_segments_.push_back({chunk.text, chunk.first_frame, chunk.first_frame});
    segments_seen_ = chunk.segment + 1;
  }
  viewer_segments_.back().end_frame = chunk.first_frame + rows;
  for (int64_t r = 0; r < rows; ++r) {
    std::array<float, motion::kJoints * 3> frame;
    std::copy_n(chunk.joints.row(r).data(), frame.size(), frame.begin());
    viewer_.push_back(frame);
  }
  while (viewer_.size() > viewer_limit_) viewer_.pop_front();
  const int64_t window_start = chunk.first_frame + rows - static_cast<int64_t>(viewer_.size());
  while (viewer_segments_.front().end_frame <= window_start) viewer_segments_.pop_front();

  if (chunk.segment_end) flush();
}

void StreamFiles::flush() {
  if (!features_) return;
  features_->flush();
  joints_->flush();
  bvh_->flush();
}

void StreamFiles::truncate(int64_t keep) {
  if (!features_ || keep >= frames()) return;
  const int64_t dropped = frames() - keep;
  features_->truncate(keep);
  joints_->truncate(keep);
  bvh_->truncate(keep);
  for (int64_t i = 0; i < dropped && !viewer_.empty(); ++i) viewer_.pop_back();
  while (!viewer_segments_.empty() && viewer_segments_.back().first_frame >= keep) viewer_segments_.pop_back();
  if (!viewer_segments_.empty()) viewer_segments_.back().end_frame = std::min(viewer_segments_.back().end_frame, keep);
}

std::optional<GrowingFile::View> StreamFiles::view(const std::string& name) const {
  if (!features_) return std::nullopt;
  if (name == "motion.npy") return features_->view();
  if (name == "joints.npy") return joints_->view();
  if (name == "motion.bvh") return bvh_->view();
  throw std::invalid_argument("StreamFiles::view: no file " + name);
}

void StreamFiles::write_viewer(const std::filesystem::path& path, const std::string& title) const {
  const int64_t window_start = frames() - static_cast<int64_t>(viewer_.size());
  motion::JointMatrix joints(static_cast<Eigen::Index>(viewer_.size()), motion::kJoints * 3);
  for (size_t r = 0; r < viewer_.size(); ++r) std::copy(viewer_[r].begin(), viewer_[r].end(), joints.row(r).data());
  std::vector<exporter::Segment> segments;
  for (const auto& s : viewer_segments_)
    segments.push_back({s.caption, std::max<int64_t>(0, s.first_frame - window_start), s.end_frame - window_start});
  exporter::write_html_viewer(path, joints, fps_, segments, title);
}

void StreamFiles::finish(const std::vector<SegmentTiming>& timings) {
  if (!features_) throw DataError(dir_.string() + ": the stream produced no frames");
  features_->finish();
  joints_->finish();
  bvh_->finish();
  write_viewer(dir_ / "motion.html", "motionstream");

  // One instruction a line, each written straight into the file: a long stream's list
  // never becomes one JSON tree in memory.
  write_file_atomic(dir_ / "timing.json", [&](std::ostream& s) {
    s << "[";
    for (size_t i = 0; i < timings.size(); ++i) {
      const SegmentTiming& t = timings[i];
      s << (i ? ",\n  " : "\n  ")
        << nlohmann::json{{"text", t.text}, {"frames", t.frames}, {"to_first_frame_s", t.to_first_frame_s},
                          {"to_last_frame_s", t.to_last_frame_s}}.dump();
    }
    s << (timings.empty() ? "]\n" : "\n]\n");
  });
}

}  // namespace ms::stream
