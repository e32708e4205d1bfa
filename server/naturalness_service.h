// The natmo.v1.Naturalness service on gRPC's async API (server/async_calls.h): streams are
// reactors, not threads, so thousands of open streams cost memory, not threads; they run on
// the polling thread. Unary calls that score run on a WorkQueue, the cheap ones inline.
// Every handler takes a model handle (shared_ptr) for the length of its call, so reloads
// never disturb it.
#pragma once

#include <atomic>
#include <memory>

#include "core/common/fork_join.h"
#include "natmo/v1/naturalness.grpc.pb.h"
#include "server/async_calls.h"
#include "server/conversions.h"
#include "server/metrics.h"
#include "server/model_registry.h"
#include "server/work_queue.h"

namespace natmo::server {

class NaturalnessService final : public v1::Naturalness::AsyncService {
 public:
  // `scoring_workers`: threads that help score a StreamScoreMany message's frames
  // (StreamBatch::Run), besides the polling thread that read it; 0: none.
  // `unary_workers`: threads for ScoreSequence and ScoreTransitions calls, of which
  // `max_queued_unary` may wait or run at once (more get RESOURCE_EXHAUSTED).
  NaturalnessService(const ModelRegistry* registry, Metrics* metrics, Limits limits, int scoring_workers = 0,
                     int unary_workers = 2, int max_queued_unary = 256);
  ~NaturalnessService();

  // Starts waiting for every method's calls on `cq` (after the server started; once).
  void Serve(grpc::ServerCompletionQueue* cq);

  int open_streams() const { return open_streams_.load(); }

 private:
  friend class StreamReactor;
  friend class StreamManyReactor;
  using StreamScoreMethod = BidiMethod<v1::StreamScoreRequest, v1::StreamScoreResponse>;
  using StreamManyMethod = BidiMethod<v1::StreamManyRequest, v1::StreamManyResponse>;

  Status DoScoreSequence(grpc::ServerContext* ctx, const v1::ScoreSequenceRequest& req, v1::ScoreSequenceResponse* resp);
  Status DoScoreTransitions(grpc::ServerContext* ctx, const v1::ScoreTransitionsRequest& req,
                            v1::ScoreTransitionsResponse* resp);
  Status DoListModels(grpc::ServerContext* ctx, const v1::ListModelsRequest& req, v1::ListModelsResponse* resp);
  Status DoGetModel(grpc::ServerContext* ctx, const v1::GetModelRequest& req, v1::ModelInfo* resp);
  // Waits for the calls of one unary method: `request` is the generated RequestX, `handle`
  // one of the Do functions (timed, counted and logged under `name`).
  template <class Req, class Resp, class RequestFn, class HandleFn>
  void ServeUnary(const char* name, RequestFn request, HandleFn handle, WorkQueue* queue);
  // A slot under --max-streams for a StreamScore call or a StreamScoreMany logical stream:
  // RESOURCE_EXHAUSTED, and no slot taken, over the limit.
  Status AcquireStreamSlot();
  void ReleaseStreamSlot() { --open_streams_; }

  const ModelRegistry* registry_;
  Metrics* metrics_;
  Limits limits_;
  ForkJoinPool scoring_pool_;
  WorkQueue unary_queue_;
  grpc::ServerCompletionQueue* cq_ = nullptr;
  std::vector<std::shared_ptr<void>> unary_methods_;  // UnaryMethod<..>s, alive while calls are
  StreamScoreMethod stream_score_;
  StreamManyMethod stream_many_;
  std::atomic<int> open_streams_{0};
  std::atomic<int> open_many_calls_{0};  // StreamScoreMany calls, under limits_.max_many_calls
};

}  // namespace natmo::server
