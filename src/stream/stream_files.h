// The files of `motionstream stream`, written as the frames arrive, so that a stream of
// any length runs in bounded memory: DIR/motion.npy (features), joints.npy and
// motion.bvh grow on disk as PATH.partial files brought up to date at the end of every
// instruction (a killed stream leaves complete files of the instructions it finished)
// and are renamed into place by finish(), which also writes motion.html (the last
// `viewer_seconds` of the stream, the whole of any shorter one) and timing.json.
#pragma once
#include <array>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <optional>
#include <vector>

#include "src/export/bvh.h"
#include "src/export/html_viewer.h"
#include "src/stream/motion_stream.h"
#include "src/util/npy.h"

namespace ms::stream {

class StreamFiles {
 public:
  StreamFiles(const std::filesystem::path& dir, double fps, double viewer_seconds);
  void add(const FrameChunk& chunk);  // the stream's frame callback
  // Brings the files up to date now (add() does at the end of every instruction).
  void flush();
  // An interrupt: the first `frames` stay (a chunk boundary of the newest chunks).
  void truncate(int64_t frames);
  void finish(const std::vector<SegmentTiming>& timings);
  // While the stream runs: "motion.npy", "joints.npy" or "motion.bvh" as of the last
  // flush, to read as it grows (no frames yet: nullopt).
  std::optional<GrowingFile::View> view(const std::string& name) const;
  // The viewer of the newest `viewer_seconds`, written to `path` now.
  void write_viewer(const std::filesystem::path& path, const std::string& title) const;

  int64_t frames() const { return features_ ? features_->rows() : 0; }
  int64_t segments() const { return segments_seen_; }
  int64_t viewer_frames() const { return static_cast<int64_t>(viewer_.size()); }

 private:
  std::filesystem::path dir_;
  double fps_;
  size_t viewer_limit_;
  // Opened by the first frames, so a stream that fails before any leaves no file.
  std::optional<NpyRowWriter> features_, joints_;
  std::optional<exporter::BvhWriter> bvh_;
  // The viewer's window: the newest joint frames, and the segments that reach into it,
  // in frames of the whole stream.
  std::deque<std::array<float, motion::kJoints * 3>> viewer_;
  std::deque<exporter::Segment> viewer_segments_;
  int64_t segments_seen_ = 0;
};

}  // namespace ms::stream
