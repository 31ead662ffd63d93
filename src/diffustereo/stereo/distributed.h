// Data-parallel training across processes: LibTorch's c10d with the Gloo
// backend over TCP. Every rank holds the same weights, draws its own pairs
// and patches, and the gradients are averaged each step, so N ranks train
// like one process with an N times larger batch. No torch in this header.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace diffustereo {

struct DistributedOptions {
  int world_size = 1;  // 1: not distributed
  int rank = 0;        // 0 ... world_size - 1; rank 0 writes the checkpoints
  std::string master_addr = "127.0.0.1";  // where rank 0 listens
  int master_port = 29500;
  // A rank that does not join, or a collective that does not complete, within
  // this time stops the run (a rank died or hangs). It must cover rank 0's
  // validation, which the others wait for.
  double timeout_s = 1800;
  bool Enabled() const { return world_size > 1; }
  void Check() const;
};

// Fills the fields that are still at their defaults from the environment:
// WORLD_SIZE / RANK / MASTER_ADDR / MASTER_PORT (torchrun's names), else the
// Slurm task layout of `srun` (SLURM_NTASKS, SLURM_PROCID,
// SLURM_LAUNCH_NODE_IPADDR, a port derived from SLURM_JOB_ID).
DistributedOptions DistributedFromEnvironment(DistributedOptions options);

class DistributedGroup {
 public:
  // Connects to the other ranks (rank 0 hosts the rendezvous store); fails
  // with a clear message when they do not all join within the timeout.
  explicit DistributedGroup(const DistributedOptions& options);
  ~DistributedGroup();
  DistributedGroup(const DistributedGroup&) = delete;
  DistributedGroup& operator=(const DistributedGroup&) = delete;

  int rank() const;
  int world_size() const;
  // Sums `values` over all ranks, in place (the same length on every rank).
  // A rank that died or a timeout becomes an error naming the step.
  void AllReduceSum(std::vector<float>* values, int64_t step);
  // Waits for every rank (e.g. while rank 0 validates and saves).
  void Barrier(int64_t step);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace diffustereo
