// The natmo.v1.Naturalness service on gRPC's callback API: streams are reactors, not
// threads, so thousands of open streams cost memory, not threads. Every handler takes a
// model handle (shared_ptr) for the length of its call, so reloads never disturb it.
#pragma once

#include <atomic>
#include <mutex>
#include <unordered_set>

#include "core/common/fork_join.h"
#include "natmo/v1/naturalness.grpc.pb.h"
#include "server/bulk_lane.h"
#include "server/client_error_log.h"
#include "server/conversions.h"
#include "server/memory_guard.h"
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

// A streaming call the idle sweep may end: ExpireIfIdle() finishes it when it has seen no
// traffic for `idle_seconds`, and says whether it did. Registered for the call's life
// (IdleStreams).
class IdleExpirable {
 public:
  virtual bool ExpireIfIdle(double now, double idle_seconds) = 0;

 protected:
  ~IdleExpirable() = default;
};

// The open streaming calls, for the idle sweep. A call leaves the set in OnDone before it
// is deleted, under the same lock the sweep holds, so the sweep never touches a gone call.
class IdleStreams {
 public:
  void Add(IdleExpirable* c) {
    std::lock_guard<std::mutex> lock(mu_);
    calls_.insert(c);
  }
  void Remove(IdleExpirable* c) {
    std::lock_guard<std::mutex> lock(mu_);
    calls_.erase(c);
  }
  // Ends at most `max_ends` idle calls: calls that went quiet together (one client's
  // hundreds) are torn down over a few sweeps, not in one burst of frees on the gRPC
  // threads that the other streams wait behind. True when it stopped there (more may wait).
  bool Sweep(double now, double idle_seconds, int max_ends) {
    std::lock_guard<std::mutex> lock(mu_);
    int ended = 0;
    for (IdleExpirable* c : calls_)
      if (c->ExpireIfIdle(now, idle_seconds) && ++ended == max_ends) return true;
    return false;
  }

 private:
  std::mutex mu_;
  std::unordered_set<IdleExpirable*> calls_;
};

// ScoreSequence and ScoreTransitions, the methods whose requests carry clips, are raw: the
// request arrives as bytes and the handler parses it (ParsedUnary), on the bulk lane when
// it is large, so that parsing a 62 MiB clip never holds one of the gRPC threads that
// every stream's frames need.
class NaturalnessService final
    : public v1::Naturalness::WithRawCallbackMethod_ScoreSequence<
          v1::Naturalness::WithRawCallbackMethod_ScoreTransitions<v1::Naturalness::CallbackService>> {
 public:
  // `scoring_workers`: threads that help score a StreamScoreMany message's frames
  // (StreamBatch::Run), besides the gRPC thread that read it; 0: none.
  // `memory` (optional, outliving the service): new streams and unary scoring are refused
  // while it is over its high-water mark. `bulk` (optional, outliving the service): where
  // unary requests of limits.bulk_request_bytes or more are scored. `summaries` (optional,
  // outliving the service): where streams' summaries are computed (a StreamScore close, a
  // StreamScoreMany message that ends logical streams); else on the gRPC thread.
  NaturalnessService(const ModelRegistry* registry, Metrics* metrics, Limits limits, int scoring_workers = 0,
                     const MemoryGuard* memory = nullptr, BulkLane* bulk = nullptr, BulkLane* summaries = nullptr)
      : registry_(registry),
        metrics_(metrics),
        limits_(limits),
        memory_(memory),
        bulk_(bulk),
        summaries_(summaries),
        scoring_pool_(scoring_workers),
        history_budget_(limits.max_stream_history_bytes, metrics),
        error_log_(limits.client_error_log_rate) {
  }

  grpc::ServerUnaryReactor* ScoreSequence(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                          grpc::ByteBuffer* response) override;
  grpc::ServerBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse>* StreamScore(
      grpc::CallbackServerContext* ctx) override;
  grpc::ServerBidiReactor<v1::StreamManyRequest, v1::StreamManyResponse>* StreamScoreMany(
      grpc::CallbackServerContext* ctx) override;
  grpc::ServerUnaryReactor* ScoreTransitions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                             grpc::ByteBuffer* response) override;
  grpc::ServerUnaryReactor* ListModels(grpc::CallbackServerContext* ctx, const v1::ListModelsRequest* req,
                                       v1::ListModelsResponse* resp) override;
  grpc::ServerUnaryReactor* GetModel(grpc::CallbackServerContext* ctx, const v1::GetModelRequest* req,
                                     v1::ModelInfo* resp) override;

  int open_streams() const { return open_streams_.load(); }
  // Ends up to kIdleEndsPerSweep of the streaming calls idle for longer than
  // --stream-idle-seconds; true when more may wait. The daemon's main loop calls it once a
  // second, and every 50 ms (320 ends a second) while it says so.
  static constexpr int kIdleEndsPerSweep = 16;
  bool ExpireIdleStreams();
  int64_t stream_history_bytes() const { return history_budget_.held(); }

 private:
  friend class StreamReactor;
  friend class StreamManyReactor;
  // Parses `request` as a Request into an arena, runs `work` on it, and serializes the
  // Response into `response`. INVALID_ARGUMENT for bytes that are no Request.
  template <class Request, class Response>
  Status ParsedUnary(grpc::CallbackServerContext* ctx, const char* method, const grpc::ByteBuffer& request,
                     grpc::ByteBuffer* response,
                     Status (NaturalnessService::*work)(grpc::CallbackServerContext*, const Request&, Response*));
  Status DoScoreSequence(grpc::CallbackServerContext* ctx, const v1::ScoreSequenceRequest& req,
                         v1::ScoreSequenceResponse* resp);
  Status DoScoreTransitions(grpc::CallbackServerContext* ctx, const v1::ScoreTransitionsRequest& req,
                            v1::ScoreTransitionsResponse* resp);
  grpc::ServerUnaryReactor* Finish(grpc::CallbackServerContext* ctx, const char* method, const Status& s, double t0);
  // Finish() on a reactor taken before (the bulk lane's calls).
  void Complete(grpc::ServerUnaryReactor* reactor, grpc::CallbackServerContext* ctx, const char* method,
                const Status& s, double t0);
  // Runs `work` (its status finishes the call) on the bulk lane when `request_bytes` make
  // the request large and a lane exists, else at once.
  grpc::ServerUnaryReactor* Run(grpc::CallbackServerContext* ctx, const char* method, size_t request_bytes,
                                std::function<Status()> work);
  // A slot under --max-streams for a StreamScore call or a StreamScoreMany logical stream:
  // RESOURCE_EXHAUSTED, and no slot taken, over the limit.
  Status AcquireStreamSlot();
  // OK, or RESOURCE_EXHAUSTED while the memory guard is over its mark.
  Status AdmitUnderMemory(std::string_view what) const { return memory_ ? memory_->Admit(what) : Status::Ok(); }
  void ReleaseStreamSlot() { --open_streams_; }

  const ModelRegistry* registry_;
  Metrics* metrics_;
  Limits limits_;
  const MemoryGuard* memory_;
  BulkLane* bulk_;
  BulkLane* summaries_;
  IdleStreams idle_;
  ForkJoinPool scoring_pool_;
  std::atomic<int> open_streams_{0};
  std::atomic<int> open_many_calls_{0};  // StreamScoreMany calls, under limits_.max_many_calls
  StreamHistoryBudget history_budget_;
  ClientErrorLog error_log_;
};

}  // namespace natmo::server
