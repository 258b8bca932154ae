// BVH export of 22-joint motions, and a BVH reader (forward kinematics of any BVH file).
//
// The hierarchy is HumanML3D's skeleton with SMPL joint names. Offsets are the rest
// directions (t2m_raw_offsets) times the motion's mean bone lengths (a BvhWriter's:
// those of the first frames it is given), in centimetres;
// every joint rotates (ZXY Euler channels) so that its bone points where the joint
// positions say. Pelvis and Spine3 have several children whose relative directions move
// (they are separate chains in HumanML3D), so each of their child bones hangs from its
// own zero-offset "aim" joint (e.g. Pelvis_L_Hip). Positions read back equal the input up
// to the bones' length variation (exact for a fixed skeleton).
#pragma once
#include <cstdint>
#include <deque>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "src/motion/skeleton.h"
#include "src/util/files.h"

namespace ms::exporter {

const std::array<const char*, motion::kJoints>& joint_names();

void write_bvh(const std::filesystem::path& path, const motion::JointMatrix& joints, double fps);

// The same file written as frames arrive (GrowingFile: PATH.partial until finish()), for
// streams too long to hold in memory. The offsets come from the mean bone lengths of the
// first frames appended; the frame count is brought up to date by flush(), after which
// the .partial file is a complete BVH of the frames so far.
class BvhWriter {
 public:
  BvhWriter(const std::filesystem::path& path, double fps);
  ~BvhWriter();
  void append(const motion::JointMatrix& joints);
  void flush();
  void finish();
  // The first `frames` stay (flushed): a frame count at which one of the newest appends ended.
  void truncate(int64_t frames);
  GrowingFile::View view() const { return file_.view(); }  // the frames of the last flush()

 private:
  struct Hierarchy;
  std::string frame_count_line() const;
  GrowingFile file_;
  double fps_;
  std::unique_ptr<Hierarchy> hierarchy_;  // from the first append
  std::string hierarchy_text_;
  int64_t frames_ = 0;
  std::deque<std::pair<int64_t, uint64_t>> appended_;  // frames and file size after the newest appends
};

struct BvhMotion {
  std::vector<std::string> names;                // every joint (End Sites excluded)
  std::vector<std::vector<Eigen::Vector3d>> positions;  // [frame][joint], in the file's units
  double frame_time = 0;
};
// DataError naming the file and line on a malformed file.
BvhMotion read_bvh(const std::filesystem::path& path);

}  // namespace ms::exporter
