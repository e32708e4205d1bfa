#include "server/client_error_log.h"

#include <chrono>

namespace natmo::server {

bool ClientErrorLog::Admit(int64_t* suppressed_before) {
  *suppressed_before = 0;
  if (per_second_ <= 0) return true;
  const double now = clock_();
  std::lock_guard<std::mutex> lock(mu_);
  if (window_start_ < 0 || now - window_start_ >= 1.0) {
    window_start_ = now;
    in_window_ = 0;
  }
  if (in_window_ >= per_second_) {
    ++pending_suppressed_;
    ++suppressed_total_;
    return false;
  }
  ++in_window_;
  *suppressed_before = pending_suppressed_;
  pending_suppressed_ = 0;
  return true;
}

double ClientErrorLog::SteadySeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int64_t ClientErrorLog::suppressed_total() const {
  std::lock_guard<std::mutex> lock(mu_);
  return suppressed_total_;
}

}  // namespace natmo::server
