// The client side of a bidi call that the load tools (`natmo bench-load`, `natmo
// bench-hostile`) drive from their own threads.
#pragma once

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/client_callback.h>

#include <chrono>
#include <condition_variable>
#include <mutex>

namespace natmo::cli {

// When client i of n sends its k-th frame, one frame a `period` seconds from t0: at phase
// i / n of the period, so that the clients' sends spread evenly; with `in_step` every
// client at the period's start (a burst of n frames each period).
inline std::chrono::steady_clock::time_point SendTime(std::chrono::steady_clock::time_point t0, double k, size_t i,
                                                      size_t n, double period, bool in_step) {
  const double phase = in_step ? 0.0 : static_cast<double>(i) / static_cast<double>(n);
  return t0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                  std::chrono::duration<double>((k + phase) * period));
}

// What both load calls share: one write at a time (the next message is taken when the
// last is out), the half-close after the last, the call's end (status, a waiter) and its
// cancellation. Decisions are made under the lock, gRPC operations started outside it.
template <class Request, class Response>
class LoadCall : public grpc::ClientBidiReactor<Request, Response> {
 public:
  // Scheduler thread: no more messages; half-close once the write in flight is out.
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      closing_ = true;
      if (writing_ || done_) return;
      writing_ = true;  // no more writes
    }
    this->StartWritesDone();
  }
  void OnWriteDone(bool ok) override {
    bool more = false, close = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      writing_ = false;
      if (!ok) return;
      if (TakeNextLocked()) {
        writing_ = true;
        more = true;
      } else if (closing_) {
        writing_ = true;
        close = true;
      }
    }
    if (more) this->StartWrite(InFlight());
    if (close) this->StartWritesDone();
  }
  void OnDone(const grpc::Status& s) override {
    std::lock_guard<std::mutex> lock(mu_);
    status_ = s;
    done_ = true;
    cv_.notify_all();
  }
  // True when the call ended by `deadline`.
  bool WaitUntil(std::chrono::steady_clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_until(lock, deadline, [&] { return done_; });
  }
  void Cancel() { ctx_.TryCancel(); }
  // After WaitUntil() returned true.
  const grpc::Status& status() const { return status_; }

 protected:
  // With mu_ held, no write in flight: make the next message InFlight() (false: none).
  virtual bool TakeNextLocked() = 0;
  // The message being written (stable until the write is done).
  virtual Request* InFlight() = 0;

  grpc::ClientContext ctx_;
  std::mutex mu_;
  bool writing_ = false, closing_ = false, done_ = false;

 private:
  std::condition_variable cv_;
  grpc::Status status_;
};

}  // namespace natmo::cli
