#include "src/export/bvh.h"

#include <algorithm>

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::exporter {

namespace {

using motion::kJoints;
using motion::Skeleton;
constexpr double kCentimetres = 100.0;

// The rotation taking unit vector `from` onto unit vector `to` with no twist about them.
Eigen::Quaterniond swing(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  return Eigen::Quaterniond::FromTwoVectors(from, to);
}

// A node of the written hierarchy: a skeleton joint or an aim joint for one child bone.
struct Node {
  std::string name;
  int joint = -1;        // skeleton joint at this node's position
  int aims_at = -1;      // aim node: the child joint its bone points at
  int parent = -1;       // node index
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();  // metres, in the parent's frame
};

std::vector<std::vector<int>> children_of_joints() {
  std::vector<std::vector<int>> children(kJoints);
  for (int j = 1; j < kJoints; ++j) children[Skeleton::parents()[j]].push_back(j);
  return children;
}

}  // namespace

const std::array<const char*, kJoints>& joint_names() {
  static const std::array<const char*, kJoints> names = {
      "Pelvis", "L_Hip",  "R_Hip",  "Spine1",  "L_Knee",   "R_Knee",     "Spine2",     "L_Ankle",
      "R_Ankle", "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder",
      "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist"};
  return names;
}

struct BvhWriter::Hierarchy {
  std::vector<std::vector<int>> children = children_of_joints();
  std::vector<Node> nodes;  // depth-first, so parents precede children
  std::vector<Eigen::Quaterniond> global;

  // Bone lengths: the mean over `joints`.
  explicit Hierarchy(const std::vector<std::array<Eigen::Vector3d, kJoints>>& joints) {
    const auto& rest = Skeleton::raw_offsets();
    std::array<double, kJoints> length{};
    for (int j = 1; j < kJoints; ++j) {
      for (const auto& frame : joints) length[j] += (frame[j] - frame[Skeleton::parents()[j]]).norm();
      length[j] /= static_cast<double>(joints.size());
    }
    std::function<void(int, int, Eigen::Vector3d)> add = [&](int joint, int parent, Eigen::Vector3d offset) {
      const int self = static_cast<int>(nodes.size());
      nodes.push_back({joint_names()[joint], joint, -1, parent, offset});
      const bool branches = children[joint].size() > 1;
      for (int child : children[joint]) {
        int hang_from = self;
        if (branches) {
          hang_from = static_cast<int>(nodes.size());
          nodes.push_back({std::string(joint_names()[joint]) + "_" + joint_names()[child], joint, child, self,
                           Eigen::Vector3d::Zero()});  // Eigen does not zero a default vector
        }
        add(child, hang_from, rest[child] * length[child]);
      }
    };
    add(0, -1, Eigen::Vector3d::Zero());
    global.resize(nodes.size());
  }

  std::string text() const {
    std::ostringstream out;
    out << "HIERARCHY\n";
    std::function<void(size_t, int)> write_node = [&](size_t n, int depth) {
      const std::string indent(2 * depth, ' ');
      const Node& node = nodes[n];
      out << indent << (node.parent < 0 ? "ROOT " : "JOINT ") << node.name << "\n" << indent << "{\n";
      const Eigen::Vector3d o = node.offset * kCentimetres;
      out << indent << fmt::format("  OFFSET {:.6f} {:.6f} {:.6f}\n", o.x(), o.y(), o.z());
      out << indent << (node.parent < 0 ? "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                                        : "  CHANNELS 3 Zrotation Xrotation Yrotation\n");
      bool has_child = false;
      for (size_t c = n + 1; c < nodes.size(); ++c)
        if (nodes[c].parent == static_cast<int>(n)) write_node(c, depth + 1), has_child = true;
      if (!has_child) out << indent << "  End Site\n" << indent << "  {\n" << indent << "    OFFSET 0 5 0\n" << indent << "  }\n";
      out << indent << "}\n";
    };
    write_node(0, 0);
    out << "MOTION\n";
    return out.str();
  }

  // One motion line: the root position, then every node's local rotation as ZXY Euler angles.
  std::string frame_line(const std::array<Eigen::Vector3d, kJoints>& frame) {
    const auto& rest = Skeleton::raw_offsets();
    for (size_t n = 0; n < nodes.size(); ++n) {
      const Node& node = nodes[n];
      const Eigen::Quaterniond parent = node.parent < 0 ? Eigen::Quaterniond::Identity() : global[node.parent];
      int target = node.aims_at;
      if (target < 0 && children[node.joint].size() == 1) target = children[node.joint][0];
      if (target < 0) {
        global[n] = parent;  // a leaf, or a branching joint (its aim nodes do the work)
        continue;
      }
      const Eigen::Vector3d bone = frame[target] - frame[node.joint];
      global[n] = bone.norm() < 1e-9 ? parent : swing(parent * rest[target], bone.normalized()) * parent;
    }
    const Eigen::Vector3d root = frame[0] * kCentimetres;
    std::string line = fmt::format("{:.6f} {:.6f} {:.6f}", root.x(), root.y(), root.z());
    for (size_t n = 0; n < nodes.size(); ++n) {
      const Eigen::Quaterniond parent = nodes[n].parent < 0 ? Eigen::Quaterniond::Identity() : global[nodes[n].parent];
      const Eigen::Vector3d zxy = (parent.conjugate() * global[n]).toRotationMatrix().eulerAngles(2, 0, 1) * (180.0 / M_PI);
      line += fmt::format(" {:.6f} {:.6f} {:.6f}", zxy[0], zxy[1], zxy[2]);
    }
    return line + "\n";
  }
};

BvhWriter::BvhWriter(const std::filesystem::path& path, double fps) : file_(path), fps_(fps) {}

BvhWriter::~BvhWriter() = default;

// "Frames: N" padded to a fixed width, so flush() can rewrite it in place.
std::string BvhWriter::frame_count_line() const {
  return fmt::format("Frames: {:<19}\nFrame Time: {:.6f}\n", frames_, 1.0 / fps_);
}

void BvhWriter::append(const motion::JointMatrix& joints_matrix) {
  const auto joints = motion::to_joint_positions(joints_matrix);
  if (joints.empty()) return;
  if (!hierarchy_) {
    hierarchy_ = std::make_unique<Hierarchy>(joints);
    hierarchy_text_ = hierarchy_->text();
    file_.append(hierarchy_text_ + frame_count_line());
    appended_.emplace_back(0, file_.size());
  }
  std::string lines;
  for (const auto& frame : joints) lines += hierarchy_->frame_line(frame);
  file_.append(lines);
  frames_ += static_cast<int64_t>(joints.size());
  appended_.emplace_back(frames_, file_.size());
  if (appended_.size() > 4096) appended_.pop_front();  // a stream's last minutes of chunks
}

void BvhWriter::truncate(int64_t frames) {
  const auto at = std::find_if(appended_.begin(), appended_.end(), [&](const auto& a) { return a.first == frames; });
  if (at == appended_.end())
    throw std::logic_error("BvhWriter::truncate: no recent append ended at frame " + std::to_string(frames));
  file_.truncate(at->second);
  frames_ = frames;
  appended_.erase(at + 1, appended_.end());
  flush();
}

void BvhWriter::flush() {
  if (hierarchy_) file_.rewrite_header(hierarchy_text_ + frame_count_line());
}

void BvhWriter::finish() {
  if (!hierarchy_) throw DataError(file_.partial_path().string() + ": a BVH needs at least one frame");
  flush();
  file_.finish();
}

void write_bvh(const std::filesystem::path& path, const motion::JointMatrix& joints, double fps) {
  BvhWriter writer(path, fps);
  try {
    writer.append(joints);
    writer.finish();
  } catch (const DataError&) {
    std::error_code ignored;  // a whole-motion write leaves nothing half done behind
    std::filesystem::remove(path.string() + ".partial", ignored);
    throw;
  }
}

BvhMotion read_bvh(const std::filesystem::path& path) {
  std::istringstream in(read_file(path));
  int line_number = 0;
  std::vector<std::string> tokens;
  std::vector<int> token_lines;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    std::istringstream words(line);
    for (std::string w; words >> w;) tokens.push_back(w), token_lines.push_back(line_number);
  }
  size_t at = 0;
  const auto fail = [&](const std::string& what) -> DataError {
    const int line = at < token_lines.size() ? token_lines[at] : line_number;
    return DataError(path.string() + ":" + std::to_string(line) + ": " + what);
  };
  const auto next = [&]() -> const std::string& {
    if (at >= tokens.size()) throw fail("unexpected end of file");
    return tokens[at++];
  };
  const auto number = [&]() {
    const std::string& t = next();
    double value = 0;
    try {
      value = std::stod(t);
    } catch (const std::exception&) {
      throw fail("'" + t + "' is not a number");
    }
    if (!std::isfinite(value)) throw fail("'" + t + "' is not a finite number");
    return value;
  };
  // A whole number in [0, most].
  const auto count = [&](const char* what, int most) {
    const std::string& t = next();
    if (t.empty() || t.size() > 9 || t.find_first_not_of("0123456789") != std::string::npos || std::stoi(t) > most)
      throw fail(std::string(what) + " '" + t + "' is not a whole number from 0 to " + std::to_string(most));
    return std::stoi(t);
  };
  constexpr int kMostDepth = 256;  // real skeletons nest a few dozen joints deep
  struct Joint {
    std::string name;
    int parent;
    Eigen::Vector3d offset;
    std::vector<std::string> channels;
  };
  std::vector<Joint> joints;
  if (next() != "HIERARCHY") throw fail("expected HIERARCHY");
  std::function<void(int, int)> parse_joint = [&](int parent, int depth) {
    if (depth > kMostDepth) throw fail("joints nested deeper than " + std::to_string(kMostDepth));
    Joint j{next(), parent, {}, {}};
    if (next() != "{") throw fail("expected '{' after joint " + j.name);
    if (next() != "OFFSET") throw fail("expected OFFSET in joint " + j.name);
    for (int k = 0; k < 3; ++k) j.offset[k] = number();
    const int self = static_cast<int>(joints.size());
    if (next() != "CHANNELS") throw fail("expected CHANNELS in joint " + j.name);
    const int channels = count("CHANNELS", 6);
    for (int k = 0; k < channels; ++k) {
      const std::string& channel = next();
      if (channel.size() != 9 || channel[0] < 'X' || channel[0] > 'Z' ||
          (channel.substr(1) != "position" && channel.substr(1) != "rotation"))
        throw fail("unknown channel '" + channel + "' in joint " + j.name);
      j.channels.push_back(channel);
    }
    joints.push_back(j);
    for (;;) {
      const std::string& t = next();
      if (t == "}") return;
      if (t == "JOINT") parse_joint(self, depth + 1);
      else if (t == "End") {
        next();  // Site
        if (next() != "{" || next() != "OFFSET") throw fail("malformed End Site");
        number(), number(), number();
        if (next() != "}") throw fail("expected '}' after End Site");
      } else throw fail("unexpected '" + t + "'");
    }
  };
  if (next() != "ROOT") throw fail("expected ROOT");
  parse_joint(-1, 0);
  if (next() != "MOTION" || next() != "Frames:") throw fail("expected MOTION / Frames:");
  const int frames = count("Frames:", std::numeric_limits<int>::max());
  if (next() != "Frame" || next() != "Time:") throw fail("expected Frame Time:");
  BvhMotion motion;
  motion.frame_time = number();
  for (const auto& j : joints) motion.names.push_back(j.name);
  for (int f = 0; f < frames; ++f) {
    std::vector<Eigen::Vector3d> positions(joints.size());
    std::vector<Eigen::Quaterniond> rotations(joints.size());
    for (size_t i = 0; i < joints.size(); ++i) {
      Eigen::Vector3d translation = joints[i].offset;
      Eigen::Quaterniond local = Eigen::Quaterniond::Identity();
      for (const auto& channel : joints[i].channels) {
        const double v = number();
        const int axis = channel[0] - 'X';
        if (channel.substr(1) == "position") translation[axis] = v;
        else local = local * Eigen::Quaterniond(Eigen::AngleAxisd(v * M_PI / 180.0, Eigen::Vector3d::Unit(axis)));
      }
      const int p = joints[i].parent;
      rotations[i] = p < 0 ? local : rotations[p] * local;
      positions[i] = p < 0 ? translation : positions[p] + rotations[p] * translation;
    }
    motion.positions.push_back(std::move(positions));
  }
  return motion;
}

}  // namespace ms::exporter
