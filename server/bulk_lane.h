// Large unary requests (a clip of tens of thousands of frames, a transitions call of many
// clips) scored on a few threads of their own at low CPU priority, so that on a machine
// whose cores they fill, live streams still get a core the moment a frame arrives
// (issue 30: one client sending 62 MiB clips back to back took both cores from 200
// streams, p99 0.7 -> 32 ms). The lane is bounded: a request that finds it full is refused
// with RESOURCE_EXHAUSTED, not queued without end. Small requests never come here: a
// thread hop would cost them more than it saves.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace natmo::server {

class BulkLane {
 public:
  // `threads` workers at `nice` (0-19: Linux lets any process raise its threads' nice
  // value); at most `max_waiting` tasks wait for one. 0 threads: no lane (Submit refuses).
  BulkLane(int threads, int max_waiting, int nice);
  ~BulkLane();  // runs what is queued, then joins
  BulkLane(const BulkLane&) = delete;
  BulkLane& operator=(const BulkLane&) = delete;

  // Queues `task`; false (not queued) when the lane is full or has no threads.
  bool TrySubmit(std::function<void()> task);
  int threads() const { return static_cast<int>(workers_.size()); }
  int max_waiting() const { return max_waiting_; }

 private:
  void Work(int nice);
  const int max_waiting_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace natmo::server
