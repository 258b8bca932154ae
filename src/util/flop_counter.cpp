#include "src/util/flop_counter.h"

#include <ATen/record_function.h>

#include <atomic>
#include <cstring>
#include <stdexcept>

namespace ms {
namespace {

std::atomic<int64_t> multiply_adds{0};
std::atomic<bool> counting{false};
// Products open in this thread. Autocast runs a product it casts for as a second call of
// the same operator inside the first: only the outermost is counted.
thread_local int open_products = 0;

bool is_counted(const char* name) {
  for (const char* counted : {"aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm", "aten::convolution",
                              "aten::convolution_backward"})
    if (!std::strcmp(name, counted)) return true;
  return false;
}

int64_t product_macs(const c10::IValue& a, const c10::IValue& b) {
  const auto& x = a.toTensor();
  const auto& y = b.toTensor();
  const int64_t batch = x.dim() == 3 ? x.size(0) : 1;
  return batch * x.size(-2) * x.size(-1) * y.size(-1);
}

// A convolution's multiply-adds from aten::convolution's arguments (input, weight, bias,
// stride, padding, dilation, transposed, output_padding, groups): each output element of a
// convolution, or each input element of a transposed one, meets weight.numel() / weight.size(0).
int64_t convolution_macs(c10::ArrayRef<const c10::IValue> args, size_t input, size_t weight_at, size_t stride_at) {
  const at::Tensor& x = args[input].toTensor();
  const at::Tensor& weight = args[weight_at].toTensor();
  const int64_t per_element = weight.numel() / weight.size(0);
  if (args[stride_at + 3].toBool()) return x.numel() * per_element;  // transposed
  const auto stride = args[stride_at].toIntVector(), padding = args[stride_at + 1].toIntVector(),
             dilation = args[stride_at + 2].toIntVector();
  int64_t outputs = x.size(0) * weight.size(0);
  for (size_t d = 0; d < stride.size(); ++d) {
    const int64_t extent = x.size(static_cast<int64_t>(d) + 2) + 2 * padding[d] - dilation[d] * (weight.size(static_cast<int64_t>(d) + 2) - 1) - 1;
    outputs *= extent / stride[d] + 1;
  }
  return outputs * per_element;
}

// Counted as each operator starts, while its arguments are on the stack.
std::unique_ptr<at::ObserverContext> count(const at::RecordFunction& fn) {
  const char* name = fn.name();
  if (!is_counted(name) || open_products++ > 0) return nullptr;
  const auto inputs = fn.inputs();
  int64_t macs = 0;
  if (!std::strcmp(name, "aten::mm") || !std::strcmp(name, "aten::bmm")) {
    macs = product_macs(inputs[0], inputs[1]);
  } else if (!std::strcmp(name, "aten::addmm") || !std::strcmp(name, "aten::baddbmm")) {
    macs = product_macs(inputs[1], inputs[2]);
  } else if (!std::strcmp(name, "aten::convolution")) {
    macs = convolution_macs(inputs, 0, 1, 3);
  } else if (!std::strcmp(name, "aten::convolution_backward")) {
    // (grad_output, input, weight, bias_sizes, stride, ..., output_mask): one product of
    // the forward's size per gradient asked for (input, weight).
    const auto mask = inputs.back().toBoolList();
    macs = ((mask.get(0) ? 1 : 0) + (mask.get(1) ? 1 : 0)) * convolution_macs(inputs, 1, 2, 4);
  }
  if (macs > 0) multiply_adds.fetch_add(macs, std::memory_order_relaxed);
  return nullptr;
}

void close(const at::RecordFunction& fn, at::ObserverContext*) {
  if (is_counted(fn.name())) --open_products;
}

}  // namespace

FlopCounter::FlopCounter() {
  if (counting.exchange(true)) throw std::logic_error("FlopCounter: one is already counting");
  multiply_adds = 0;
  handle_ = at::addGlobalCallback(
      at::RecordFunctionCallback(count, close).needsInputs(true).scopes({at::RecordScope::FUNCTION}));
}

FlopCounter::~FlopCounter() {
  at::removeCallback(handle_);
  counting = false;
}

double FlopCounter::flops() const { return 2.0 * static_cast<double>(multiply_adds.load()); }

}  // namespace ms
