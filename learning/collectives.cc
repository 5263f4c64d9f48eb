#include "learning/collectives.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>

#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef BEVEL_WITH_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace bevel::learning {
namespace {

std::chrono::milliseconds Millis(double seconds) {
  return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
}

std::string HostName() {
  char name[256] = {0};
  if (gethostname(name, sizeof(name) - 1) != 0) return "unknown-host";
  return name;
}

// Running (not exited, not a zombie waiting for its parent).
bool ProcessAlive(int pid) {
  if (kill(pid, 0) != 0) return errno != ESRCH;
  std::FILE* f = std::fopen(absl::StrCat("/proc/", pid, "/stat").c_str(), "r");
  if (f == nullptr) return true;  // no /proc: assume alive
  char state = '?';
  // pid (comm) state ...; comm may hold spaces, so read after the last ')'.
  char line[512] = {0};
  const size_t n = std::fread(line, 1, sizeof(line) - 1, f);
  std::fclose(f);
  const char* close = nullptr;
  for (size_t i = 0; i < n; ++i) {
    if (line[i] == ')') close = line + i;
  }
  if (close != nullptr && close[1] == ' ') state = close[2];
  return state != 'Z' && state != 'X';
}

}  // namespace

Collectives::~Collectives() = default;

std::string Collectives::backend() const { return group_ ? group_->getBackendName() : "none"; }

absl::StatusOr<std::unique_ptr<Collectives>> Collectives::Connect(const DistributedEnv& env,
                                                                  bool cuda) {
  std::unique_ptr<Collectives> c(new Collectives(env));
  const auto timeout = Millis(env.timeout_s);
  try {
    c10d::TCPStoreOptions options;
    options.port = static_cast<uint16_t>(env.master_port);
    options.isServer = env.rank == 0;
    options.numWorkers = env.world_size;
    options.waitWorkers = true;
    options.timeout = timeout;
    c->store_ = c10::make_intrusive<c10d::TCPStore>(env.master_addr, options);
    // Who is who, so that a failure can say which rank went away.
    const std::string me = absl::StrCat(HostName(), " ", getpid());
    c->store_->set(absl::StrCat("bevel/peer/", env.rank),
                   std::vector<uint8_t>(me.begin(), me.end()));
    for (int r = 0; r < env.world_size; ++r) {
      const std::vector<uint8_t> v = c->store_->get(absl::StrCat("bevel/peer/", r));
      const std::vector<std::string> parts = absl::StrSplit(std::string(v.begin(), v.end()), ' ');
      int pid = -1;
      if (parts.size() != 2 || !absl::SimpleAtoi(parts[1], &pid)) pid = -1;
      c->peers_.emplace_back(parts.empty() ? "" : parts[0], pid);
    }
    auto prefixed = c10::make_intrusive<c10d::PrefixStore>("bevel/group", c->store_);
#ifdef BEVEL_WITH_NCCL
    if (cuda) {
      auto nccl_options = c10d::ProcessGroupNCCL::Options::create();
      nccl_options->timeout = timeout;
      c->group_ = c10::make_intrusive<c10d::ProcessGroupNCCL>(prefixed, env.rank, env.world_size,
                                                              nccl_options);
      return c;
    }
#endif
    if (cuda) {
      return absl::FailedPreconditionError(
          "data-parallel training on CUDA needs a CUDA LibTorch (NCCL): build with "
          "--repo_env=BEVEL_LIBTORCH=/path/to/libtorch (docs/distributed.md)");
    }
    auto gloo = c10d::ProcessGroupGloo::Options::create(timeout);
    gloo->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(
        env.master_addr == "localhost" ? "127.0.0.1" : env.master_addr));
    c->group_ =
        c10::make_intrusive<c10d::ProcessGroupGloo>(prefixed, env.rank, env.world_size, gloo);
  } catch (const std::exception& e) {
    return absl::UnavailableError(absl::StrCat(
        "rank ", env.rank, " of ", env.world_size, ": the rendezvous at ", env.master_addr, ":",
        env.master_port, " failed within ", env.timeout_s, " s: ", e.what()));
  }
  return c;
}

