#include "src/kernels/onednn_kernels.h"

#include <ATen/ATen.h>

#include <chrono>
#include <stdexcept>

#ifdef MS_HAVE_ONEDNN
#include <oneapi/dnnl/dnnl.hpp>

#include <list>
#include <map>
#include <mutex>
#include <tuple>
#include <unordered_map>
#include <utility>
#include <vector>

#include "src/kernels/few_row_matmul.h"
#include "src/kernels/kernel_choice.h"
#endif

namespace ms::kernels {

#ifdef MS_HAVE_ONEDNN

namespace {

using dnnl::memory;

const dnnl::engine& cpu_engine() {
  static const dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

// A CPU stream runs primitives in the calling thread, on LibTorch's OpenMP threads.
dnnl::stream& this_thread_stream() {
  thread_local dnnl::stream stream(cpu_engine());
  return stream;
}

memory::desc rows_desc(int64_t rows, int64_t columns, memory::data_type type) {
  return memory::desc({rows, columns}, type, memory::format_tag::ab);
}

// The `capacity` most recently used values by key: a value made for a key not held
// replaces the least recently used. Bounds the JIT-compiled primitives of a long-running
// process that sees many row counts (evaluation batches of every length); streaming
// reuses a few dozen.
template <typename Key, typename Value>
class RecentlyUsed {
 public:
  explicit RecentlyUsed(size_t capacity) : capacity_(capacity) {}

  template <typename Make>
  Value& get(const Key& key, Make make) {
    const auto found = index_.find(key);
    if (found != index_.end()) {
      order_.splice(order_.begin(), order_, found->second);
      return found->second->second;
    }
    order_.emplace_front(key, make());
    index_.emplace(key, order_.begin());
    if (order_.size() > capacity_) {
      index_.erase(order_.back().first);
      order_.pop_back();
    }
    return order_.front().second;
  }
  size_t size() const { return order_.size(); }

 private:
  size_t capacity_;
  std::list<std::pair<Key, Value>> order_;  // most recent first
  std::map<Key, typename std::list<std::pair<Key, Value>>::iterator> index_;
};

// The primitives of one weight differ in the row count and in what follows the product.
enum class Tail { kNone, kGelu, kQuickGelu, kPlusFloat32 };

Tail tail_of(Epilogue epilogue) {
  switch (epilogue) {
    case Epilogue::kGelu: return Tail::kGelu;
    case Epilogue::kQuickGelu: return Tail::kQuickGelu;
    case Epilogue::kNone: break;
  }
  return Tail::kNone;
}

// x (..., K) as contiguous bfloat16 rows.
at::Tensor bfloat16_rows(const at::Tensor& x, int64_t k) {
  TORCH_CHECK(x.is_cpu() && x.dim() >= 1 && x.size(-1) == k, "PackedMatmul: a CPU input of ", k, " features, got ",
              x.sizes());
  return x.reshape({-1, k}).to(at::kBFloat16).contiguous();
}

}  // namespace

struct PackedMatmul::State {
  int64_t n = 0, k = 0;
  std::vector<std::pair<c10::VariableVersion, uint32_t>> watched;  // version counters at packing
  // Products of at most FewRowMatmul::kMaxRows rows run on `few_rows` where the CPU has
  // AVX-512 BF16; the others on `weights`, (K, N) in oneDNN's layout `packed_layout`, packed
  // at the first such product (from `few_rows` where it exists, so that a process that
  // only streams keeps one copy of each weight).
  std::unique_ptr<FewRowMatmul> few_rows;
  memory::desc packed_layout;
  memory weights;
  at::Tensor bias;     // (1, N) float32, or undefined
  std::mutex mutex;  // guards `primitives` and execution (one scratchpad per primitive)
  RecentlyUsed<int64_t, dnnl::matmul> primitives{kMaxCachedPrimitives};  // by rows · 4 + Tail

  dnnl::matmul::primitive_desc describe(int64_t rows, const memory::desc& weights_desc, Tail tail) const {
    const memory::desc bias_desc = bias.defined() ? rows_desc(1, n, memory::data_type::f32) : memory::desc();
    const memory::data_type out = tail == Tail::kPlusFloat32 ? memory::data_type::f32 : memory::data_type::bf16;
    dnnl::post_ops ops;
    if (tail == Tail::kGelu) ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_gelu_erf, 0.0f, 0.0f);
    if (tail == Tail::kQuickGelu) ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_swish, 1.702f, 0.0f);
    if (tail == Tail::kPlusFloat32) ops.append_binary(dnnl::algorithm::binary_add, rows_desc(rows, n, memory::data_type::f32));
    dnnl::primitive_attr attributes;
    attributes.set_post_ops(ops);
    return dnnl::matmul::primitive_desc(
        dnnl::matmul::desc(rows_desc(rows, k, memory::data_type::bf16), weights_desc, bias_desc, rows_desc(rows, n, out)),
        attributes, cpu_engine());
  }

