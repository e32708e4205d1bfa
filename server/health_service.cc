#include "server/health_service.h"

#include <vector>

namespace natmo::server {

using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

// One Watch stream: the current status first, then each change; a change that comes while
// a write is out is sent when it completes (the latest status only). Owns itself; deleted
// once its call is done and no write or finish is out. State is under the service's mu_.
class HealthService::WatchCall {
 public:
  explicit WatchCall(HealthService* service) : service_(service), writer_(&ctx_) {
    ctx_.AsyncNotifyWhenDone(&call_done_);
    service_->RequestWatch(&ctx_, &request_, &writer_, service_->cq_, service_->cq_, &arrived_);
  }

  // With mu_ held: the service's status may have changed.
  void NotifyLocked() {
    if (gone_ || finishing_) return;
    const ServingStatus now = service_->StatusOf(request_.service());
    if (writing_) return;  // WriteDone sends it
    if (sent_ && now == last_sent_) {
      if (service_->shut_down_) FinishLocked();
      return;
    }
    writing_ = true;
    sent_ = true;
    last_sent_ = now;
    response_.set_status(now);
    writer_.Write(response_, &write_done_);
  }

 private:
  void Arrived(bool ok) {
    if (!ok) {  // shutting down: the call never started, so no done tag comes
      delete this;
      return;
    }
    std::lock_guard<std::mutex> lock(service_->mu_);
    if (!service_->shut_down_) new WatchCall(service_);  // the next Watch
    service_->watchers_.insert(this);
    NotifyLocked();
  }
  void WriteDone(bool ok) {
    bool last;
    {
      std::lock_guard<std::mutex> lock(service_->mu_);
      writing_ = false;
      if (!ok) gone_ = true;
      NotifyLocked();  // a change that came meanwhile, or the finish
      last = DeletableLocked();
    }
    if (last) delete this;
  }
  void FinishDone(bool) {
    bool last;
    {
      std::lock_guard<std::mutex> lock(service_->mu_);
      finish_out_ = false;
      last = DeletableLocked();
    }
    if (last) delete this;
  }
  void CallDone(bool) {
    bool last;
    {
      std::lock_guard<std::mutex> lock(service_->mu_);
      gone_ = true;
      done_ = true;
      service_->watchers_.erase(this);
      last = DeletableLocked();
    }
    if (last) delete this;
  }
  void FinishLocked() {
    finishing_ = true;
    finish_out_ = true;
    writer_.Finish(grpc::Status::OK, &finish_done_);
  }
  bool DeletableLocked() const { return done_ && !writing_ && !finish_out_; }

  HealthService* service_;
  grpc::ServerContext ctx_;
  HealthCheckRequest request_;
  HealthCheckResponse response_;
  grpc::ServerAsyncWriter<HealthCheckResponse> writer_;
  MemberTag<WatchCall> arrived_{this, &WatchCall::Arrived}, write_done_{this, &WatchCall::WriteDone},
      finish_done_{this, &WatchCall::FinishDone}, call_done_{this, &WatchCall::CallDone};
  bool sent_ = false, writing_ = false, gone_ = false, finishing_ = false, finish_out_ = false, done_ = false;
  ServingStatus last_sent_ = HealthCheckResponse::UNKNOWN;
};

HealthService::HealthService() {
  statuses_[""] = HealthCheckResponse::NOT_SERVING;
  statuses_["natmo.v1.Naturalness"] = HealthCheckResponse::NOT_SERVING;
  check_.request = [this](grpc::ServerContext* ctx, HealthCheckRequest* req,
                          grpc::ServerAsyncResponseWriter<HealthCheckResponse>* w, CompletionTag* tag) {
    RequestCheck(ctx, req, w, cq_, cq_, tag);
  };
  check_.handle = [this](grpc::ServerContext*, const HealthCheckRequest& req, HealthCheckResponse* resp) {
    return Check(req, resp);
  };
}

void HealthService::Serve(grpc::ServerCompletionQueue* cq) {
  cq_ = cq;
  UnaryCall<HealthCheckRequest, HealthCheckResponse>::Await(&check_);
  std::lock_guard<std::mutex> lock(mu_);
  new WatchCall(this);
}

HealthService::ServingStatus HealthService::StatusOf(const std::string& service) const {
  auto it = statuses_.find(service);
  return it == statuses_.end() ? HealthCheckResponse::SERVICE_UNKNOWN : it->second;
}

grpc::Status HealthService::Check(const HealthCheckRequest& req, HealthCheckResponse* resp) {
  std::lock_guard<std::mutex> lock(mu_);
  const ServingStatus s = StatusOf(req.service());
  if (s == HealthCheckResponse::SERVICE_UNKNOWN)
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "unknown service '" + req.service() + "'");
  resp->set_status(s);
  return grpc::Status::OK;
}

void HealthService::SetServing(bool serving) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto& [name, status] : statuses_) status = serving ? HealthCheckResponse::SERVING : HealthCheckResponse::NOT_SERVING;
  for (WatchCall* w : watchers_) w->NotifyLocked();
}

void HealthService::Shutdown() {
  std::lock_guard<std::mutex> lock(mu_);
  shut_down_ = true;
  for (auto& [name, status] : statuses_) status = HealthCheckResponse::NOT_SERVING;
  for (WatchCall* w : watchers_) w->NotifyLocked();
}

}  // namespace natmo::server