absl::Status Collectives::Failure(const std::string& what, const std::exception& e) const {
  return Failure(what, std::string(e.what()));
}

absl::Status Collectives::Failure(const std::string& what, const std::string& what_c10d) const {
  std::vector<std::string> gone;
  const std::string host = HostName();
  // A peer's socket closes as it dies, a moment before its process is gone: look for up to 2 s.
  for (int attempt = 0; attempt < 20 && gone.empty(); ++attempt) {
    if (attempt > 0) usleep(100 * 1000);
    for (int r = 0; r < static_cast<int>(peers_.size()); ++r) {
      if (r == env_.rank || peers_[r].first != host || peers_[r].second <= 0) continue;
      if (!ProcessAlive(peers_[r].second)) {
        gone.push_back(absl::StrCat("rank ", r, " (pid ", peers_[r].second, ") has exited"));
      }
    }
  }
  std::string message = what_c10d;
  if (const size_t newline = message.find('\n'); newline != std::string::npos) {
    message.resize(newline);  // c10d appends a C++ backtrace
  }
  return absl::UnavailableError(absl::StrCat(
      "rank ", env_.rank, " of ", env_.world_size, ": ", what, " failed (timeout ", env_.timeout_s,
      " s): ", gone.empty() ? "a peer rank died or hangs" : absl::StrJoin(gone, ", "), ": ",
      message));
}

absl::Status Collectives::Broadcast(const std::vector<torch::Tensor>& tensors) {
  try {
    torch::NoGradGuard no_grad;
    for (const torch::Tensor& t : tensors) {
      std::vector<at::Tensor> one = {t.detach()};
      c10d::BroadcastOptions options;
      options.rootRank = 0;
      options.timeout = Millis(env_.timeout_s);
      group_->broadcast(one, options)->wait(Millis(env_.timeout_s));
    }
  } catch (const std::exception& e) {
    return Failure("broadcast of rank 0's weights", e);
  }
  return absl::OkStatus();
}

absl::Status Collectives::AverageGradients(const std::vector<torch::Tensor>& params,
                                           size_t bucket_bytes) {
  // GradientSync without Arm(): every bucket goes out in Finish().
  GradientSync sync(this, params, bucket_bytes);
  return sync.Finish();
}

absl::StatusOr<std::vector<double>> Collectives::Sum(const std::vector<double>& values) {
  torch::Tensor t = torch::tensor(values, torch::kFloat64);
  try {
    std::vector<at::Tensor> one = {t};
    c10d::AllreduceOptions options;
    options.timeout = Millis(env_.timeout_s);
    group_->allreduce(one, options)->wait(Millis(env_.timeout_s));
  } catch (const std::exception& e) {
    return Failure("an all-reduce of the loss sums", e);
  }
  std::vector<double> out(values.size());
  for (size_t i = 0; i < values.size(); ++i) out[i] = t[static_cast<int64_t>(i)].item<double>();
  return out;
}

absl::Status Collectives::Barrier() {
  try {
    c10d::BarrierOptions options;
    options.timeout = Millis(env_.timeout_s);
    group_->barrier(options)->wait(Millis(env_.timeout_s));
  } catch (const std::exception& e) {
    return Failure("a barrier", e);
  }
  return absl::OkStatus();
}

struct GradientSync::Hook : torch::autograd::FunctionPostHook {
  Hook(GradientSync* sync, size_t param) : sync(sync), param(param) {}
  torch::autograd::variable_list operator()(const torch::autograd::variable_list& outputs,
                                            const torch::autograd::variable_list&) override {
    sync->Ready(param);
    return outputs;
  }
  GradientSync* sync;
  size_t param;
};

