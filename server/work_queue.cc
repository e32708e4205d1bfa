#include "server/work_queue.h"

#define EIGEN_USE_THREADS
#include <unsupported/Eigen/CXX11/ThreadPool>

#include <algorithm>

namespace natmo::server {

WorkQueue::WorkQueue(int threads, size_t max_queued)
    : threads_(std::max(1, threads)),
      max_queued_(std::max<size_t>(1, max_queued)),
      pool_(std::make_unique<Eigen::ThreadPoolTempl<Eigen::StlThreadEnvironment>>(threads_, /*allow_spinning=*/false)) {}

WorkQueue::~WorkQueue() = default;  // Eigen's pool runs what it holds before its threads exit

bool WorkQueue::TrySubmit(std::function<void()> job) {
  if (queued_.fetch_add(1, std::memory_order_acq_rel) >= max_queued_) {
    queued_.fetch_sub(1, std::memory_order_acq_rel);
    return false;
  }
  pool_->Schedule([this, job = std::move(job)] {
    job();
    queued_.fetch_sub(1, std::memory_order_acq_rel);
  });
  return true;
}

}  // namespace natmo::server
