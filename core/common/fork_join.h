// Fork-join over a few worker threads, for work that one caller needs done soon (a
// daemon's message: its members scored on two cores instead of one). The caller takes
// part: it claims tasks like the workers do and never waits for a worker that is busy
// elsewhere, only for tasks already under way, so a pool shared by many callers degrades
// to each caller running its own tasks, never to callers queueing behind each other.
// Workers come from Eigen's thread pool (unsupported/Eigen/CXX11/ThreadPool), without
// spinning: an idle worker sleeps instead of taking a core from the processes it shares
// the machine with.
#pragma once

#include <functional>
#include <memory>

namespace Eigen {
template <typename Environment>
class ThreadPoolTempl;
struct StlThreadEnvironment;
}  // namespace Eigen

namespace natmo {

class ForkJoinPool {
 public:
  // `workers` threads besides each caller's own (0: every Run is inline).
  explicit ForkJoinPool(int workers);
  ~ForkJoinPool();
  ForkJoinPool(const ForkJoinPool&) = delete;
  ForkJoinPool& operator=(const ForkJoinPool&) = delete;

  int workers() const { return workers_; }
  // Runs task(0) .. task(n - 1), each once, on the caller and the workers; returns when
  // all have returned. Tasks are claimed in index order, so put the longest first.
  void Run(int n, const std::function<void(int)>& task);

 private:
  int workers_;
  std::unique_ptr<Eigen::ThreadPoolTempl<Eigen::StlThreadEnvironment>> pool_;
};

}  // namespace natmo