  // `plain` (N, K) bfloat16 values into `weights`.
  void pack(const void* plain) {
    memory source(memory::desc({k, n}, memory::data_type::bf16, memory::format_tag::ba), cpu_engine(),
                  const_cast<void*>(plain));  // (N, K) is (K, N) "ba"
    weights = memory(packed_layout, cpu_engine());
    dnnl::stream stream(cpu_engine());
    dnnl::reorder(source, weights).execute(stream, source, weights);
    stream.wait();
  }

  // epilogue(rows · Wᵀ + b) into `out` (rows, N) in bfloat16, or with `residual` (rows, N)
  // float32, residual + rows · Wᵀ + b in float32.
  void run(const at::Tensor& rows, Epilogue epilogue, at::Tensor& out, const at::Tensor& residual) {
    const int64_t m = rows.size(0);
    if (m == 0) return;
    if (few_rows && m <= FewRowMatmul::kMaxRows) {
      const auto* x = static_cast<const uint16_t*>(rows.data_ptr());
      const KernelClock clock;
      if (residual.defined())
        few_rows->multiply_plus(x, m, residual.data_ptr<float>(), out.data_ptr<float>());
      else
        few_rows->multiply(x, m, epilogue, static_cast<uint16_t*>(out.data_ptr()));
      return;
    }
    const Tail tail = residual.defined() ? Tail::kPlusFloat32 : tail_of(epilogue);
    std::lock_guard<std::mutex> lock(mutex);
    if (!weights) pack(few_rows->unpacked().data());
    const dnnl::matmul& primitive = primitives.get(m * 4 + static_cast<int64_t>(tail),
                                                   [&] { return dnnl::matmul(describe(m, packed_layout, tail)); });
    const dnnl::engine& engine = cpu_engine();
    const memory::data_type out_type = tail == Tail::kPlusFloat32 ? memory::data_type::f32 : memory::data_type::bf16;
    std::unordered_map<int, memory> arguments{
        {DNNL_ARG_SRC, memory(rows_desc(m, k, memory::data_type::bf16), engine, rows.data_ptr())},
        {DNNL_ARG_WEIGHTS, weights},
        {DNNL_ARG_DST, memory(rows_desc(m, n, out_type), engine, out.data_ptr())}};
    if (bias.defined()) arguments.emplace(DNNL_ARG_BIAS, memory(rows_desc(1, n, memory::data_type::f32), engine, bias.data_ptr()));
    if (tail == Tail::kPlusFloat32)
      arguments.emplace(DNNL_ARG_ATTR_MULTIPLE_POST_OP(0) | DNNL_ARG_SRC_1,
                        memory(rows_desc(m, n, memory::data_type::f32), engine, residual.data_ptr()));
    dnnl::stream& stream = this_thread_stream();
    const KernelClock clock;
    primitive.execute(stream, arguments);
    stream.wait();
  }
};

PackedMatmul::PackedMatmul(const at::Tensor& weight, const at::Tensor& bias, const at::Tensor& made_from)
    : state_(std::make_unique<State>()) {
  TORCH_CHECK(weight.dim() == 2 && weight.is_cpu(), "PackedMatmul: a (N, K) CPU weight, got ", weight.sizes());
  State& s = *state_;
  for (const at::Tensor* source : {&made_from, &bias})
    if (source->defined() && !source->is_inference()) {
      const c10::VariableVersion& counter = source->unsafeGetTensorImpl()->version_counter();
      s.watched.emplace_back(counter, counter.current_version());
    }
  s.n = weight.size(0);
  s.k = weight.size(1);
  if (bias.defined()) s.bias = bias.detach().to(at::kFloat).contiguous().view({1, s.n});
  try {
    // The layout the kernels want does not depend on the row count (checked for 1 to 4,096).
    const memory::desc any({s.k, s.n}, memory::data_type::bf16, memory::format_tag::any);
    s.packed_layout = s.describe(32, any, Tail::kNone).weights_desc();
    const at::Tensor plain = weight.detach().to(at::kBFloat16).contiguous();
    if (FewRowMatmul::supported())
      s.few_rows = std::make_unique<FewRowMatmul>(static_cast<const uint16_t*>(plain.data_ptr()),
                                                  s.bias.defined() ? s.bias.data_ptr<float>() : nullptr, s.n, s.k);
    else
      s.pack(plain.data_ptr());
  } catch (const dnnl::error& e) {
    throw std::runtime_error(std::string("oneDNN cannot pack a ") + std::to_string(s.n) + " x " + std::to_string(s.k) +
                             " bfloat16 weight: " + e.what());
  }
}

