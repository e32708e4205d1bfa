#include "server/metrics.h"

namespace natmo::server {

namespace {
prometheus::Histogram::BucketBoundaries LatencyBuckets() {
  return {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
}
}  // namespace

Metrics::Metrics() : registry_(std::make_shared<prometheus::Registry>()) {
  requests_family_ = &prometheus::BuildCounter().Name("natmo_requests_total").Help("RPCs by method and status code").Register(*registry_);
  latency_family_ = &prometheus::BuildHistogram().Name("natmo_request_seconds").Help("RPC latency by method").Register(*registry_);
  frames_ = &prometheus::BuildCounter().Name("natmo_frames_scored_total").Help("Frames scored (30 Hz)").Register(*registry_).Add({});
  frame_latency_ = &prometheus::BuildHistogram()
                        .Name("natmo_stream_frame_seconds")
                        .Help("Time from a streamed frame's arrival to its answer's write completing")
                        .Register(*registry_)
                        .Add({}, LatencyBuckets());
  streams_ = &prometheus::BuildGauge().Name("natmo_open_streams").Help("Streams in progress: StreamScore calls and StreamScoreMany logical streams").Register(*registry_).Add({});
  history_bytes_ = &prometheus::BuildGauge()
                       .Name("natmo_stream_history_bytes")
                       .Help("Memory the open streams keep for their summaries (under --max-stream-history-mb)")
                       .Register(*registry_)
                       .Add({});
  models_ = &prometheus::BuildGauge().Name("natmo_models_loaded").Help("Model versions serving").Register(*registry_).Add({});
  read_pauses_ = &prometheus::BuildCounter()
                     .Name("natmo_stream_read_pauses_total")
                     .Help("Times a StreamScoreMany call stopped reading because its client had 64 answers unread")
                     .Register(*registry_)
                     .Add({});
  reload_failures_ = &prometheus::BuildCounter()
                          .Name("natmo_model_load_failures_total")
                          .Help("Model files that failed to load (the previous version kept serving)")
                          .Register(*registry_)
                          .Add({});
}

void Metrics::Expose(const std::string& address) {
  if (address.empty()) return;
  exposer_ = std::make_unique<prometheus::Exposer>(address);
  exposer_->RegisterCollectable(registry_);
}

std::string Metrics::bound_address() const {
  if (!exposer_) return "";
  const auto ports = exposer_->GetListeningPorts();
  return ports.empty() ? "" : std::to_string(ports[0]);
}

void Metrics::Request(const std::string& method, const std::string& code, double seconds) {
  requests_family_->Add({{"method", method}, {"code", code}}).Increment();
  latency_family_->Add({{"method", method}}, LatencyBuckets()).Observe(seconds);
}

}  // namespace natmo::server
