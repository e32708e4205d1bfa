#include "server/memory_guard.h"

#include <fmt/format.h>
#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>

#include <fstream>
#include <sstream>

namespace natmo::server {
namespace {

constexpr int64_t kNoLimit = int64_t{1} << 60;  // cgroups write ~2^63 or "max" for none

int64_t ReadNumber(const std::string& path) {
  std::ifstream in(path);
  std::string s;
  if (!(in >> s) || s == "max") return -1;
  try {
    return std::stoll(s);
  } catch (...) {
    return -1;
  }
}

// "key value" lines (memory.stat, /proc/self/status): the value of `key`, or -1.
int64_t ReadKeyed(const std::string& path, const std::string& key) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (line.compare(0, key.size(), key) != 0 || line.size() <= key.size()) continue;
    const char next = line[key.size()];
    if (next != ' ' && next != ':' && next != '\t') continue;
    std::istringstream rest(line.substr(key.size() + 1));
    int64_t v = -1;
    if (rest >> v) return v;
  }
  return -1;
}

// This process's memory cgroup directory: /proc/self/cgroup names it relative to the
// hierarchy's root, which a container may mount as /sys/fs/cgroup itself; the longest
// suffix of the path that exists under the mount is the one.
bool FindCgroup(std::string* dir, bool* v2) {
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  while (std::getline(in, line)) {
    const auto a = line.find(':'), b = line.find(':', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1);
    std::string path = line.substr(b + 1);
    const bool is_v2 = line.compare(0, 2, "0:") == 0 && controllers.empty();
    const bool is_v1_memory = ("," + controllers + ",").find(",memory,") != std::string::npos;
    if (!is_v2 && !is_v1_memory) continue;
    const std::string mount = is_v2 ? "/sys/fs/cgroup" : "/sys/fs/cgroup/memory";
    const std::string file = is_v2 ? "/memory.max" : "/memory.limit_in_bytes";
    for (std::string p = path;; ) {
      const std::string candidate = mount + (p == "/" ? "" : p);
      if (access((candidate + file).c_str(), R_OK) == 0) {
        *dir = candidate;
        *v2 = is_v2;
        return true;
      }
      if (p.empty() || p == "/") break;
      const auto slash = p.find('/', 1);
      p = slash == std::string::npos ? "/" : p.substr(slash);
    }
  }
  return false;
}

}  // namespace

MemoryGuard::MemoryGuard(int64_t flag_bytes, double high_water) {
  auto consider = [&](int64_t bytes, Source s) {
    if (bytes > 0 && bytes < kNoLimit && (limit_ == 0 || bytes < limit_)) {
      limit_ = bytes;
      source_ = s;
    }
  };
  consider(flag_bytes, Source::kFlag);
  std::string dir;
  bool v2 = false;
  if (FindCgroup(&dir, &v2)) {
    const int64_t cg = ReadNumber(dir + (v2 ? "/memory.max" : "/memory.limit_in_bytes"));
    const Source before = source_;
    consider(cg, Source::kCgroup);
    if (source_ == Source::kCgroup && before != Source::kCgroup) {
      cgroup_dir_ = dir;
      cgroup_v2_ = v2;
    }
  }
  rlimit as{};
  if (getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY)
    consider(static_cast<int64_t>(as.rlim_cur), Source::kAddressSpace);
  high_water_bytes_ = static_cast<int64_t>(static_cast<double>(limit_) * high_water);
}

int64_t MemoryGuard::ReadUsage() const {
  switch (source_) {
    case Source::kNone:
      return 0;
    case Source::kCgroup: {
      // The cgroup's charge counts page cache, which the kernel reclaims before it kills.
      const int64_t used = ReadNumber(cgroup_dir_ + (cgroup_v2_ ? "/memory.current" : "/memory.usage_in_bytes"));
      const int64_t cache = ReadKeyed(cgroup_dir_ + "/memory.stat", cgroup_v2_ ? "inactive_file" : "total_inactive_file");
      return std::max<int64_t>(0, used - std::max<int64_t>(0, cache));
    }
    case Source::kAddressSpace: {
      // Address space malloc holds free can be reused without growing it: not counted, or
      // the guard would stay shut after a load that freed its memory.
      const struct mallinfo2 mi = mallinfo2();
      return std::max<int64_t>(0, ReadKeyed("/proc/self/status", "VmSize") * 1024 - static_cast<int64_t>(mi.fordblks));
    }
    case Source::kFlag:
      return ReadKeyed("/proc/self/status", "VmRSS") * 1024;
  }
  return 0;
}

int64_t MemoryGuard::Sample() {
  if (source_ == Source::kNone) return 0;
  int64_t used = ReadUsage();
  if (used > high_water_bytes_ && source_ != Source::kAddressSpace) {
    // Over the mark: give freed heap pages back to the kernel first (a load that ended may
    // have left them resident), then look again.
    malloc_trim(0);
    used = ReadUsage();
  }
  usage_.store(used, std::memory_order_relaxed);
  over_.store(used > high_water_bytes_, std::memory_order_relaxed);
  return used;
}

Status MemoryGuard::Admit(std::string_view what) const {
  if (!over()) return Status::Ok();
  return ResourceExhausted(fmt::format("{} refused: the server uses {} MiB of its {} ({}% high-water mark); "
                                       "open streams go on, retry new work later",
                                       what, usage_.load(std::memory_order_relaxed) >> 20, Describe(),
                                       static_cast<int>(100.0 * static_cast<double>(high_water_bytes_) /
                                                        static_cast<double>(limit_) + 0.5)));
}

std::string MemoryGuard::Describe() const {
  const int64_t mib = limit_ >> 20;
  switch (source_) {
    case Source::kNone:
      return "no memory limit";
    case Source::kFlag:
      return fmt::format("{} MiB limit (--max-memory-mb, against RSS)", mib);
    case Source::kCgroup:
      return fmt::format("{} MiB cgroup limit ({})", mib, cgroup_dir_);
    case Source::kAddressSpace:
      return fmt::format("{} MiB address-space limit (RLIMIT_AS, ulimit -v)", mib);
  }
  return "";
}

}  // namespace natmo::server
