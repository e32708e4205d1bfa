#include "core/common/fork_join.h"

#define EIGEN_USE_THREADS
#include <unsupported/Eigen/CXX11/ThreadPool>

#include <atomic>
#include <condition_variable>
#include <mutex>

namespace natmo {
namespace {
// One Run's shared state. A worker may start after every task was claimed (it was busy
// with another caller's job): it then only reads `next` and leaves, which is why the job
// outlives Run (shared ownership) while `task` is read only by those that claimed a task.
struct Job {
  int n = 0;
  const std::function<void(int)>* task = nullptr;
  std::atomic<int> next{0}, done{0};
  std::mutex mu;
  std::condition_variable all_done;

  void Work() {
    for (int k; (k = next.fetch_add(1, std::memory_order_relaxed)) < n;) {
      (*task)(k);
      if (done.fetch_add(1, std::memory_order_acq_rel) + 1 == n) {
        std::lock_guard<std::mutex> lock(mu);
        all_done.notify_all();
      }
    }
  }
};
}  // namespace

ForkJoinPool::ForkJoinPool(int workers) : workers_(std::max(0, workers)) {
  if (workers_ > 0) pool_ = std::make_unique<Eigen::ThreadPool>(workers_, /*allow_spinning=*/false);
}

ForkJoinPool::~ForkJoinPool() = default;

void ForkJoinPool::Run(int n, const std::function<void(int)>& task) {
  if (n <= 0) return;
  if (!pool_ || n == 1) {
    for (int k = 0; k < n; ++k) task(k);
    return;
  }
  auto job = std::make_shared<Job>();
  job->n = n;
  job->task = &task;
  for (int w = 0; w < std::min(workers_, n - 1); ++w) pool_->Schedule([job] { job->Work(); });
  job->Work();
  std::unique_lock<std::mutex> lock(job->mu);
  job->all_done.wait(lock, [&] { return job->done.load(std::memory_order_acquire) == n; });
}

}  // namespace natmo
