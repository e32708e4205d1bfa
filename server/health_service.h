// grpc.health.v1.Health on the async API: Check, and Watch streams told of every change.
// gRPC's own default health service runs on the callback API, whose polling threads the
// daemon no longer starts (server/async_calls.h). Services: "" (the whole server) and
// natmo.v1.Naturalness, NOT_SERVING until SetServing(true); any other name is unknown
// (Check: NOT_FOUND; Watch: SERVICE_UNKNOWN, as the protocol says).
#pragma once

#include <map>
#include <mutex>
#include <set>
#include <string>

#include "grpc/health/v1/health.grpc.pb.h"
#include "server/async_calls.h"

namespace natmo::server {

class HealthService final : public grpc::health::v1::Health::AsyncService {
 public:
  using ServingStatus = grpc::health::v1::HealthCheckResponse::ServingStatus;

  HealthService();
  // Starts waiting for calls on `cq` (after the server started; once).
  void Serve(grpc::ServerCompletionQueue* cq);
  // Every service's status; Watch streams get the change.
  void SetServing(bool serving);
  // Draining: NOT_SERVING, told to every Watch stream, which then ends (OK), so the
  // server's shutdown does not wait on streams that never end by themselves.
  void Shutdown();

 private:
  class WatchCall;
  ServingStatus StatusOf(const std::string& service) const;  // with mu_ held

  grpc::Status Check(const grpc::health::v1::HealthCheckRequest& req, grpc::health::v1::HealthCheckResponse* resp);

  UnaryMethod<grpc::health::v1::HealthCheckRequest, grpc::health::v1::HealthCheckResponse> check_;
  grpc::ServerCompletionQueue* cq_ = nullptr;
  mutable std::mutex mu_;  // guards everything below and every WatchCall's state
  std::map<std::string, ServingStatus> statuses_;
  std::set<WatchCall*> watchers_;
  bool shut_down_ = false;
};

}  // namespace natmo::server
