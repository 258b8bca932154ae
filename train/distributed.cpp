#include "train/distributed.h"

#include <fmt/format.h>
#include <torch/csrc/distributed/c10d/FileStore.hpp>
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef MS_HAVE_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include <cstdlib>
#include <functional>
#include <optional>
#include <regex>
#include <thread>

#include "src/util/error.h"
#include "src/util/libtorch_compat.h"

namespace ms::train {

namespace {

std::optional<std::string> environment(const char* name) {
  const char* value = std::getenv(name);
  if (!value || !*value) return std::nullopt;
  return std::string(value);
}

int64_t integer_variable(const char* name, int64_t low, int64_t high) {
  const std::string text = *environment(name);
  size_t used = 0;
  int64_t value = 0;
  try {
    value = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || value < low || value > high)
    throw UsageError("environment variable " + std::string(name) + "='" + text + "': expected an integer in [" +
                     std::to_string(low) + ", " + std::to_string(high) + "]");
  return value;
}

// Collectives in buckets of at most this many floats: fewer, larger messages than one per
// parameter, without a copy of the whole model at once.
constexpr int64_t kBucketElements = int64_t(1) << 22;  // 16 MiB of float32

// The rendezvous: a file on a shared filesystem, or rank 0's TCP store.
c10::intrusive_ptr<c10d::Store> make_store(const Rendezvous& where, std::chrono::milliseconds timeout) {
  if (!where.store_file.empty())
    return c10::make_intrusive<c10d::FileStore>(where.store_file, static_cast<int>(where.world_size));
  c10d::TCPStoreOptions options;
  options.port = static_cast<std::uint16_t>(where.port);
  options.isServer = where.rank == 0;
  options.numWorkers = static_cast<std::size_t>(where.world_size);
  options.timeout = timeout;
  try {
    return c10::make_intrusive<c10d::TCPStore>(where.master_addr, options);
  } catch (const c10::Error& e) {
    // LibTorch 2.x asks for its libuv server by default; builds without libuv (Debian's)
    // refuse that request, and their classic server is the one they have.
    if (std::string(e.what()).find("libuv") == std::string::npos || !compat::request_libuv(options, false)) throw;
    return c10::make_intrusive<c10d::TCPStore>(where.master_addr, options);
  }
}

// A Collective over one of c10d's process groups (Gloo's or NCCL's). Gradients travel in
// buckets on `bucket_device`: the CPU for Gloo, the rank's GPU for NCCL.
template <typename Group>
class ProcessGroupCollective final : public Collective {
 public:
  ProcessGroupCollective(const Rendezvous& where, std::chrono::milliseconds timeout,
                         c10::intrusive_ptr<c10d::Store> store, c10::intrusive_ptr<Group> group, c10::Device bucket_device)
      : rank_(where.rank),
        world_size_(where.world_size),
        timeout_(timeout),
        store_(std::move(store)),
        group_(std::move(group)),
        bucket_device_(bucket_device) {}

  int64_t rank() const override { return rank_; }
  int64_t world_size() const override { return world_size_; }
  int64_t bytes_communicated() const override { return bytes_; }

  void all_reduce_sum(std::vector<torch::Tensor>& tensors) override {
    in_buckets(tensors, "all-reduce", [this](std::vector<at::Tensor>& bucket) { return group_->allreduce(bucket); });
  }

  void broadcast_from_first(std::vector<torch::Tensor>& tensors) override {
    in_buckets(tensors, "broadcast", [this](std::vector<at::Tensor>& bucket) { return group_->broadcast(bucket); });
  }

 private:
  using Operation = std::function<c10::intrusive_ptr<c10d::Work>(std::vector<at::Tensor>&)>;

  // Flattens into float32 buckets on the group's device, runs the operation on each,
  // copies back.
  void in_buckets(std::vector<torch::Tensor>& tensors, const char* what, const Operation& operation) {
    torch::NoGradGuard no_grad;  // parameters are written in place
    size_t first = 0;
    while (first < tensors.size()) {
      size_t last = first;
      int64_t elements = 0;
      while (last < tensors.size() && (last == first || elements + tensors[last].numel() <= kBucketElements))
        elements += tensors[last++].numel();
      std::vector<torch::Tensor> flat;
      for (size_t i = first; i < last; ++i)
        flat.push_back(tensors[i].detach().to(bucket_device_, torch::kFloat).reshape(-1));
      std::vector<at::Tensor> bucket = {torch::cat(flat)};
      bytes_ += bucket[0].numel() * static_cast<int64_t>(sizeof(float));
      run(what, bucket, operation);
      int64_t offset = 0;
      for (size_t i = first; i < last; ++i) {
        const int64_t n = tensors[i].numel();
        tensors[i].copy_(bucket[0].narrow(0, offset, n).view(tensors[i].sizes()));
        offset += n;
      }
      first = last;
    }
  }

