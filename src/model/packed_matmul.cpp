#include "src/model/packed_matmul.h"

#include <ATen/ATen.h>

#include <stdexcept>

#ifdef MS_HAVE_ONEDNN
#include <oneapi/dnnl/dnnl.hpp>

#include <mutex>
#include <unordered_map>
#endif

namespace ms::model {

#ifdef MS_HAVE_ONEDNN

namespace {

using dnnl::memory;

const dnnl::engine& cpu_engine() {
  static const dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

memory::desc rows_desc(int64_t rows, int64_t columns, memory::data_type type) {
  return memory::desc({rows, columns}, type, memory::format_tag::ab);
}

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
  memory weights;      // (K, N) in the kernels' layout
  at::Tensor bias;     // (1, N) float32, or undefined
  std::mutex mutex;    // guards `primitives` and execution (one scratchpad per primitive)
  std::unordered_map<int64_t, dnnl::matmul> primitives;  // by rows · 4 + Tail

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

  // rows · Wᵀ + b, through `tail`, into `out` (rows, N); `residual` for kPlusFloat32.
  void run(const at::Tensor& rows, Tail tail, at::Tensor& out, const at::Tensor& residual) {
    const int64_t m = rows.size(0);
    if (m == 0) return;
    std::lock_guard<std::mutex> lock(mutex);
    const int64_t key = m * 4 + static_cast<int64_t>(tail);
    auto found = primitives.find(key);
    if (found == primitives.end()) found = primitives.emplace(key, dnnl::matmul(describe(m, weights.get_desc(), tail))).first;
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
    // A CPU stream runs the primitive in the calling thread, on LibTorch's OpenMP threads.
    thread_local dnnl::stream stream(engine);
    found->second.execute(stream, arguments);
    stream.wait();
  }
};

PackedMatmul::PackedMatmul(const at::Tensor& weight, const at::Tensor& bias) : state_(std::make_unique<State>()) {
  TORCH_CHECK(weight.dim() == 2 && weight.is_cpu(), "PackedMatmul: a (N, K) CPU weight, got ", weight.sizes());
  State& s = *state_;
  s.n = weight.size(0);
  s.k = weight.size(1);
  if (bias.defined()) s.bias = bias.detach().to(at::kFloat).contiguous().view({1, s.n});
  try {
    // The layout the kernels want does not depend on the row count (checked for 1 to 4,096).
    const memory::desc any({s.k, s.n}, memory::data_type::bf16, memory::format_tag::any);
    const dnnl::matmul::primitive_desc pd = s.describe(32, any, Tail::kNone);
    const at::Tensor plain = weight.detach().to(at::kBFloat16).contiguous();  // (N, K) is (K, N) "ba"
    memory source(memory::desc({s.k, s.n}, memory::data_type::bf16, memory::format_tag::ba), cpu_engine(),
                  plain.data_ptr());
    s.weights = memory(pd.weights_desc(), cpu_engine());
    dnnl::stream stream(cpu_engine());
    dnnl::reorder(source, s.weights).execute(stream, source, s.weights);
    stream.wait();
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
  state_->run(rows, tail_of(epilogue), out, at::Tensor());
  return out.view(sizes);
}

at::Tensor PackedMatmul::plus(const at::Tensor& x, const at::Tensor& residual) const {
  const at::Tensor rows = bfloat16_rows(x, state_->k);
  TORCH_CHECK(residual.numel() == rows.size(0) * state_->n && residual.size(-1) == state_->n,
              "PackedMatmul: a residual of ", rows.size(0), " x ", state_->n, " values, got ", residual.sizes());
  const at::Tensor added = residual.reshape({-1, state_->n}).to(at::kFloat).contiguous();
  at::Tensor out = at::empty({rows.size(0), state_->n}, added.options());
  state_->run(rows, Tail::kPlusFloat32, out, added);
  return out.view(residual.sizes());
}

bool PackedMatmul::available() { return true; }

#else

struct PackedMatmul::State {};

PackedMatmul::PackedMatmul(const at::Tensor&, const at::Tensor&) {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

at::Tensor PackedMatmul::operator()(const at::Tensor&, Epilogue) const {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

at::Tensor PackedMatmul::plus(const at::Tensor&, const at::Tensor&) const {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

bool PackedMatmul::available() { return false; }

#endif

PackedMatmul::~PackedMatmul() = default;

}  // namespace ms::model
