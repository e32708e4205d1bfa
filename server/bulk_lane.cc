#include "server/bulk_lane.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace natmo::server {

BulkLane::BulkLane(int threads, int max_waiting, int nice) : max_waiting_(max_waiting) {
  for (int i = 0; i < threads; ++i) workers_.emplace_back([this, nice] { Work(nice); });
}

BulkLane::~BulkLane() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& w : workers_) w.join();
}

bool BulkLane::TrySubmit(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (workers_.empty() || stopping_ || static_cast<int>(tasks_.size()) >= max_waiting_) return false;
    tasks_.push_back(std::move(task));
  }
  cv_.notify_one();
  return true;
}

void BulkLane::Work(int nice) {
  // On Linux a nice value belongs to a thread (its tid), not the whole process.
  const auto tid = static_cast<id_t>(syscall(SYS_gettid));
  if (nice != 0 && setpriority(PRIO_PROCESS, tid, nice) != 0)
    spdlog::warn("bulk lane: cannot set nice {} on its thread; large requests run at normal priority", nice);
  while (true) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !tasks_.empty(); });
      if (tasks_.empty()) return;  // stopping, nothing left
      task = std::move(tasks_.front());
      tasks_.pop_front();
    }
    task();
  }
}

}  // namespace natmo::server