  // Every rank counts its collective calls in the store (its heartbeat). When a call fails,
  // the rank says so in the store and waits a moment for the others to say the same:
  // those that stay silent died or hang.
  void run(const char* what, std::vector<at::Tensor>& bucket, const Operation& operation) {
    try {
      store_->add(counter(rank_), 1);
      ++calls_;
      operation(bucket)->wait();
    } catch (const std::exception& e) {
      const std::string error = e.what();
      throw DataError("rank " + std::to_string(rank_) + " of " + std::to_string(world_size_) + ": " + what +
                      " failed: " + silent_ranks() + "; distributed.timeout " + std::to_string(timeout_.count() / 1000) +
                      " s; " + error.substr(0, error.find('\n')));
    }
  }

  static std::string counter(int64_t rank) { return "calls/" + std::to_string(rank); }
  static std::string failed(int64_t rank) { return "failed/" + std::to_string(rank); }

  std::string silent_ranks() {
    std::vector<int64_t> silent;
    try {
      store_->setTimeout(std::chrono::seconds(5));
      store_->set(failed(rank_), std::vector<uint8_t>{1});
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(3);
      do {
        silent.clear();
        for (int64_t r = 0; r < world_size_; ++r)
          if (r != rank_ && !store_->check({failed(r)})) silent.push_back(r);
        if (silent.empty()) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      } while (std::chrono::steady_clock::now() < deadline);
      std::string text;
      for (int64_t r : silent)
        text += (text.empty() ? "" : ", ") + fmt::format("rank {} did not answer (it died or hangs, at collective call "
                                                         "{}; this rank at {})", r, store_->add(counter(r), 0), calls_);
      return text.empty() ? "every rank failed in this call" : text;
    } catch (const std::exception&) {
      return rank_ == 0 ? "the store this rank holds failed"
                        : "rank 0 did not answer (it died or hangs; its store at MASTER_ADDR is gone)";
    }
  }

