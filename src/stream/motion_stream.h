// Streaming text-to-motion (paper §3.2, "Memory Tokens"): text instructions arrive one at a time and
// become one continuous motion. Each new segment is generated with memory tokens — the
// last generate.memory_tokens tokens of every RVQ layer already produced — in front, and
// decoded by the causal decoder continuing from its state, so nothing already emitted is
// ever re-generated, blended or stitched. Joint positions are recovered with a carried
// root state, so position and heading continue across segments.
//
// Work per instruction is bounded: the state kept (memory codes, decoder state, root
// state) has a fixed size, whatever the number of instructions streamed before.
// Thread safety: push() may be called from any thread while run() produces frames.
#pragma once
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <iosfwd>
#include <mutex>
#include <string>
#include <vector>

#include "src/export/html_viewer.h"
#include "src/model/vq/motion_decoder.h"
#include "src/motion/features.h"
#include "src/pipeline/text_to_motion.h"

namespace ms::stream {

struct Instruction {
  std::string text;
  double seconds = 0;  // 0: the length estimator decides
};

// Frames as they are decoded.
struct FrameChunk {
  int64_t segment = 0;      // index of the instruction
  std::string text;         // the instruction's text
  int64_t first_frame = 0;  // index of the chunk's first frame in the whole stream
  motion::FeatureMatrix features;  // de-normalised, HumanML3D layout
  motion::JointMatrix joints;      // global, continuous across segments
  bool segment_end = false;
};

struct SegmentTiming {
  std::string text;
  int64_t frames = 0;
  double to_first_frame_s = 0;  // from the instruction being taken up to its first frame
  double to_last_frame_s = 0;
  // The first frame's time in parts: the codes', then decoding the first chunk.
  pipeline::TextToMotion::CodeTiming codes;
  double first_chunk_s = 0;
};

struct StreamOptions {
  int64_t chunk_tokens = 2;  // tokens decoded (frames_per_token() frames each) per emitted chunk
  std::function<void(const SegmentTiming&)> on_segment;  // optional: after each instruction's last frame
};

class MotionStream {
 public:
  using FrameCallback = std::function<void(const FrameChunk&)>;
  // The memory is the generator's generate.memory_tokens (a multiple of its compression).
  MotionStream(pipeline::TextToMotion& generator, StreamOptions options, FrameCallback on_frames);

  void push(Instruction instruction);  // thread-safe
  void close();                        // no more instructions; run() returns once drained
  // Takes instructions until close() and the queue is empty; blocks while waiting. An
  // error while generating closes the stream and propagates from here.
  void run();
  // One instruction, now (run() calls this); returns its timing.
  SegmentTiming generate(const Instruction& instruction);

  // An interrupt: the stream back to its first chunk boundary at or after `frame`, as if
  // nothing after it had been generated (memory tokens, decoder and root state as they
  // were there), so the next instruction continues from what was played. Reaches back
  // over the newest two segments; returns the frame it went back to, frames_emitted()
  // where there is no boundary to go back to.
  int64_t rewind(int64_t frame);
  int64_t frames_emitted() const { return frames_emitted_; }

  const std::vector<SegmentTiming>& timings() const { return timings_; }
  // Tensor elements of the state carried between instructions (memory codes and the
  // decoder's state): bounded, whatever the number of instructions streamed.
  int64_t state_elements() const;

 private:
  pipeline::TextToMotion& generator_;
  StreamOptions options_;
  FrameCallback on_frames_;

  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<Instruction> queue_;
  bool closed_ = false;

  // The memory tokens once the first `tokens` of a segment's `fresh` codes follow `before`.
  torch::Tensor memory_after(const torch::Tensor& before, const torch::Tensor& fresh, int64_t tokens) const;

  torch::Tensor memory_;  // (1, Q, <= memory_tokens) codes at the end of the stream
  model::DecoderState decoder_;
  motion::RootState root_;
  int64_t segments_ = 0, frames_emitted_ = 0;
  std::vector<SegmentTiming> timings_;
  // Where rewind() can go back to: the state before each chunk of the newest segments.
  struct Boundary {
    int64_t segment, frame, tokens;  // `tokens` of the segment's `fresh` codes decoded
    torch::Tensor memory_before, fresh;
    model::DecoderState decoder;  // its tensors are replaced, never written, by decoding
    motion::RootState root;
  };
  std::deque<Boundary> boundaries_;
};

// The whole stream kept as it is emitted, with each segment's caption and frames.
struct Recording {
  motion::FeatureMatrix features = motion::FeatureMatrix(0, motion::kFeatureDim);
  motion::JointMatrix joints = motion::JointMatrix(0, motion::kJoints * 3);
  std::vector<exporter::Segment> segments;

  void append(const FrameChunk& chunk);
  motion::FeatureMatrix segment_features(size_t segment) const;
};

// Streams the instructions of `input` (one per line, see parse_instruction; blank lines
// and `#` comments skipped) through `stream`: a reader thread pushes them while this
// thread produces frames. `source` names the input in messages ("file:line"). With
// `check_first` the whole input is parsed before any work (a file); otherwise lines are
// taken as they arrive (a pipe; then `input` must live as long as the process, as
// std::cin does, since a reader blocked on it is left behind when generation fails).
// Errors in the input or while generating come out of here as the usual exceptions.
void stream_lines(MotionStream& stream, std::istream& input, const std::string& source, bool check_first);

// "text" or "text | seconds" -> an Instruction; UsageError naming `where` otherwise.
Instruction parse_instruction(const std::string& line, const std::string& where);

}  // namespace ms::stream
