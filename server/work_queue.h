// Threads for the daemon's unary scoring calls (ScoreSequence, ScoreTransitions), off the
// polling thread: a long clip's seconds of scoring must not hold up a thousand streams.
// Jobs run on Eigen's thread pool (unsupported/Eigen/CXX11/ThreadPool,
// without spinning, as ForkJoinPool uses it). At most `max_queued` wait or run at once;
// more are refused, so a flood of calls costs bounded memory and gets a clear answer.
#pragma once

#include <atomic>
#include <cstddef>
#include <functional>
#include <memory>

namespace Eigen {
template <typename Environment>
class ThreadPoolTempl;
struct StlThreadEnvironment;
}  // namespace Eigen

namespace natmo::server {

class WorkQueue {
 public:
  WorkQueue(int threads, size_t max_queued);
  ~WorkQueue();  // runs every job already submitted, then joins
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;

  // false, and `job` dropped: max_queued jobs already wait or run.
  bool TrySubmit(std::function<void()> job);
  size_t max_queued() const { return max_queued_; }
  int threads() const { return threads_; }

 private:
  const int threads_;
  const size_t max_queued_;
  std::atomic<size_t> queued_{0};
  std::unique_ptr<Eigen::ThreadPoolTempl<Eigen::StlThreadEnvironment>> pool_;
};

}  // namespace natmo::server