GradientSync::GradientSync(Collectives* comm, std::vector<torch::Tensor> params,
                           size_t bucket_bytes)
    : comm_(comm), params_(std::move(params)) {
  bucket_of_.resize(params_.size());
  size_t bytes = bucket_bytes;
  for (size_t k = params_.size(); k-- > 0;) {  // backward reaches the last parameters first
    const size_t size = static_cast<size_t>(params_[k].numel()) * params_[k].element_size();
    if (buckets_.empty() || bytes + size > bucket_bytes) {
      buckets_.emplace_back();
      bytes = 0;
    }
    buckets_.back().push_back(k);
    bucket_of_[k] = buckets_.size() - 1;
    bytes += size;
  }
  for (size_t k = 0; k < params_.size(); ++k) {
    std::shared_ptr<torch::autograd::Node> accumulator =
        torch::autograd::impl::grad_accumulator(params_[k]);
    if (accumulator == nullptr) continue;  // no gradient: Finish counts it as zeros
    const uintptr_t key = accumulator->add_post_hook(std::make_unique<Hook>(this, k));
    hooks_.emplace_back(std::move(accumulator), key);
  }
  ready_.assign(params_.size(), false);
  ready_count_.assign(buckets_.size(), 0);
  flat_.resize(buckets_.size());
  work_.resize(buckets_.size());
}

GradientSync::~GradientSync() {
  for (auto& [node, key] : hooks_) node->del_post_hook(key);
}

void GradientSync::Arm() {
  std::lock_guard<std::mutex> lock(mutex_);
  armed_ = true;
  overlapped_ = 0;
}

void GradientSync::Ready(size_t param) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!armed_ || ready_[param]) return;
  ready_[param] = true;
  ++ready_count_[bucket_of_[param]];
  LaunchInOrder(false);
}

void GradientSync::LaunchInOrder(bool all) {
  torch::NoGradGuard no_grad;
  while (next_ < buckets_.size() && error_.empty() &&
         (all || ready_count_[next_] == buckets_[next_].size())) {
    std::vector<torch::Tensor> parts;
    for (size_t k : buckets_[next_]) {
      const torch::Tensor& g = params_[k].grad();
      parts.push_back(g.defined() ? g.reshape({-1})
                                  : torch::zeros({params_[k].numel()}, params_[k].options()));
    }
    flat_[next_] = torch::cat(parts);
    try {
      std::vector<at::Tensor> one = {flat_[next_]};
      c10d::AllreduceOptions options;
      options.timeout = Millis(comm_->env().timeout_s);
      work_[next_] = comm_->group_->allreduce(one, options);
    } catch (const std::exception& e) {
      error_ = e.what();
    }
    if (!all) ++overlapped_;
    ++next_;
  }
}

absl::Status GradientSync::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  LaunchInOrder(true);
  absl::Status status = absl::OkStatus();
  if (!error_.empty()) status = comm_->Failure("the gradient all-reduce", error_);
  for (size_t b = 0; b < buckets_.size() && status.ok(); ++b) {
    try {
      work_[b]->wait(Millis(comm_->env().timeout_s));
    } catch (const std::exception& e) {
      status = comm_->Failure("the gradient all-reduce", e);
    }
  }
  if (status.ok()) {
    torch::NoGradGuard no_grad;
    const double world = static_cast<double>(comm_->env().world_size);
    for (size_t b = 0; b < buckets_.size(); ++b) {
      flat_[b].div_(world);
      int64_t offset = 0;
      for (size_t k : buckets_[b]) {
        torch::Tensor& grad = params_[k].mutable_grad();
        const int64_t n = params_[k].numel();
        const torch::Tensor average = flat_[b].narrow(0, offset, n).view_as(params_[k]);
        if (grad.defined()) {
          grad.copy_(average);
        } else {
          grad = average.clone();
        }
        offset += n;
      }
    }
  }
  // Ready for the next step.
  armed_ = false;
  std::fill(ready_.begin(), ready_.end(), false);
  std::fill(ready_count_.begin(), ready_count_.end(), 0);
  next_ = 0;
  flat_.assign(buckets_.size(), torch::Tensor());
  work_.assign(buckets_.size(), c10::intrusive_ptr<c10d::Work>());
  error_.clear();
  return status;
}

}  // namespace bevel::learning