at::Tensor PackedMatmul::operator()(const at::Tensor& x, Epilogue epilogue) const {
  const at::Tensor rows = bfloat16_rows(x, state_->k);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = state_->n;
  at::Tensor out = at::empty({rows.size(0), state_->n}, rows.options());
  state_->run(rows, epilogue, out, at::Tensor());
  return out.view(sizes);
}

at::Tensor PackedMatmul::plus(const at::Tensor& x, const at::Tensor& residual) const {
  const at::Tensor rows = bfloat16_rows(x, state_->k);
  TORCH_CHECK(residual.numel() == rows.size(0) * state_->n && residual.size(-1) == state_->n,
              "PackedMatmul: a residual of ", rows.size(0), " x ", state_->n, " values, got ", residual.sizes());
  const at::Tensor added = residual.reshape({-1, state_->n}).to(at::kFloat).contiguous();
  at::Tensor out = at::empty({rows.size(0), state_->n}, added.options());
  state_->run(rows, Epilogue::kNone, out, added);
  return out.view(residual.sizes());
}

const FewRowMatmul* PackedMatmul::few_row_kernels(int64_t rows) const {
  return rows <= FewRowMatmul::kMaxRows ? state_->few_rows.get() : nullptr;
}

size_t PackedMatmul::cached_primitives() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->primitives.size();
}

bool PackedMatmul::is_current() const {
  for (const auto& [counter, version] : state_->watched)
    if (counter.current_version() != version) return false;
  return true;
}

bool PackedMatmul::available() { return kernels_enabled(); }

namespace {

// The three primitives of one attention shape.
struct AttentionPrimitives {
  dnnl::matmul scores, mix;
  dnnl::softmax_v2_forward softmax;
};

std::mutex attention_mutex;  // guards attention_cache() and execution (one scratchpad per primitive)

// (heads · batch, queries, keys, head width, bias rows, scale)
using AttentionShape = std::tuple<int64_t, int64_t, int64_t, int64_t, int64_t, float>;

RecentlyUsed<AttentionShape, AttentionPrimitives>& attention_cache() {
  static RecentlyUsed<AttentionShape, AttentionPrimitives> cache(kMaxCachedAttentionShapes);
  return cache;
}

}  // namespace