  int64_t rank_, world_size_;
  std::chrono::milliseconds timeout_;
  int64_t calls_ = 0, bytes_ = 0;
  c10::intrusive_ptr<c10d::Store> store_;
  c10::intrusive_ptr<Group> group_;
  c10::Device bucket_device_;
};

std::shared_ptr<Collective> make_gloo_collective(const Rendezvous& where, std::chrono::milliseconds timeout) {
  auto store = make_store(where, timeout);
  auto options = c10d::ProcessGroupGloo::Options::create(timeout);
  options->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
  // The group gets its own view of the store: its keys never meet the call counters.
  auto group = c10::make_intrusive<c10d::ProcessGroupGloo>(c10::make_intrusive<c10d::PrefixStore>("group", store),
                                                          static_cast<int>(where.rank),
                                                          static_cast<int>(where.world_size), options);
  return std::make_shared<ProcessGroupCollective<c10d::ProcessGroupGloo>>(where, timeout, store, group, torch::kCPU);
}

#ifdef MS_HAVE_NCCL
std::shared_ptr<Collective> make_nccl_collective(const Rendezvous& where, std::chrono::milliseconds timeout,
                                                 c10::Device device) {
  // A collective that outlasts the timeout then throws from wait() (and this rank names the
  // silent ones, as with Gloo) instead of NCCL's watchdog ending the process. The variable
  // is LibTorch 2.x's name and 1.13's; a value the user set is kept.
  setenv("TORCH_NCCL_BLOCKING_WAIT", "1", 0);
  setenv("NCCL_BLOCKING_WAIT", "1", 0);
  auto store = make_store(where, timeout);
  auto options = c10d::ProcessGroupNCCL::Options::create();
  options->timeout = timeout;
  auto group = c10::make_intrusive<c10d::ProcessGroupNCCL>(c10::make_intrusive<c10d::PrefixStore>("group", store),
                                                          static_cast<int>(where.rank),
                                                          static_cast<int>(where.world_size), options);
  return std::make_shared<ProcessGroupCollective<c10d::ProcessGroupNCCL>>(where, timeout, store, group, device);
}
#endif

}  // namespace

int64_t gpu_of_local_rank(int64_t local_rank, int64_t visible_gpus) {
  if (visible_gpus == 1) return 0;
  if (local_rank < visible_gpus) return local_rank;
  throw UsageError("local rank " + std::to_string(local_rank) + " has no GPU of its own: this process sees " +
                   std::to_string(visible_gpus) +
                   " CUDA devices; start one process per GPU of the node, bind one GPU a task, or set device: cuda:N");
}

std::string first_slurm_host(const std::string& nodelist) {
  // The first entry: a name with an optional bracketed range list, up to a top-level comma.
  std::smatch m;
  if (!std::regex_search(nodelist, m, std::regex(R"(^([^,\[]+)(\[([^\]]*)\])?)")))
    throw UsageError("SLURM_JOB_NODELIST='" + nodelist + "': no host in it");
  std::string host = m[1];
  if (m[2].matched) {
    std::smatch first;
    const std::string ranges = m[3];
    if (!std::regex_search(ranges, first, std::regex(R"(^([0-9]+))")))
      throw UsageError("SLURM_JOB_NODELIST='" + nodelist + "': cannot read its range '" + ranges + "'");
    host += first[1].str();  // keeps the zero padding: gpu[03-05] -> gpu03
  }
  return host;
}

Rendezvous rendezvous_from_environment() {
  Rendezvous where;
  if (environment("WORLD_SIZE")) {
    where.world_size = integer_variable("WORLD_SIZE", 1, 1 << 20);
    if (!environment("RANK")) throw UsageError("environment variable WORLD_SIZE is set but RANK is not");
    where.rank = integer_variable("RANK", 0, where.world_size - 1);
    where.local_rank = environment("LOCAL_RANK") ? integer_variable("LOCAL_RANK", 0, 1 << 20) : where.rank;
    if (auto addr = environment("MASTER_ADDR")) where.master_addr = *addr;
  } else if (environment("SLURM_NTASKS") && environment("SLURM_PROCID")) {
    where.world_size = integer_variable("SLURM_NTASKS", 1, 1 << 20);
    where.rank = integer_variable("SLURM_PROCID", 0, where.world_size - 1);
    where.local_rank = environment("SLURM_LOCALID") ? integer_variable("SLURM_LOCALID", 0, 1 << 20) : 0;
    if (auto addr = environment("MASTER_ADDR")) where.master_addr = *addr;
    else if (auto nodes = environment("SLURM_JOB_NODELIST")) where.master_addr = first_slurm_host(*nodes);
  }
  if (environment("MASTER_PORT")) where.port = static_cast<int>(integer_variable("MASTER_PORT", 1, 65535));
  if (auto file = environment("MS_STORE_FILE")) where.store_file = *file;
  return where;
}

bool nccl_built() {
#ifdef MS_HAVE_NCCL
  return true;
#else
  return false;
#endif
}

std::string resolve_backend(const std::string& backend, const c10::Device& device) {
  if (backend == "auto") return device.is_cuda() && nccl_built() ? "nccl" : "gloo";
  if (backend == "gloo") return backend;
  if (backend != "nccl") throw UsageError("distributed.backend: expected auto, gloo or nccl, got '" + backend + "'");
  if (!nccl_built())
    throw UsageError("distributed.backend nccl: this build has no NCCL (it needs a CUDA LibTorch built with NCCL; "
                     "gloo works on every build)");
  if (!device.is_cuda())
    throw UsageError("distributed.backend nccl: the device is " + device.str() + ", and NCCL reduces CUDA tensors only "
                     "(use gloo or auto)");
  return backend;
}

std::shared_ptr<Collective> make_process_group_collective(const Rendezvous& where, std::chrono::milliseconds timeout,
                                                          const std::string& backend, const c10::Device& device) {
#ifdef MS_HAVE_NCCL
  if (resolve_backend(backend, device) == "nccl") return make_nccl_collective(where, timeout, device);
#else
  resolve_backend(backend, device);
#endif
  return make_gloo_collective(where, timeout);
}

std::shared_ptr<Collective> make_collective(const Rendezvous& where, std::chrono::milliseconds timeout,
                                            const std::string& backend, const c10::Device& device) {
  resolve_backend(backend, device);  // a wrong choice fails in a world of one too
  if (where.world_size == 1) return single_process();
  return make_process_group_collective(where, timeout, backend, device);
}

}  // namespace ms::train
