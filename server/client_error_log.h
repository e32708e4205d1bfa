// One log line per failed call, up to a rate: a client that sends thousands of bad
// calls a second must not turn the daemon's log into its own flood (disk,
// and the CPU of formatting every line). Beyond `per_second` lines in a second the
// rest are counted, and the next line that is written says how many were not; the
// metrics (natmo_requests_total by code) still count every one.
#pragma once

#include <spdlog/spdlog.h>

#include <cstdint>
#include <functional>
#include <mutex>
#include <utility>

namespace natmo::server {

class ClientErrorLog {
 public:
  // `per_second` <= 0: every line. `clock`: seconds on a monotonic clock (tests set it).
  explicit ClientErrorLog(int per_second, std::function<double()> clock = SteadySeconds)
      : per_second_(per_second), clock_(std::move(clock)) {}

  template <class... Args>
  void Info(spdlog::format_string_t<Args...> format, Args&&... args) {
    int64_t suppressed = 0;
    if (!Admit(&suppressed)) return;
    if (suppressed > 0)
      spdlog::info("{} more client error(s) not logged since the last line (--client-error-log-rate {})", suppressed,
                   per_second_);
    spdlog::info(format, std::forward<Args>(args)...);
  }

  // Lines not written so far (tests, and the count a suppressed burst reports).
  int64_t suppressed_total() const;

 private:
  // Whether this line may be written; `*suppressed_before` is the count not written since
  // the last line that was (reported once).
  bool Admit(int64_t* suppressed_before);
  static double SteadySeconds();

  const int per_second_;
  const std::function<double()> clock_;
  mutable std::mutex mu_;
  double window_start_ = -1;  // steady seconds
  int in_window_ = 0;
  int64_t pending_suppressed_ = 0, suppressed_total_ = 0;
};

}  // namespace natmo::server
