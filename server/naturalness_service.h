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

// All open streams' per-frame histories under one budget (--max-stream-history-mb). A
// stream keeps each 30 Hz frame's coordination residuals until its summary (288 B with
// the CMU model: the clip's median needs every one). Without a budget, --max-streams
// streams of --max-frames frames could ask for ~115 GB, and the kernel would kill the
// daemon with every stream in it; with one, the stream that finds it full is refused.
class StreamHistoryBudget {
 public:
  StreamHistoryBudget(int64_t limit_bytes, Metrics* metrics) : limit_(limit_bytes), metrics_(metrics) {}
  // Whether `bytes` more fit. Checked before a frame is scored, for the 30 Hz frame it
  // makes next: streams on other threads may pass the same check at once, and a frame
  // below 30 Hz makes several, so the budget holds to within a frame's growth per thread.
  bool Fits(int64_t bytes) const { return held_.load(std::memory_order_relaxed) + bytes <= limit_; }
  // A stream's history grew (or, negative, was freed).
  void Add(int64_t bytes) {
    held_.fetch_add(bytes, std::memory_order_relaxed);
    metrics_->StreamHistoryBytes(static_cast<double>(bytes));
  }
  int64_t held() const { return held_.load(std::memory_order_relaxed); }
  int64_t limit() const { return limit_; }

 private:
  const int64_t limit_;
  Metrics* metrics_;
  std::atomic<int64_t> held_{0};
};

class NaturalnessService final : public v1::Naturalness::CallbackService {
 public:
  // `scoring_workers`: threads that help score a StreamScoreMany message's frames
  // (StreamBatch::Run), besides the gRPC thread that read it; 0: none.
  NaturalnessService(const ModelRegistry* registry, Metrics* metrics, Limits limits, int scoring_workers = 0)
      : registry_(registry),
        metrics_(metrics),
        limits_(limits),
        scoring_pool_(scoring_workers),
        history_budget_(limits.max_stream_history_bytes, metrics) {}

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
  int64_t stream_history_bytes() const { return history_budget_.held(); }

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
  StreamHistoryBudget history_budget_;
};

}  // namespace natmo::server
