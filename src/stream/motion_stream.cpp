#include "src/stream/motion_stream.h"

#include <algorithm>

#include <cmath>
#include <istream>
#include <memory>
#include <thread>

#include "src/motion/eigen_torch.h"
#include "src/util/error.h"
#include "src/util/stopwatch.h"

namespace ms::stream {

Instruction parse_instruction(const std::string& line, const std::string& where) {
  Instruction instruction;
  const size_t bar = line.rfind('|');
  std::string text = bar == std::string::npos ? line : line.substr(0, bar);
  if (bar != std::string::npos) {
    const std::string value = line.substr(bar + 1);
    try {
      size_t used = 0;
      instruction.seconds = std::stod(value, &used);
      if (value.find_first_not_of(" \t\r", used) != std::string::npos) throw std::invalid_argument(value);
    } catch (const std::exception&) {
      throw UsageError(where + ": '" + value + "' after '|' is not a number of seconds");
    }
    if (!(instruction.seconds > 0)) throw UsageError(where + ": the duration must be positive seconds");
  }
  const size_t begin = text.find_first_not_of(" \t\r"), end = text.find_last_not_of(" \t\r");
  if (begin == std::string::npos) throw UsageError(where + ": the instruction has no text");
  instruction.text = text.substr(begin, end - begin + 1);
  return instruction;
}

MotionStream::MotionStream(pipeline::TextToMotion& generator, StreamOptions options, FrameCallback on_frames)
    : generator_(generator), options_(options), on_frames_(std::move(on_frames)) {
  if (generator_.memory_tokens() % generator_.compression() != 0)
    throw UsageError("generate.memory_tokens: " + std::to_string(generator_.memory_tokens()) +
                     " is not a multiple of the compression " + std::to_string(generator_.compression()));
  if (options_.chunk_tokens < 1) throw UsageError("stream chunks must hold at least 1 token");
}

void MotionStream::push(Instruction instruction) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(instruction));
  }
  ready_.notify_one();
}

void MotionStream::close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  ready_.notify_all();
}

void MotionStream::run() {
  for (;;) {
    Instruction next;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      ready_.wait(lock, [&] { return closed_ || !queue_.empty(); });
      if (queue_.empty()) return;
      next = std::move(queue_.front());
      queue_.pop_front();
    }
    try {
      generate(next);
    } catch (...) {
      close();
      throw;
    }
  }
}

SegmentTiming MotionStream::generate(const Instruction& instruction) {
  const auto start = std::chrono::steady_clock::now();
  torch::InferenceMode inference;
  const model::PrecisionScope precision = generator_.precision_scope();
  const int64_t tokens =
      instruction.seconds > 0 ? generator_.tokens_for(instruction.seconds) : generator_.estimate_tokens({instruction.text})[0].item<int64_t>();
  SegmentTiming timing;
  timing.text = instruction.text;
  const torch::Tensor codes = generator_.generate_codes({instruction.text}, torch::full({1}, tokens, torch::kInt64),
                                                        memory_.defined() ? memory_ : torch::Tensor(), &timing.codes);
  const int64_t m = memory_.defined() ? memory_.size(2) : 0;
  const torch::Tensor fresh = codes.narrow(2, m, tokens);  // (1, Q, tokens)
  const auto decoding = std::chrono::steady_clock::now();

  const int64_t segment = segments_++;
  while (!boundaries_.empty() && boundaries_.front().segment < segment - 1) boundaries_.pop_front();
  for (int64_t first = 0; first < tokens; first += options_.chunk_tokens) {
    const int64_t n = std::min(options_.chunk_tokens, tokens - first);
    boundaries_.push_back({segment, frames_emitted_, first, memory_, fresh, decoder_, root_});
    const torch::Tensor frames = generator_.tokenizer()->detokenize_stream(fresh.narrow(2, first, n), decoder_)[0];
    FrameChunk chunk;
    chunk.segment = segment;
    chunk.text = instruction.text;
    chunk.first_frame = frames_emitted_;
    chunk.features = generator_.normalizer().denormalize(to_feature_matrix(frames));
    chunk.joints = motion::recover_joints(chunk.features, root_);
    chunk.segment_end = first + n >= tokens;
    frames_emitted_ += chunk.features.rows();
    timing.frames += chunk.features.rows();
    if (first == 0) {  // one reading of the clock for both, so the parts never add up to more
      const auto now = std::chrono::steady_clock::now();
      timing.to_first_frame_s = seconds_between(start, now);
      timing.first_chunk_s = seconds_between(decoding, now);
    }
    on_frames_(chunk);
  }
  timing.to_last_frame_s = seconds_since(start);

  memory_ = memory_after(memory_, fresh, tokens);
  timings_.push_back(timing);
  if (options_.on_segment) options_.on_segment(timing);
  return timing;
}