at::Tensor attention_core(const at::Tensor& q_in, const at::Tensor& k_in, const at::Tensor& v_in, const at::Tensor& bias_in,
                          double scale) {
  TORCH_CHECK(q_in.dim() == 3 && k_in.dim() == 3 && v_in.sizes() == k_in.sizes() && q_in.size(0) == k_in.size(0) &&
                  q_in.size(2) == k_in.size(2) && q_in.is_cpu(),
              "attention_core: q (N, T, D), k and v (N, S, D) on the CPU, got ", q_in.sizes(), ", ", k_in.sizes(), ", ",
              v_in.sizes());
  const int64_t n = q_in.size(0), t = q_in.size(1), s = k_in.size(1), d = q_in.size(2);
  const int64_t bias_rows = bias_in.defined() ? bias_in.size(1) : 0;
  TORCH_CHECK(!bias_in.defined() || (bias_in.dim() == 3 && bias_in.size(0) == n && (bias_rows == 1 || bias_rows == t) &&
                                     bias_in.size(2) == s),
              "attention_core: a bias (", n, ", 1 or ", t, ", ", s, "), got ", bias_in.sizes());
  const at::Tensor q = q_in.to(at::kBFloat16).contiguous(), k = k_in.to(at::kBFloat16).contiguous(),
                   v = v_in.to(at::kBFloat16).contiguous();
  const at::Tensor bias = bias_in.defined() ? bias_in.to(at::kFloat).contiguous() : at::Tensor();
  at::Tensor out = at::empty({n, t, d}, q.options());
  if (out.numel() == 0) return out;

  using dt = memory::data_type;
  const memory::desc q_desc({n, t, d}, dt::bf16, memory::format_tag::abc);
  const memory::desc k_t_desc({n, d, s}, dt::bf16, memory::dims{s * d, 1, d});  // kᵀ as a view of k
  const memory::desc scores_desc({n, t, s}, dt::f32, memory::format_tag::abc);
  const memory::desc weights_desc({n, t, s}, dt::bf16, memory::format_tag::abc);
  const memory::desc v_desc({n, s, d}, dt::bf16, memory::format_tag::abc);
  const memory::desc out_desc({n, t, d}, dt::bf16, memory::format_tag::abc);
  const memory::desc bias_desc =
      bias.defined() ? memory::desc({n, bias_rows, s}, dt::f32, memory::format_tag::abc) : memory::desc();

  std::lock_guard<std::mutex> lock(attention_mutex);
  const AttentionShape shape(n, t, s, d, bias_rows, static_cast<float>(scale));
  const AttentionPrimitives& primitives = attention_cache().get(shape, [&] {
    const dnnl::engine& engine = cpu_engine();
    dnnl::primitive_attr scaled;
    scaled.set_output_scales(0, {static_cast<float>(scale)});
    if (bias.defined()) {
      dnnl::post_ops ops;
      ops.append_binary(dnnl::algorithm::binary_add, bias_desc);
      scaled.set_post_ops(ops);
    }
    return AttentionPrimitives{
        dnnl::matmul(dnnl::matmul::primitive_desc(dnnl::matmul::desc(q_desc, k_t_desc, scores_desc), scaled, engine)),
        dnnl::matmul(dnnl::matmul::primitive_desc(dnnl::matmul::desc(weights_desc, v_desc, out_desc), engine)),
        dnnl::softmax_v2_forward(dnnl::softmax_v2_forward::primitive_desc(
            dnnl::softmax_v2_forward::desc(dnnl::prop_kind::forward_inference, dnnl::algorithm::softmax_accurate,
                                           scores_desc, weights_desc, /*axis=*/2),
            engine))};
  });
  const dnnl::engine& engine = cpu_engine();
  at::Tensor scores = at::empty({n, t, s}, q.options().dtype(at::kFloat));
  at::Tensor weights = at::empty({n, t, s}, q.options());
  const memory scores_memory(scores_desc, engine, scores.data_ptr()), weights_memory(weights_desc, engine, weights.data_ptr());
  std::unordered_map<int, memory> score_arguments{{DNNL_ARG_SRC, memory(q_desc, engine, q.data_ptr())},
                                                  {DNNL_ARG_WEIGHTS, memory(k_t_desc, engine, k.data_ptr())},
                                                  {DNNL_ARG_DST, scores_memory}};
  if (bias.defined())
    score_arguments.emplace(DNNL_ARG_ATTR_MULTIPLE_POST_OP(0) | DNNL_ARG_SRC_1, memory(bias_desc, engine, bias.data_ptr()));
  dnnl::stream& stream = this_thread_stream();
  const KernelClock clock;
  primitives.scores.execute(stream, score_arguments);
  primitives.softmax.execute(stream, {{DNNL_ARG_SRC, scores_memory}, {DNNL_ARG_DST, weights_memory}});
  primitives.mix.execute(stream, {{DNNL_ARG_SRC, weights_memory},
                                  {DNNL_ARG_WEIGHTS, memory(v_desc, engine, v.data_ptr())},
                                  {DNNL_ARG_DST, memory(out_desc, engine, out.data_ptr())}});
  stream.wait();
  return out;
}

size_t cached_attention_shapes() {
  std::lock_guard<std::mutex> lock(attention_mutex);
  return attention_cache().size();
}

#else

struct PackedMatmul::State {};

PackedMatmul::PackedMatmul(const at::Tensor&, const at::Tensor&, const at::Tensor&) {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

at::Tensor PackedMatmul::operator()(const at::Tensor&, Epilogue) const {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

at::Tensor PackedMatmul::plus(const at::Tensor&, const at::Tensor&) const {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

size_t PackedMatmul::cached_primitives() const { return 0; }

const FewRowMatmul* PackedMatmul::few_row_kernels(int64_t) const { return nullptr; }

bool PackedMatmul::is_current() const { return false; }

bool PackedMatmul::available() { return false; }

at::Tensor attention_core(const at::Tensor&, const at::Tensor&, const at::Tensor&, const at::Tensor&, double) {
  throw std::runtime_error("attention_core: this build has no oneDNN (libdnnl-dev)");
}

size_t cached_attention_shapes() { return 0; }

#endif

namespace {
thread_local double kernel_seconds = 0;
}  // namespace

KernelClock::KernelClock() : start_(std::chrono::steady_clock::now()) {}

KernelClock::~KernelClock() {
  kernel_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

double kernel_seconds_on_this_thread() { return kernel_seconds; }

PackedMatmul::PackedMatmul(const at::Tensor& weight, const at::Tensor& bias) : PackedMatmul(weight, bias, weight) {}

PackedMatmul::~PackedMatmul() = default;

std::shared_ptr<const PackedMatmul> PackedMatmul::for_inference(const at::Tensor& weight, const at::Tensor& bias) {
  return for_inference(weight, bias, weight);
}

std::shared_ptr<const PackedMatmul> PackedMatmul::for_inference(const at::Tensor& weight, const at::Tensor& bias,
                                                                const at::Tensor& made_from) {
  if (!available() || !weight.is_cpu()) return nullptr;
  return std::make_shared<const PackedMatmul>(weight, bias, made_from);
}

}  // namespace ms::kernels
