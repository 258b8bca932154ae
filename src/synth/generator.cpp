#include "src/synth/generator.h"

#include <numeric>

#include "src/motion/features.h"
#include "src/synth/animator.h"
#include "src/synth/captions.h"
#include "src/synth/pose_math.h"

namespace ms::synth {

namespace {

// The first `count` of a random permutation of 0..n-1 (Fisher-Yates on our own draws).
std::vector<size_t> distinct_indices(Random& random, size_t n, size_t count) {
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  for (size_t i = 0; i + 1 < n; ++i)
    std::swap(order[i], order[static_cast<size_t>(random.integer(static_cast<int>(i), static_cast<int>(n) - 1))]);
  order.resize(std::min(count, n));
  return order;
}

Family random_family(Random& random) {
  return static_cast<Family>(random.integer(0, static_cast<int>(families().size()) - 1));
}

}  // namespace

SynthesizedMotion synthesize(const std::vector<BodyPose>& poses, double initial_heading) {
  const motion::JointMatrix joints = animate(poses, initial_heading);
  SynthesizedMotion out;
  out.features = motion::joints_to_features(joints).features;
  out.joints = motion::recover_joints(out.features);
  return out;
}

GeneratedClip generate_clip(Family family, uint64_t seed) {
  Random random(seed);
  GeneratedClip clip;
  clip.family = family;
  const auto& paraphrases = captions(family);
  for (size_t i : distinct_indices(random, paraphrases.size(), static_cast<size_t>(random.integer(1, 3))))
    clip.captions.push_back(paraphrases[i]);

  const Motion motion = sample_motion(family, random, kMinClipFrames, kMaxClipFrames);
  std::vector<BodyPose> poses(static_cast<size_t>(motion.frames) + 1);
  for (size_t t = 0; t < poses.size(); ++t) poses[t] = motion.pose(static_cast<double>(t));
  clip.motion = synthesize(poses, random.uniform(0.0, 2.0 * kPi));
  return clip;
}

GeneratedSequence generate_sequence(uint64_t seed) {
  Random random(seed);
  GeneratedSequence sequence;
  std::vector<Motion> motions;
  const int count = random.integer(kMinSegments, kMaxSegments);
  int frame = 0;
  for (int i = 0; i < count; ++i) {
    Family family = random_family(random);
    while (i > 0 && family == sequence.segments.back().family) family = random_family(random);
    motions.push_back(sample_motion(family, random, kMinSegmentFrames, kMaxSegmentFrames));
    sequence.segments.push_back({family, random.pick(captions(family)), frame, frame + motions.back().frames});
    frame += motions.back().frames;
  }

  // Each frame shows its own segment, except within half a transition of a boundary,
  // where the outgoing segment (continued past its end) blends into the incoming one
  // (held at its start pose). Root rates blend too, so the path stays continuous.
  const double half = kTransitionFrames / 2.0;
  std::vector<BodyPose> poses(static_cast<size_t>(frame) + 1);
  size_t current = 0;
  for (int t = 0; t <= frame; ++t) {
    while (current + 1 < motions.size() && t >= sequence.segments[current].end_frame) ++current;
    const Segment& segment = sequence.segments[current];
    BodyPose pose = motions[current].pose(t - segment.start_frame);
    if (current > 0 && t < segment.start_frame + half) {
      const Segment& previous = sequence.segments[current - 1];
      const BodyPose outgoing = motions[current - 1].pose(t - previous.start_frame);
      pose = blend(outgoing, pose, ramp(t, segment.start_frame - half, segment.start_frame + half));
    } else if (current + 1 < motions.size() && t >= segment.end_frame - half) {
      const Segment& next = sequence.segments[current + 1];
      const BodyPose incoming = motions[current + 1].pose(t - next.start_frame);
      pose = blend(pose, incoming, ramp(t, segment.end_frame - half, segment.end_frame + half));
    }
    poses[static_cast<size_t>(t)] = pose;
  }
  sequence.motion = synthesize(poses, random.uniform(0.0, 2.0 * kPi));
  return sequence;
}

}  // namespace ms::synth
