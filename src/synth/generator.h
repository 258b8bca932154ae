// Synthetic motions as the dataset stores them: single-family clips with captions,
// and multi-segment composition sequences whose segments blend into each other.
// Both go through the same joints -> features conversion as real HumanML3D data.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "src/motion/skeleton.h"
#include "src/synth/families.h"

namespace ms::synth {

constexpr int kMinClipFrames = 40;    // HumanML3D's training range at 20 fps
constexpr int kMaxClipFrames = 196;
constexpr int kMinSegmentFrames = 40;
constexpr int kMaxSegmentFrames = 120;
constexpr int kMinSegments = 2;
constexpr int kMaxSegments = 5;
// Frames over which one segment's pose blends into the next (0.5 s), centred on
// the boundary.
constexpr int kTransitionFrames = 10;

struct SynthesizedMotion {
  motion::FeatureMatrix features;  // T x 263
  motion::JointMatrix joints;      // T x 66: recover_joints(features), as new_joints/ holds
};

struct GeneratedClip {
  Family family;
  std::vector<std::string> captions;  // 1 to 3 distinct paraphrases of the family
  SynthesizedMotion motion;
};

struct Segment {
  Family family;
  std::string caption;
  int start_frame, end_frame;  // [start, end) in feature frames; segments tile the sequence
};

struct GeneratedSequence {
  std::vector<Segment> segments;
  SynthesizedMotion motion;
};

// Poses -> joints -> features -> recovered joints. `poses` holds T + 1 frames (a
// feature frame needs the next joint frame); the result has T.
SynthesizedMotion synthesize(const std::vector<BodyPose>& poses, double initial_heading);

// A clip of `family`, a pure function of (family, seed).
GeneratedClip generate_clip(Family family, uint64_t seed);

// 2..5 segments of different consecutive families, a pure function of the seed.
GeneratedSequence generate_sequence(uint64_t seed);

}  // namespace ms::synth
