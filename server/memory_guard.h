// The daemon's memory against the limit it runs under, so that it refuses new work with
// RESOURCE_EXHAUSTED before the kernel's OOM killer ends it with every stream in it
// (issue 30). The limit is the smallest of --max-memory-mb, the cgroup's (v2 memory.max,
// v1 memory.limit_in_bytes) and RLIMIT_AS (`ulimit -v`); each is compared with the usage
// it counts: the cgroup's charge less reclaimable page cache, the address space less what
// malloc holds free, or RSS (after malloc_trim once over the mark).
// Sampled from the main loop (a few reads of /proc and /sys every 100 ms), read by the
// handlers as one atomic.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <string_view>

#include "core/common/status.h"

namespace natmo::server {

class MemoryGuard {
 public:
  enum class Source { kNone, kFlag, kCgroup, kAddressSpace };

  // `flag_bytes`: --max-memory-mb in bytes (0: none). New work is refused once usage
  // passes `high_water` of the limit, and admitted again below it.
  explicit MemoryGuard(int64_t flag_bytes, double high_water = 0.85);

  // Reads the current usage; returns it (bytes; 0 without a limit).
  int64_t Sample();
  // OK, or RESOURCE_EXHAUSTED naming `what` was refused, the usage, limit and its source.
  Status Admit(std::string_view what) const;

  // Above the high-water mark at the last Sample().
  bool over() const { return over_.load(std::memory_order_relaxed); }
  int64_t limit_bytes() const { return limit_; }
  Source source() const { return source_; }
  // "cgroup /sys/fs/cgroup/memory/x/memory.limit_in_bytes: 512 MiB", or "none".
  std::string Describe() const;

 private:
  int64_t ReadUsage() const;

  int64_t limit_ = 0;
  Source source_ = Source::kNone;
  std::string cgroup_dir_;  // with kCgroup
  bool cgroup_v2_ = false;
  int64_t high_water_bytes_ = 0;
  std::atomic<int64_t> usage_{0};
  std::atomic<bool> over_{false};
};

}  // namespace natmo::server
