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

}  // namespace

struct PackedMatmul::State {
  int64_t n = 0, k = 0;
  memory weights;      // (K, N) in the kernels' layout
  at::Tensor bias;     // (1, N) float32, or undefined
  std::mutex mutex;    // guards `by_rows` and execution (one scratchpad per primitive)
  std::unordered_map<int64_t, dnnl::matmul> by_rows;

  dnnl::matmul::primitive_desc describe(int64_t rows, const memory::desc& weights_desc) const {
    const memory::desc bias_desc = bias.defined() ? rows_desc(1, n, memory::data_type::f32) : memory::desc();
    return dnnl::matmul::primitive_desc(dnnl::matmul::desc(rows_desc(rows, k, memory::data_type::bf16), weights_desc,
                                                           bias_desc, rows_desc(rows, n, memory::data_type::bf16)),
                                        cpu_engine());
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
    const dnnl::matmul::primitive_desc pd = s.describe(32, any);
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

at::Tensor PackedMatmul::operator()(const at::Tensor& x) const {
  State& s = *state_;
  TORCH_CHECK(x.is_cpu() && x.size(-1) == s.k, "PackedMatmul: a CPU input of ", s.k, " features, got ", x.sizes());
  const at::Tensor rows = x.reshape({-1, s.k}).to(at::kBFloat16).contiguous();
  const int64_t m = rows.size(0);
  std::vector<int64_t> sizes = x.sizes().vec();
  sizes.back() = s.n;
  at::Tensor out = at::empty({m, s.n}, rows.options());
  if (m == 0) return out.view(sizes);
  std::lock_guard<std::mutex> lock(s.mutex);
  auto found = s.by_rows.find(m);
  if (found == s.by_rows.end())
    found = s.by_rows.emplace(m, dnnl::matmul(s.describe(m, s.weights.get_desc()))).first;
  const dnnl::engine& engine = cpu_engine();
  memory source(rows_desc(m, s.k, memory::data_type::bf16), engine, rows.data_ptr());
  memory destination(rows_desc(m, s.n, memory::data_type::bf16), engine, out.data_ptr());
  std::unordered_map<int, memory> arguments{
      {DNNL_ARG_SRC, source}, {DNNL_ARG_WEIGHTS, s.weights}, {DNNL_ARG_DST, destination}};
  if (s.bias.defined())
    arguments.emplace(DNNL_ARG_BIAS, memory(rows_desc(1, s.n, memory::data_type::f32), engine, s.bias.data_ptr()));
  // A CPU stream runs the primitive in the calling thread, on LibTorch's OpenMP threads.
  thread_local dnnl::stream stream(engine);
  found->second.execute(stream, arguments);
  stream.wait();
  return out.view(sizes);
}

bool PackedMatmul::available() { return true; }

#else

struct PackedMatmul::State {};

PackedMatmul::PackedMatmul(const at::Tensor&, const at::Tensor&) {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

at::Tensor PackedMatmul::operator()(const at::Tensor&) const {
  throw std::runtime_error("PackedMatmul: this build has no oneDNN (libdnnl-dev)");
}

bool PackedMatmul::available() { return false; }

#endif

PackedMatmul::~PackedMatmul() = default;

}  // namespace ms::model
