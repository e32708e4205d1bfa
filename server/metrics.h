// Prometheus metrics of the daemon (prometheus-cpp): requests and errors by method and
// code, frames scored, request and per-frame latency histograms, open streams, models.
#pragma once

#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <memory>
#include <string>

namespace natmo::server {

class Metrics {
 public:
  Metrics();
  // Serves /metrics on `address` ("127.0.0.1:9464"); empty = not exposed (still counted).
  void Expose(const std::string& address);
  std::string bound_address() const;

  void Request(const std::string& method, const std::string& code, double seconds);
  void FramesScored(double n) { frames_->Increment(n); }
  void FrameLatency(double seconds) { frame_latency_->Observe(seconds); }
  void StreamOpened() { streams_->Increment(); }
  void StreamClosed() { streams_->Decrement(); }
  void ReadPaused() { read_pauses_->Increment(); }
  // Some prometheus-cpp releases ignore a negative Gauge::Increment: a release decrements.
  void StreamHistoryBytes(double delta) { delta >= 0 ? history_bytes_->Increment(delta) : history_bytes_->Decrement(-delta); }
  void ModelsLoaded(double n) { models_->Set(n); }
  void ReloadFailures(double n) { reload_failures_->Increment(n); }

 private:
  std::shared_ptr<prometheus::Registry> registry_;
  prometheus::Family<prometheus::Counter>* requests_family_;
  prometheus::Family<prometheus::Histogram>* latency_family_;
  prometheus::Counter* frames_;
  prometheus::Histogram* frame_latency_;
  prometheus::Gauge* streams_;
  prometheus::Gauge* history_bytes_;
  prometheus::Gauge* models_;
  prometheus::Counter* reload_failures_;
  prometheus::Counter* read_pauses_;
  std::unique_ptr<prometheus::Exposer> exposer_;
};

}  // namespace natmo::server
