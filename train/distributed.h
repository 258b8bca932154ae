// Data-parallel jobs of several processes on torch's c10d: where this process stands
// (from the launcher's environment) and a Collective over c10d's Gloo or NCCL process group.
#pragma once
#include <chrono>
#include <memory>
#include <string>

#include "train/collective.h"

namespace ms::train {

// Where this process stands in a job. From torchrun-style variables (RANK, WORLD_SIZE,
// LOCAL_RANK, MASTER_ADDR, MASTER_PORT), else from SLURM's (SLURM_PROCID, SLURM_NTASKS,
// SLURM_LOCALID, the first host of SLURM_JOB_NODELIST; MASTER_PORT or 29500), else a
// world of one. MS_STORE_FILE names a file on a shared filesystem to meet through
// instead of rank 0's TCP store.
struct Rendezvous {
  int64_t rank = 0, world_size = 1, local_rank = 0;
  std::string master_addr = "127.0.0.1";
  int port = 29500;
  std::string store_file;
};

// A malformed or inconsistent variable is a UsageError naming it.
Rendezvous rendezvous_from_environment();

// The GPU a process of a node trains on when the config names no index: its local rank's,
// or the only one it sees where the scheduler bound one GPU a task (srun
// --gpus-per-task=1 gives every task a CUDA_VISIBLE_DEVICES of its own). Neither fitting
// is a UsageError naming both numbers.
int64_t gpu_of_local_rank(int64_t local_rank, int64_t visible_gpus);

// The first host of a SLURM node list: "gpu[03-05,09],cpu1" -> "gpu03".
std::string first_slurm_host(const std::string& nodelist);

// Whether this build has c10d's NCCL process group (a CUDA LibTorch built with NCCL).
bool nccl_built();

// The process group `backend` (config distributed.backend: auto, gloo or nccl) means for
// parameters on `device`: auto is NCCL for CUDA devices where the build has it, Gloo
// otherwise. NCCL asked for on a build without it, or for a device other than CUDA, is a
// UsageError saying so.
std::string resolve_backend(const std::string& backend, const c10::Device& device);

// The job's Collective: the single process for a world of one, else a c10d process group
// (resolve_backend's): Gloo reduces on the CPU (tensors on another device travel through
// it), NCCL on `device`'s GPU. Its operations fail with an error after `timeout` when a
// rank has died or hangs (with Gloo at once when its connection closes), naming the ranks
// that did not answer.
std::shared_ptr<Collective> make_collective(const Rendezvous& where, std::chrono::milliseconds timeout,
                                            const std::string& backend = "gloo",
                                            const c10::Device& device = c10::Device(c10::kCPU));

// make_collective's process group, made even for a world of one (which make_collective
// serves without one): for tests of a backend on a single device.
std::shared_ptr<Collective> make_process_group_collective(const Rendezvous& where, std::chrono::milliseconds timeout,
                                                          const std::string& backend, const c10::Device& device);

}  // namespace ms::train