torch::Tensor MotionStream::memory_after(const torch::Tensor& before, const torch::Tensor& fresh, int64_t tokens) const {
  // Keep the newest memory_tokens tokens (a multiple of R): the only history carried.
  const torch::Tensor done = fresh.narrow(2, 0, tokens);
  const torch::Tensor history = before.defined() ? torch::cat({before, done}, 2) : done;
  const int64_t r = generator_.compression();
  const int64_t keep = std::min(generator_.memory_tokens(), history.size(2) / r * r);
  return keep > 0 ? history.narrow(2, history.size(2) - keep, keep).clone() : torch::Tensor();
}

int64_t MotionStream::rewind(int64_t frame) {
  const auto at = std::find_if(boundaries_.begin(), boundaries_.end(), [&](const Boundary& b) { return b.frame >= frame; });
  if (at == boundaries_.end()) return frames_emitted_;
  torch::InferenceMode inference;
  memory_ = memory_after(at->memory_before, at->fresh, at->tokens);
  decoder_ = at->decoder;
  root_ = at->root;
  frames_emitted_ = at->frame;
  boundaries_.erase(at, boundaries_.end());
  return frames_emitted_;
}

int64_t MotionStream::state_elements() const {
  return (memory_.defined() ? memory_.numel() : 0) + decoder_.elements();
}

void Recording::append(const FrameChunk& chunk) {
  const Eigen::Index at = features.rows(), n = chunk.features.rows();
  features.conservativeResize(at + n, Eigen::NoChange);
  features.bottomRows(n) = chunk.features;
  joints.conservativeResize(at + n, Eigen::NoChange);
  joints.bottomRows(n) = chunk.joints;
  if (segments.size() <= static_cast<size_t>(chunk.segment)) segments.push_back({chunk.text, at, at});
  segments.back().end_frame = at + n;
}

motion::FeatureMatrix Recording::segment_features(size_t segment) const {
  const exporter::Segment& s = segments.at(segment);
  return features.middleRows(s.first_frame, s.end_frame - s.first_frame);
}

namespace {

// What the reader thread shares with the streaming thread; it outlives both.
struct Feed {
  std::mutex mutex;
  MotionStream* stream = nullptr;  // null once the streaming side has given up
  std::string error;               // the input's first problem
};

// Parses one line into `into`; blank lines and comments give nothing.
void parse_line(const std::string& line, const std::string& where, std::vector<Instruction>& into) {
  const size_t first = line.find_first_not_of(" \t\r");
  if (first == std::string::npos || line[first] == '#') return;
  into.push_back(parse_instruction(line, where));
}

}  // namespace

void stream_lines(MotionStream& stream, std::istream& input, const std::string& source, bool check_first) {
  std::vector<Instruction> parsed;
  int line_number = 0;
  if (check_first) {
    for (std::string line; std::getline(input, line);) parse_line(line, source + ":" + std::to_string(++line_number), parsed);
    if (parsed.empty()) throw UsageError(source + ": no instructions");
  }
  auto feed = std::make_shared<Feed>();
  feed->stream = &stream;
  const auto push = [feed](std::vector<Instruction>& instructions) {
    std::lock_guard<std::mutex> lock(feed->mutex);
    if (!feed->stream) return false;
    for (auto& instruction : instructions) feed->stream->push(std::move(instruction));
    instructions.clear();
    return true;
  };
  std::thread reader([feed, push, parsed, check_first, &input, source, line_number]() mutable {
    try {
      if (check_first) {
        push(parsed);
      } else {
        for (std::string line; std::getline(input, line);) {
          parse_line(line, source + ":" + std::to_string(++line_number), parsed);
          if (!push(parsed)) return;
        }
      }
    } catch (const UsageError& e) {
      std::lock_guard<std::mutex> lock(feed->mutex);
      feed->error = e.what();
    }
    std::lock_guard<std::mutex> lock(feed->mutex);
    if (feed->stream) feed->stream->close();
  });
  try {
    stream.run();
  } catch (...) {
    {
      std::lock_guard<std::mutex> lock(feed->mutex);
      feed->stream = nullptr;
    }
    // A reader of a file only pushes what it holds; one of a pipe may wait for input forever.
    if (check_first) reader.join();
    else reader.detach();
    throw;
  }
  reader.join();
  if (!feed->error.empty()) throw UsageError(feed->error);
  if (stream.timings().empty()) throw UsageError(source + ": no instructions");
}

}  // namespace ms::stream
