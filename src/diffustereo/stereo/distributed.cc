#include "diffustereo/stereo/distributed.h"

#include <torch/torch.h>

#include <chrono>
#include <cstdlib>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include "diffustereo/util/error.h"

namespace diffustereo {

namespace {

const char* Env(const char* name) {
  const char* v = std::getenv(name);
  return v && *v ? v : nullptr;
}

int EnvInt(const char* name, int fallback) {
  const char* v = Env(name);
  if (!v) return fallback;
  char* end = nullptr;
  const long x = std::strtol(v, &end, 10);
  if (*end != '\0') Fail("environment: {}={} is not an integer", name, v);
  return static_cast<int>(x);
}

std::chrono::milliseconds Millis(double seconds) {
  return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
}

bool IsLoopback(const std::string& addr) {
  return addr == "localhost" || addr.rfind("127.", 0) == 0;
}

}  // namespace

void DistributedOptions::Check() const {
  if (world_size < 1) Fail("train: --world-size must be >= 1");
  if (rank < 0 || rank >= world_size)
    Fail("train: --rank {} is outside 0 ... {}", rank, world_size - 1);
  if (master_port < 1 || master_port > 65535)
    Fail("train: --master-port {} is not a TCP port", master_port);
  if (Enabled() && master_addr.empty()) Fail("train: no --master-addr");
  if (!(timeout_s > 0)) Fail("train: --dist-timeout must be positive");
}

DistributedOptions DistributedFromEnvironment(DistributedOptions o) {
  const DistributedOptions defaults;
  if (o.world_size == defaults.world_size) {
    o.world_size = EnvInt("WORLD_SIZE", EnvInt("SLURM_NTASKS", 1));
    o.rank = EnvInt("RANK", EnvInt("SLURM_PROCID", o.rank));
  }
  if (o.master_addr == defaults.master_addr) {
    if (const char* a = Env("MASTER_ADDR"))
      o.master_addr = a;
    else if (const char* b = Env("SLURM_LAUNCH_NODE_IPADDR"))
      o.master_addr = b;
  }
  if (o.master_port == defaults.master_port) {
    const int job = EnvInt("SLURM_JOB_ID", -1);
    // One port per job, so two jobs on a node do not meet.
    o.master_port =
        EnvInt("MASTER_PORT", job >= 0 ? 20000 + job % 20000 : o.master_port);
  }
  return o;
}

struct DistributedGroup::Impl {
  DistributedOptions options;
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;

  [[noreturn]] void Lost(const std::string& what, int64_t step,
                         const std::exception& e) const {
    Fail(
        "train: rank {} of {}: {} at step {} failed ({}); another rank died, "
        "hung for more than {:.0f} s (--dist-timeout) or cannot be reached. "
        "Restart every rank with --resume to continue from the last "
        "checkpoint",
        options.rank, options.world_size, what, step, e.what(),
        options.timeout_s);
  }
};

DistributedGroup::DistributedGroup(const DistributedOptions& options)
    : impl_(std::make_unique<Impl>()) {
  options.Check();
  impl_->options = options;
  const std::string where =
      fmt::format("{}:{}", options.master_addr, options.master_port);
  try {
    c10d::TCPStoreOptions store;
    store.port = static_cast<uint16_t>(options.master_port);
    store.isServer = options.rank == 0;
    store.numWorkers = options.world_size;
    store.waitWorkers = true;
    store.timeout = Millis(options.timeout_s);
    impl_->store =
        c10::make_intrusive<c10d::TCPStore>(options.master_addr, store);
    auto pg_options =
        c10d::ProcessGroupGloo::Options::create(Millis(options.timeout_s));
    if (const char* iface = std::getenv("GLOO_SOCKET_IFNAME"))
      pg_options->devices.push_back(
          c10d::ProcessGroupGloo::createDeviceForInterface(iface));
    else if (IsLoopback(options.master_addr))
      pg_options->devices.push_back(
          c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
    else
      pg_options->devices.push_back(
          c10d::ProcessGroupGloo::createDefaultDevice());
    pg_options->threads = 1;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(
        impl_->store, options.rank, options.world_size, pg_options);
  } catch (const std::exception& e) {
    Fail(
        "train: rank {} of {} could not join the others at {} within {:.0f} s "
        "(--dist-timeout): {}. Start all {} ranks with the same "
        "--world-size, --master-addr and --master-port",
        options.rank, options.world_size, where, options.timeout_s, e.what(),
        options.world_size);
  }
}

DistributedGroup::~DistributedGroup() = default;

int DistributedGroup::rank() const { return impl_->options.rank; }
int DistributedGroup::world_size() const { return impl_->options.world_size; }

void DistributedGroup::AllReduceSum(std::vector<float>* values, int64_t step) {
  std::vector<at::Tensor> tensors = {torch::from_blob(
      values->data(), {static_cast<int64_t>(values->size())}, torch::kFloat)};
  try {
    impl_->group->allreduce(tensors)->wait();
  } catch (const std::exception& e) {
    impl_->Lost("averaging the gradients", step, e);
  }
}

void DistributedGroup::Barrier(int64_t step) {
  try {
    impl_->group->barrier()->wait();
  } catch (const std::exception& e) {
    impl_->Lost("waiting for the other ranks", step, e);
  }
}

}  // namespace diffustereo
