// The natmo.v1.Naturalness service on gRPC's callback API: streams are reactors, not
// threads, so thousands of open streams cost memory, not threads. Every handler takes a
// model handle (shared_ptr) for the length of its call, so reloads never disturb it.
#pragma once

#include <atomic>

#include "core/common/fork_join.h"
#include "natmo/v1/naturalness.grpc.pb.h"
#include "server/conversions.h"
#include "server/metrics.h"
#include "server/model_registry.h"

namespace natmo::server {

class NaturalnessService final : public v1::Naturalness::CallbackService {
 public:
  // `scoring_workers`: threads that help score a StreamScoreMany message's frames
  // (StreamBatch::Run), besides the gRPC thread that read it; 0: none.
  NaturalnessService(const ModelRegistry* registry, Metrics* metrics, Limits limits, int scoring_workers = 0)
      : registry_(registry), metrics_(metrics), limits_(limits), scoring_pool_(scoring_workers) {}

  grpc::ServerUnaryReactor* ScoreSequence(grpc::CallbackServerContext* ctx, const v1::ScoreSequenceRequest* req,
                                          v1::ScoreSequenceResponse* resp) override;
  grpc::ServerBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse>* StreamScore(
      grpc::CallbackServerContext* ctx) override;
  grpc::ServerBidiReactor<v1::StreamManyRequest, v1::StreamManyResponse>* StreamScoreMany(
      grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* ScoreTransitions(grpc::CallbackServerContext* ctx, const v1::ScoreTransitionsRequest* req,
                                             v1::ScoreTransitionsResponse* resp) override;
  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* ctx, const v1::ListModelsRequest* req,
                                       v1::ListModelsResponse* resp) override;
  grpc::ServerUnaryReactor* GetModel(grpc::CallbackServerContext* ctx, const v1::GetModelRequest* req,
                                     v1::ModelInfo* resp) override;

  int open_streams() const { return open_streams_.load(); }

 private:
  friend class StreamReactor;
  friend class StreamManyReactor;
  Status DoScoreSequence(grpc::CallbackServerContext* ctx, const v1::ScoreSequenceRequest& req,
                         v1::ScoreSequenceResponse* resp);
  Status DoScoreTransitions(grpc::CallbackServerContext* ctx, const v1::ScoreTransitionsRequest& req,
                            v1::ScoreTransitionsResponse* resp);
  grpc::ServerUnaryReactor* Finish(grpc::CallbackServerContext* ctx, const char* method, const Status& s, double t0);
  // A slot under --max-streams for a StreamScore call or a StreamScoreMany logical stream:
  // RESOURCE_EXHAUSTED, and no slot taken, over the limit.
  Status AcquireStreamSlot();
  void ReleaseStreamSlot() { --open_streams_; }

  const ModelRegistry* registry_;
  Metrics* metrics_;
  Limits limits_;
  ForkJoinPool scoring_pool_;
  std::atomic<int> open_streams_{0};
  std::atomic<int> open_many_calls_{0};  // StreamScoreMany calls, under limits_.max_many_calls
};

}  // namespace natmo::server
