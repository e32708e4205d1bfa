#include "server/naturalness_service.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <unordered_map>

#include "core/common/arena_message.h"
#include "core/common/utf8.h"
#include "core/features/groups.h"
#include "core/motion/transition.h"
#include "server/grpc_status.h"

namespace natmo::server {
namespace {

double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

Status CheckDeadline(grpc::CallbackServerContext* ctx) {
  if (ctx->IsCancelled()) return Cancelled("the client cancelled the call");
  if (ctx->deadline() < std::chrono::system_clock::now()) return Status(StatusCode::kDeadlineExceeded, "deadline exceeded");
  return Status::Ok();
}

// The same test, as the scorer's poll between members (the scorer returns CANCELLED).
CancelFn CancelOf(grpc::CallbackServerContext* ctx) {
  return [ctx] { return !CheckDeadline(ctx).ok(); };
}

std::string CodeName(const Status& s) { return std::string(StatusCodeName(s.code())); }

// Canonical frames as a Motion over a root + 18-joint skeleton, so that transitions can be
// spliced with the same code for every clip source.
Motion CanonicalMotion(const std::vector<CanonicalFrame>& frames) {
  Skeleton sk;
  Joint root;
  root.name = "root";
  sk.joints.push_back(root);
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    Joint j;
    j.name = std::string(CanonicalJointName(c));
    j.parent = 0;
    sk.joints.push_back(j);
  }
  Motion m = MakeRestMotion(sk, kFeatureRate, static_cast<int>(frames.size()));
  for (size_t f = 0; f < frames.size(); ++f) {
    m.rotation(static_cast<int>(f), 0) = frames[f].root_rotation;
    m.translation(static_cast<int>(f), 0) = frames[f].root_position;
    for (int c = 0; c < kNumCanonicalJoints; ++c) m.rotation(static_cast<int>(f), c + 1) = frames[f].local[c];
  }
  return m;
}

std::vector<CanonicalFrame> FromCanonicalMotion(const Motion& m) {
  std::vector<CanonicalFrame> out(m.num_frames);
  for (int f = 0; f < m.num_frames; ++f) {
    out[f].root_rotation = m.rotation(f, 0);
    out[f].root_position = m.translation(f, 0);
    for (int c = 0; c < kNumCanonicalJoints; ++c) out[f].local[c] = m.rotation(f, c + 1);
  }
  return out;
}

}  // namespace

void NaturalnessService::Complete(grpc::ServerUnaryReactor* reactor, grpc::CallbackServerContext* ctx,
                                  const char* method, const Status& s, double t0) {
  metrics_->Request(method, CodeName(s), Now() - t0);
  if (!s.ok() && s.code() != StatusCode::kCancelled) error_log_.Info("{} from {}: {}", method, ctx->peer(), s.ToString());
  reactor->Finish(ToGrpcStatus(s));
}

grpc::ServerUnaryReactor* NaturalnessService::Finish(grpc::CallbackServerContext* ctx, const char* method,
                                                     const Status& s, double t0) {
  auto* reactor = ctx->DefaultReactor();
  Complete(reactor, ctx, method, s, t0);
  return reactor;
}

grpc::ServerUnaryReactor* NaturalnessService::Run(grpc::CallbackServerContext* ctx, const char* method,
                                                  size_t request_bytes, std::function<Status()> work) {
  const double t0 = Now();
  if (bulk_ == nullptr || request_bytes < limits_.bulk_request_bytes) return Finish(ctx, method, work(), t0);
  auto* reactor = ctx->DefaultReactor();
  // The request and response live until the call is finished, so the task may use them.
  if (bulk_->TrySubmit([this, reactor, ctx, method, t0, work = std::move(work)] { Complete(reactor, ctx, method, work(), t0); }))
    return reactor;
  Complete(reactor, ctx, method,
           ResourceExhausted(fmt::format("{}: {} large requests (over {} KiB) are being scored already; retry later",
                                         method, bulk_->threads() + bulk_->max_waiting(), limits_.bulk_request_bytes >> 10)),
           t0);
  return reactor;
}

Status NaturalnessService::DoScoreSequence(grpc::CallbackServerContext* ctx, const v1::ScoreSequenceRequest& req,
                                           v1::ScoreSequenceResponse* resp) {
  // A call cancelled while it was parsed (a client that gave up) costs no clip reading.
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  NATMO_RETURN_IF_ERROR(AdmitUnderMemory("ScoreSequence"));
  NATMO_ASSIGN_OR_RETURN(auto model, registry_->Get(req.model()));
  NATMO_ASSIGN_OR_RETURN(RiggedClip clip, ClipFrames(req.clip(), *model->ensemble, limits_));
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  NATMO_ASSIGN_OR_RETURN(ClipScore score, ScoreRiggedClip(*model->ensemble, clip, CancelOf(ctx)));
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  FillResponse(*model->ensemble, score, req.options(), resp);
  metrics_->FramesScored(score.sequence.frames);
  return Status::Ok();
}

template <class Request, class Response>
Status NaturalnessService::ParsedUnary(grpc::CallbackServerContext* ctx, const char* method,
                                       const grpc::ByteBuffer& request, grpc::ByteBuffer* response,
                                       Status (NaturalnessService::*work)(grpc::CallbackServerContext*, const Request&,
                                                                         Response*)) {
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));  // a cancelled call costs no parsing
  // A clip sent as frames is ~20 messages a frame: in an arena they are a few dozen blocks,
  // not 1.8 million mallocs that every stream's wait behind (the daemon runs one malloc arena).
  google::protobuf::ArenaOptions options;
  options.start_block_size = 4 << 10;  // a small request: one block
  options.max_block_size = 8 << 20;    // a 62 MiB one: a few dozen
  google::protobuf::Arena arena(options);
  auto* req = google::protobuf::Arena::CreateMessage<Request>(&arena);
  auto* resp = google::protobuf::Arena::CreateMessage<Response>(&arena);
  grpc::ByteBuffer bytes(request);  // shares the slices
  if (!grpc::SerializationTraits<Request>::Deserialize(&bytes, req).ok())
    return InvalidArgument(fmt::format("{}: the request ({} bytes) is not a {} message", method, request.Length(),
                                       Request::descriptor()->name()));
  NATMO_RETURN_IF_ERROR((this->*work)(ctx, *req, resp));
  bool own_buffer = false;
  if (!grpc::SerializationTraits<Response>::Serialize(*resp, response, &own_buffer).ok())
    return Internal(std::string(method) + ": the response could not be serialized");
  return Status::Ok();
}

grpc::ServerUnaryReactor* NaturalnessService::ScoreSequence(grpc::CallbackServerContext* ctx,
                                                            const grpc::ByteBuffer* request,
                                                            grpc::ByteBuffer* response) {
  // The size decides the lane before anything is parsed.
  return Run(ctx, "ScoreSequence", request->Length(), [=, this] {
    return ParsedUnary(ctx, "ScoreSequence", *request, response, &NaturalnessService::DoScoreSequence);
  });
}

Status NaturalnessService::DoScoreTransitions(grpc::CallbackServerContext* ctx, const v1::ScoreTransitionsRequest& req,
                                              v1::ScoreTransitionsResponse* resp) {
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  NATMO_RETURN_IF_ERROR(AdmitUnderMemory("ScoreTransitions"));
  NATMO_ASSIGN_OR_RETURN(auto model, registry_->Get(req.model()));
  if (req.transitions_size() > limits_.max_transitions)
    return ResourceExhausted(std::to_string(req.transitions_size()) + " transitions exceed the limit of " +
                             std::to_string(limits_.max_transitions));
  const Ensemble& e = *model->ensemble;
  std::vector<Motion> clips;
  std::vector<std::array<bool, kNumCanonicalJoints>> present;
  for (int i = 0; i < req.clips_size(); ++i) {
    auto rigged = ClipFrames(req.clips(i), e, limits_);
    if (!rigged.ok()) return rigged.status().WithContext("clip " + std::to_string(i));
    clips.push_back(CanonicalMotion(rigged->frames));
    present.push_back(rigged->present);
  }
  resp->set_model_name(e.info().name);
  resp->set_model_version(e.info().version);
  resp->set_threshold(e.info().threshold);
  for (int i = 0; i < req.transitions_size(); ++i) {
    NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
    const auto& t = req.transitions(i);
    auto* out = resp->add_results();
    out->set_index(i);
    if (t.from_clip() < 0 || t.from_clip() >= req.clips_size() || t.to_clip() < 0 || t.to_clip() >= req.clips_size()) {
      out->set_error("clip index out of range (" + std::to_string(req.clips_size()) + " clips)");
      continue;
    }
    TransitionSpec spec;
    spec.from_frame = t.from_frame();
    spec.to_frame = t.to_frame();
    spec.blend_frames = t.blend_frames() > 0 ? t.blend_frames() : 10;
    spec.context_frames = t.context_frames() > 0 ? t.context_frames() : 30;
    auto spliced = SpliceTransition(clips[t.from_clip()], clips[t.to_clip()], spec);
    if (!spliced.ok()) {
      out->set_error(AsUtf8(spliced.status().message()));
      continue;
    }
    RiggedClip joined;
    joined.frames = FromCanonicalMotion(*spliced);
    for (int c = 0; c < kNumCanonicalJoints; ++c)
      joined.present[c] = present[t.from_clip()][c] && present[t.to_clip()][c];
    auto score = ScoreRiggedClip(e, joined, CancelOf(ctx));
    if (!score.ok()) {
      if (score.status().code() == StatusCode::kCancelled) return score.status();
      out->set_error(AsUtf8(score.status().message()));
      continue;
    }
    out->set_score(score->score);
    out->set_sequence_score(score->sequence.score);
    out->set_natural(score->natural(e));
    out->set_worst_member(e.members()[score->sequence.worst_member].name);
    out->set_window_score(score->window_score);
    metrics_->FramesScored(score->sequence.frames);
  }
  return Status::Ok();
}

grpc::ServerUnaryReactor* NaturalnessService::ScoreTransitions(grpc::CallbackServerContext* ctx,
                                                               const grpc::ByteBuffer* request,
                                                               grpc::ByteBuffer* response) {
  return Run(ctx, "ScoreTransitions", request->Length(), [=, this] {
    return ParsedUnary(ctx, "ScoreTransitions", *request, response, &NaturalnessService::DoScoreTransitions);
  });
}

grpc::ServerUnaryReactor* NaturalnessService::ListModels(grpc::CallbackServerContext* ctx, const v1::ListModelsRequest*,
                                                         v1::ListModelsResponse* resp) {
  const double t0 = Now();
  auto def = registry_->Get(v1::ModelSpec());
  for (const auto& m : registry_->List()) {
    auto* info = resp->add_models();
    *info = m->info;
    info->set_is_default(def.ok() && *def == m);
  }
  return Finish(ctx, "ListModels", Status::Ok(), t0);
}

grpc::ServerUnaryReactor* NaturalnessService::GetModel(grpc::CallbackServerContext* ctx, const v1::GetModelRequest* req,
                                                       v1::ModelInfo* resp) {
  const double t0 = Now();
  auto m = registry_->Get(req->model());
  if (m.ok()) {
    *resp = (*m)->info;
    auto def = registry_->Get(v1::ModelSpec());
    resp->set_is_default(def.ok() && *def == *m);
  }
  return Finish(ctx, "GetModel", m.status(), t0);
}

// Takes one of `limit` places counted by `open`: RESOURCE_EXHAUSTED, and none taken, when
// all are held. Streams and StreamScoreMany calls are limited this way.
static Status AcquireSlot(std::atomic<int>* open, int limit, const char* what) {
  if (++*open > limit) {
    --*open;
    return ResourceExhausted(std::string("too many concurrent ") + what + " (limit " + std::to_string(limit) + ")");
  }
  return Status::Ok();
}

// --------------------------------------------------------------------------------------
// One stream's scoring, whatever carries it: the StreamStart checks, the frame limit and
// conversion, the answers and the summary. StreamScore holds one per call, StreamScoreMany
// one per logical stream. Not thread-safe: its reactor's reads are serialized.
class LogicalStream {
 public:
  LogicalStream(const ModelRegistry* registry, const Limits& limits, StreamHistoryBudget* budget,
                const MemoryGuard* memory)
      : registry_(registry), limits_(limits), budget_(budget), memory_(memory) {}
  LogicalStream(const LogicalStream&) = delete;
  LogicalStream& operator=(const LogicalStream&) = delete;
  ~LogicalStream() {
    if (charged_ != 0) budget_->Add(-charged_);
  }

  Status Start(const v1::StreamStart& st) {
    if (scorer_) return InvalidArgument("a second StreamStart in one stream");
    NATMO_ASSIGN_OR_RETURN(model_, registry_->Get(st.model()));
    NATMO_RETURN_IF_ERROR(CheckFramesProfile(st.profile(), *model_->ensemble).WithContext("stream"));
    NATMO_ASSIGN_OR_RETURN(const double rate, RateOrDefault(st.frame_rate(), kFeatureRate, "StreamStart frame_rate"));
    member_frames_ = st.member_frames();
    rate_ = rate;
    scorer_ = std::make_unique<StreamScorer>(model_->ensemble, rate, member_frames_);
    return Status::Ok();
  }

  // Scores one input frame; `ready` receives the model frames it completed (with a
  // `batch`, when the batch runs).
  Status AddFrame(const v1::Frame& frame, std::vector<StreamScorer::FrameResult>* ready, StreamBatch* batch = nullptr) {
    if (!scorer_) return InvalidArgument("the first stream message must be StreamStart");
    // The limit counts input frames and the 30 Hz frames they make (a stream at 0.01 Hz
    // makes 3,000 of them a frame).
    ++frames_in_;
    NATMO_RETURN_IF_ERROR(CheckFrameLimit("stream: ", frames_in_, rate_, limits_));
    if (!budget_->Fits(static_cast<int64_t>(scorer_->history_next_frame_bytes())))
      return ResourceExhausted(fmt::format(
          "stream frame {}: the open streams' frame histories fill the server's {} MiB (--max-stream-history-mb); "
          "end long streams (each keeps its frames until its summary) and start new ones",
          frames_in_ - 1, budget_->limit() >> 20));
    // Over the memory guard's mark, a frame that needs a new history chunk (every 256
    // frames) ends its stream too: open streams cannot grow the daemon into the OOM killer.
    if (memory_ != nullptr && memory_->over() && scorer_->history_next_frame_bytes() > 0)
      NATMO_RETURN_IF_ERROR(memory_->Admit(fmt::format("stream frame {} (its history needs another chunk)", frames_in_ - 1)));
    NATMO_ASSIGN_OR_RETURN(CanonicalFrame f, FrameFromProto(frame, *model_->ensemble, "stream frame", frames_in_ - 1));
    const Status pushed = scorer_->Push(f, ready, batch);
    const auto grown = static_cast<int64_t>(scorer_->history_bytes()) - charged_;
    if (grown != 0) {  // a new chunk: every 256 frames, not every frame
      budget_->Add(grown);
      charged_ += grown;
    }
    return pushed;
  }

  // No more frames: the last answers into `ready`, then the summary.
  Status End(std::vector<StreamScorer::FrameResult>* ready, v1::ScoreSequenceResponse* summary) {
    if (!scorer_) return InvalidArgument("the stream closed before StreamStart");
    ready->clear();
    NATMO_RETURN_IF_ERROR(scorer_->Finish(ready));
    NATMO_ASSIGN_OR_RETURN(ClipScore score, scorer_->Summary());
    v1::ScoreOptions opts;
    opts.set_omit_frames(true);  // the frames were streamed already
    FillResponse(*model_->ensemble, score, opts, summary);
    return Status::Ok();
  }

  void FillFrame(const StreamScorer::FrameResult& r, v1::FrameScore* out) const {
    FillFrameScore(*model_->ensemble, r, member_frames_, out);
  }

  // After Start().
  const std::shared_ptr<const Ensemble>& ensemble() const { return model_->ensemble; }

 private:
  const ModelRegistry* registry_;
  const Limits& limits_;
  StreamHistoryBudget* budget_;
  const MemoryGuard* memory_;
  int64_t charged_ = 0;  // this stream's history bytes, counted in budget_
  std::shared_ptr<const LoadedModel> model_;  // held for the stream's life: reloads never disturb it
  std::unique_ptr<StreamScorer> scorer_;
  bool member_frames_ = false;
  double rate_ = kFeatureRate;
  int64_t frames_in_ = 0;
};

// The write side of both streaming reactors: answers queue up and go out one write at a
// time; the call finishes once the queue has drained (or at once when the client is gone).
// Each queued message remembers when the input that produced it arrived and how many frame
// answers it holds, for the per-frame latency histogram. Answers are built in pooled arena
// messages (TakeResponseLocked), which go back to the pool once written. Subclasses hold
// mu_ around TakeResponseLocked, Enqueue and RequestFinish.
// The call is watched for idleness (IdleExpirable) from WatchIdle() to UnwatchIdle().
template <class Request, class Response, size_t kResponseBlockBytes>
class AnsweringReactor : public grpc::ServerBidiReactor<Request, Response>, public IdleExpirable {
 public:
  using Pooled = ArenaMessage<Response, kResponseBlockBytes>;

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mu_);
    Touch();
    Outgoing& front = queue_.front();
    if (ok && front.frames > 0) {
      const double latency = Now() - front.arrived;  // arrival -> answer written
      for (int i = 0; i < front.frames; ++i) metrics_->FrameLatency(latency);
    }
    if (spare_.size() < kMaxSpare) spare_.push_back(std::move(front.message));
    queue_.pop_front();
    if (!ok) {  // the client went away; nothing more can be written
      queue_.clear();
      if (!finished_) FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "client gone"));
      return;
    }
    if (read_paused_ && queue_.size() <= max_queued_ / 2 && !finished_ && !finish_pending_) {
      read_paused_ = false;
      this->StartRead(FreshRequest());
    }
    if (!queue_.empty()) {
      this->StartWrite(queue_.front().message->get());
    } else if (finish_pending_ && !finished_) {
      FinishLocked(ToGrpcStatus(final_status_));
    }
  }

  void OnCancel() override { cancelled_.store(true, std::memory_order_relaxed); }

 protected:
  // `max_queued`: answers that may wait for a client before reading pauses (ReadNextLocked);
  // `method` names the call in logs.
  AnsweringReactor(Metrics* metrics, grpc::CallbackServerContext* ctx, const char* method, size_t max_queued)
      : metrics_(metrics), ctx_(ctx), peer_(ctx->peer()), method_(method), max_queued_(max_queued), last_activity_(Now()) {}

  // The client cancelled the call (or it broke): nothing more can reach it, so a failed
  // read is no close to summarize and its errors are not the client's to be told.
  // In reactions only (gRPC's context is read).
  bool CallCancelled() const { return cancelled_.load(std::memory_order_relaxed) || ctx_->IsCancelled(); }
  // With mu_ held: a cancelled call ends at once, with what was queued dropped by gRPC.
  void FinishCancelledLocked() { RequestFinish(Status(StatusCode::kCancelled, "the client cancelled the call")); }
  // Anywhere: whether OnCancel has run (errors found after it are not logged).
  bool cancel_seen() const { return cancelled_.load(std::memory_order_relaxed); }

  // A message arrived or an answer went out.
  void Touch() { last_activity_.store(Now(), std::memory_order_relaxed); }

  // Idle: no message read and no answer written for `idle_seconds`. With nothing queued
  // the call ends with DEADLINE_EXCEEDED at once; with answers waiting for a client that
  // does not read, nothing can reach it, so the call is cancelled.
  bool ExpireIfIdle(double now, double idle_seconds) override {
    std::lock_guard<std::mutex> lock(mu_);
    // A call whose work waits on a lane is the server's to finish, not idle.
    if (finished_ || expired_ || lane_tasks_ > 0) return false;
    const double quiet = now - last_activity_.load(std::memory_order_relaxed);
    if (quiet < idle_seconds) return false;
    expired_ = true;
    if (queue_.empty() && !finish_pending_) {
      spdlog::info("{} from {}: idle for {:.0f} s, ended", method_, peer_, quiet);
      RequestFinish(Status(StatusCode::kDeadlineExceeded,
                           fmt::format("{}: no message for {:.0f} s (--stream-idle-seconds {:g}): the server ended the "
                                       "idle call; send frames at least that often, or end the stream",
                                       method_, quiet, idle_seconds)));
    } else {
      spdlog::info("{} from {}: {} answer(s) unread for {:.0f} s, cancelled", method_, peer_, queue_.size(), quiet);
      ctx_->TryCancel();
    }
    return true;
  }
  void WatchIdle(IdleStreams* idle) {
    idle_ = idle;
    idle_->Add(this);
  }
  // First thing in OnDone: after it, the sweep no longer sees the call.
  void UnwatchIdle() {
    if (idle_) idle_->Remove(this);
    idle_ = nullptr;
  }

  // Runs `work` on `lane` (inline when there is none, or it is full): work too heavy for
  // the gRPC thread every other stream's next frame waits for (a stream's summary reads its
  // whole clip). Only between reads: no other reaction touches the call's state meanwhile.
  // The reactor outlives the task: OnDone calls DeleteWhenIdle, which leaves the delete to it.
  // gRPC frees the call's context once OnDone returns, which it may do while the task waits
  // when the call had already finished (the idle sweep ended it, or it failed): such a task
  // does nothing, and no task reads the context (peer_ is a copy). The idle sweep leaves a
  // call alone while its task waits (ExpireIfIdle), so one that had not finished waits for
  // the task's Finish before gRPC can run OnDone. Tasks are counted, not flagged: a task's
  // work starts the next read, whose reaction may queue the next task before this one has
  // returned (StreamScoreMany: a message of ends, then the client's close).
  template <class Work>
  void RunOnLane(BulkLane* lane, Work work) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++lane_tasks_;
    }
    auto task = [this, work = std::move(work)]() mutable {
      bool finished = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        finished = finished_;
      }
      if (!finished) work();
      bool last = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        --lane_tasks_;
        last = done_ && lane_tasks_ == 0;
      }
      if (last) delete this;
    };
    if (lane != nullptr && lane->TrySubmit(task)) return;
    task();
  }
  // Last thing in OnDone.
  void DeleteWhenIdle() {
    bool last = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
      last = lane_tasks_ == 0;
    }
    if (last) delete this;
  }

  // With mu_ held, just before the call finishes.
  virtual void BeforeFinishLocked() {}
  // The request buffer, emptied, for the next read.
  virtual Request* FreshRequest() = 0;

  // With mu_ held, once a message is handled: the next read, unless max_queued answers
  // wait for a client that does not read; then reading pauses until half of them are
  // written, and gRPC's flow control holds the client's sends, so a slow reader costs
  // bounded memory instead of every answer its stream will ever get.
  void ReadNextLocked() {
    if (finished_ || finish_pending_) return;
    if (queue_.size() >= max_queued_) {
      read_paused_ = true;
      metrics_->ReadPaused();
      if (!paused_before_)
        spdlog::info("{} from {}: {} answers wait for the client; reading paused until it catches up", method_,
                     peer_, queue_.size());
      paused_before_ = true;
    } else {
      this->StartRead(FreshRequest());
    }
  }

  // With mu_ held: an empty response to fill (outside the lock too) and Enqueue.
  std::unique_ptr<Pooled> TakeResponseLocked() {
    if (spare_.empty()) return std::make_unique<Pooled>();
    std::unique_ptr<Pooled> r = std::move(spare_.back());
    spare_.pop_back();
    r->Fresh();
    return r;
  }

  // With mu_ held. `arrived`: when the input behind this message arrived (0: none).
  void Enqueue(std::unique_ptr<Pooled> resp, double arrived, int frames) {
    if (finished_) return;
    queue_.push_back({std::move(resp), arrived, frames});
    if (queue_.size() == 1) this->StartWrite(queue_.front().message->get());
  }

  // With mu_ held: finish with `s` once the queued writes are out.
  void RequestFinish(const Status& s) {
    if (finish_pending_) return;
    final_status_ = s;
    finish_pending_ = true;
    if (queue_.empty() && !finished_) FinishLocked(ToGrpcStatus(s));
  }

  const Status& final_status() const { return final_status_; }

  Metrics* metrics_;
  grpc::CallbackServerContext* ctx_;  // valid until OnDone returns: reactions and the idle sweep only
  const std::string peer_;             // the client, for logs from anywhere
  std::mutex mu_;

 private:
  // Written responses kept for reuse: a burst's worth; a client that stops reading pauses
  // the reads instead of growing this.
  static constexpr size_t kMaxSpare = 8;
  struct Outgoing {
    std::unique_ptr<Pooled> message;
    double arrived = 0;
    int frames = 0;
  };
  void FinishLocked(const grpc::Status& s) {
    finished_ = true;
    BeforeFinishLocked();
    this->Finish(s);
  }
  std::deque<Outgoing> queue_;
  std::vector<std::unique_ptr<Pooled>> spare_;
  const char* method_;
  const size_t max_queued_;
  std::atomic<double> last_activity_;
  std::atomic<bool> cancelled_{false};  // OnCancel ran
  IdleStreams* idle_ = nullptr;
  bool expired_ = false;
  bool read_paused_ = false, paused_before_ = false;
  bool finish_pending_ = false, finished_ = false;
  int lane_tasks_ = 0;  // RunOnLane's, queued or running
  bool done_ = false;   // DeleteWhenIdle
  Status final_status_;
};

// --------------------------------------------------------------------------------------
// StreamScore: one reactor per call. Reads and writes run on gRPC's threads; the mutex
// guards the write queue and the finish state.
// A frame's answer is ~100 bytes; the summary, at the end, may take more blocks. A client
// that does not read holds at most --max-queued-answers of them (default 1,024: ~1 MiB,
// ~34 s of a 30 fps stream) before reading pauses; a client must read while it sends, as
// with any bidi stream.
class StreamReactor final : public AnsweringReactor<v1::StreamScoreRequest, v1::StreamScoreResponse, 1 << 10> {
 public:
  StreamReactor(NaturalnessService* service, grpc::CallbackServerContext* ctx)
      : AnsweringReactor(service->metrics_, ctx, "StreamScore",
                         static_cast<size_t>(std::max(1, service->limits_.max_queued_answers))),
        service_(service),
        stream_(service->registry_, service->limits_, &service->history_budget_, service->memory_) {
    t0_ = Now();
    metrics_->StreamOpened();
    WatchIdle(&service_->idle_);
    Status slot = service_->AcquireStreamSlot();
    if (!slot.ok()) {
      slot_released_ = true;  // none was taken
      Fail(slot);
      return;
    }
    StartRead(request_.Fresh());
  }

  void OnReadDone(bool ok) override {
    const double arrived = Now();
    Touch();
    if (!ok && CallCancelled()) {  // cancelled: no summary, and no lane task to wait for
      std::lock_guard<std::mutex> lock(mu_);
      FinishCancelledLocked();
      return;
    }
    if (!ok) {  // the client half-closed: last frame, then the summary
      OnClientDone();
      return;
    }
    Status s = HandleRequest(arrived);
    if (!s.ok()) {
      Fail(s);
      return;
    }
    std::lock_guard<std::mutex> lock(mu_);
    ReadNextLocked();
  }

  void OnDone() override {
    UnwatchIdle();
    metrics_->StreamClosed();
    metrics_->Request("StreamScore", CodeName(final_status()), Now() - t0_);
    {
      std::lock_guard<std::mutex> lock(mu_);
      ReleaseSlot();
    }
    DeleteWhenIdle();
  }

 private:
  // The stream's slot under --max-streams is freed when the server finishes the call, not
  // in OnDone: the client can see the status (and open its next stream) before gRPC runs
  // OnDone.
  void BeforeFinishLocked() override { ReleaseSlot(); }
  v1::StreamScoreRequest* FreshRequest() override { return request_.Fresh(); }

  Status HandleRequest(double arrived) {
    if (request_->has_start()) return stream_.Start(request_->start());
    if (!request_->has_frame()) return InvalidArgument("empty stream message: send StreamStart, then frames");
    ready_.clear();
    NATMO_RETURN_IF_ERROR(stream_.AddFrame(request_->frame(), &ready_));
    Emit(arrived);
    return Status::Ok();
  }

  void Emit(double arrived) {
    if (ready_.empty()) return;
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& r : ready_) {
      std::unique_ptr<Pooled> resp = TakeResponseLocked();
      stream_.FillFrame(r, resp->get()->mutable_frame());
      Enqueue(std::move(resp), arrived, 1);
    }
    metrics_->FramesScored(static_cast<double>(ready_.size()));
  }

  // The summary reads the whole clip (its clip-level tests, ~1 ms for 30 s of frames):
  // on the summary lane, so that a hundred streams ending together do not hold the gRPC
  // threads (a 33 ms p99 for the other streams' frames, with 100 ends at once). No read
  // follows the client's close.
  void OnClientDone() {
    RunOnLane(service_->summaries_, [this] { Summarize(); });
  }

  void Summarize() {
    v1::ScoreSequenceResponse summary;  // once a stream: the heap is fine
    Status s = stream_.End(&ready_, &summary);
    if (!s.ok()) {
      Fail(s);
      return;
    }
    Emit(Now());
    std::lock_guard<std::mutex> lock(mu_);
    std::unique_ptr<Pooled> resp = TakeResponseLocked();
    *resp->get()->mutable_summary() = std::move(summary);
    Enqueue(std::move(resp), 0, 0);
    RequestFinish(Status::Ok());
  }

  // With mu_ held.
  void ReleaseSlot() {
    if (slot_released_) return;
    slot_released_ = true;
    service_->ReleaseStreamSlot();
  }

  void Fail(const Status& s) {
    if (s.code() != StatusCode::kCancelled && !cancel_seen())
      service_->error_log_.Info("StreamScore from {}: {}", peer_, s.ToString());
    std::lock_guard<std::mutex> lock(mu_);
    RequestFinish(s);
  }

  NaturalnessService* service_;
  double t0_ = 0;
  ArenaMessage<v1::StreamScoreRequest, 4 << 10> request_;
  LogicalStream stream_;
  std::vector<StreamScorer::FrameResult> ready_;
  bool slot_released_ = false;  // guarded by mu_
};

// --------------------------------------------------------------------------------------
// StreamScoreMany: many logical streams per call, each a LogicalStream with its own slot
// under --max-streams, and one response per request message that produced answers. The
// frames of one message are scored together (StreamBatch: member by member, so each
// member's parameters are read once per message, not once per frame); the batch runs
// before anything that needs a logical stream's finished state (its end, its error).
// When --max-queued-answers / 16 responses (default 64) wait for a client that does not
// read, reading pauses until the queue has half drained (ReadNextLocked), so a slow reader
// costs bounded memory.
// A 1 ms tick's answers (~8-30 frames at ~150 bytes each) fit the first block; a larger
// message grows its arena. Queued answers hold a block each, so a call that pauses for a
// slow reader holds ~0.5 MiB of them at most (the default 64).
class StreamManyReactor final : public AnsweringReactor<v1::StreamManyRequest, v1::StreamManyResponse, 8 << 10> {
 public:
  StreamManyReactor(NaturalnessService* service, grpc::CallbackServerContext* ctx)
      : AnsweringReactor(service->metrics_, ctx, "StreamScoreMany",
                         static_cast<size_t>(std::max(1, service->limits_.max_queued_answers / 16))),
        service_(service) {
    t0_ = Now();
    // A call holds memory before it holds any logical stream: calls are limited too, or a
    // client could open them without end.
    WatchIdle(&service_->idle_);
    Status slot = AcquireSlot(&service_->open_many_calls_, service_->limits_.max_many_calls, "StreamScoreMany calls");
    if (!slot.ok()) {
      holds_call_slot_ = false;
      std::lock_guard<std::mutex> lock(mu_);
      RequestFinish(slot);
      return;
    }
    StartRead(request_.Fresh());
  }

  ~StreamManyReactor() override {
    CloseAll();  // a cancelled call's logical streams give their slots back
    if (holds_call_slot_) --service_->open_many_calls_;
  }

  void OnReadDone(bool ok) override {
    const double arrived = Now();
    Touch();
    if (!ok && CallCancelled()) {  // cancelled: the open logical streams get no summaries
      CloseAll();
      std::lock_guard<std::mutex> lock(mu_);
      FinishCancelledLocked();
      return;
    }
    // A message that ends logical streams computes their summaries: on the summary lane,
    // as StreamScore's are. The next read waits for it, so the order is unchanged.
    if (EndsStreams(ok)) return RunOnLane(service_->summaries_, [this, ok, arrived] { HandleMessage(ok, arrived); });
    HandleMessage(ok, arrived);
  }

  void OnDone() override {
    UnwatchIdle();
    metrics_->Request("StreamScoreMany", CodeName(final_status()), Now() - t0_);
    DeleteWhenIdle();
  }

 private:
  bool EndsStreams(bool ok) const {
    if (!ok) return !streams_.empty();
    for (const auto& item : request_->items())
      if (item.has_end()) return true;
    return false;
  }

  void HandleMessage(bool ok, double arrived) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!resp_) resp_ = TakeResponseLocked();  // else the last message's, unsent (empty)
    }
    frames_ = 0;
    if (ok) {
      for (const auto& item : request_->items()) Handle(item);
      Flush();
    } else {  // the client half-closed: every logical stream still open ends now
      for (auto& [id, logical] : streams_) End(id, logical.get());
      CloseAll();
    }
    // Not kept for the next message: a batch holds room for every frame of the largest
    // message it saw (~1.2 KB each), which idle calls would otherwise keep.
    batches_.clear();
    metrics_->FramesScored(frames_);
    std::lock_guard<std::mutex> lock(mu_);
    if (resp_->get()->answers_size() > 0) Enqueue(std::move(resp_), arrived, frames_);
    if (!ok) RequestFinish(Status::Ok());
    else ReadNextLocked();
  }

  struct Logical {
    explicit Logical(NaturalnessService* s) : stream(s->registry_, s->limits_, &s->history_budget_, s->memory_) {}
    LogicalStream stream;
    std::vector<StreamScorer::FrameResult> answers;  // completed by this message's batch
    bool queued = false;                              // has frames in this message's batch
  };
  using Streams = std::unordered_map<uint64_t, std::unique_ptr<Logical>>;

  void Handle(const v1::StreamItem& item) {
    const uint64_t id = item.stream();
    auto it = streams_.find(id);
    switch (item.message_case()) {
      case v1::StreamItem::kStart: {
        if (it != streams_.end()) return Error(id, InvalidArgument("a second StreamStart for logical stream " + std::to_string(id)));
        Status slot = service_->AcquireStreamSlot();
        if (!slot.ok()) return Error(id, slot);
        metrics_->StreamOpened();
        it = streams_.emplace(id, std::make_unique<Logical>(service_)).first;
        Status s = it->second->stream.Start(item.start());
        if (!s.ok()) Error(id, s);
        return;
      }
      case v1::StreamItem::kFrame: {
        if (it == streams_.end()) return Error(id, NotOpen(id));
        Logical& l = *it->second;
        Status s = l.stream.AddFrame(item.frame(), &l.answers, BatchFor(l.stream));
        if (!s.ok()) return Error(id, s);
        if (!l.queued) {
          l.queued = true;
          queued_.push_back(id);
        }
        return;
      }
      case v1::StreamItem::kEnd: {
        if (it == streams_.end()) return Error(id, NotOpen(id));
        Flush();
        End(id, it->second.get());
        Close(it);
        return;
      }
      case v1::StreamItem::MESSAGE_NOT_SET:
        return Error(id, InvalidArgument("empty item for logical stream " + std::to_string(id) +
                                         ": send start, then frames, then end"));
    }
  }

  static Status NotOpen(uint64_t id) {
    return InvalidArgument("logical stream " + std::to_string(id) + " is not open: send its StreamStart first");
  }

  StreamBatch* BatchFor(const LogicalStream& stream) {
    for (auto& b : batches_)
      if (b->ensemble() == stream.ensemble().get()) return b.get();
    batches_.push_back(std::make_unique<StreamBatch>(stream.ensemble(), static_cast<size_t>(request_->items_size())));
    return batches_.back().get();
  }

  // Runs the batches and answers every frame they completed.
  void Flush() {
    for (auto& b : batches_) b->Run(&service_->scoring_pool_);
    for (const uint64_t id : queued_) {
      auto it = streams_.find(id);
      if (it == streams_.end()) continue;
      Answer(id, it->second->stream, &it->second->answers);
      it->second->queued = false;
    }
    queued_.clear();
  }

  void Answer(uint64_t id, const LogicalStream& stream, std::vector<StreamScorer::FrameResult>* results) {
    for (const auto& r : *results) {
      auto* a = resp_->get()->add_answers();
      a->set_stream(id);
      stream.FillFrame(r, a->mutable_frame());
    }
    frames_ += static_cast<int>(results->size());
    results->clear();
  }

  // After Flush(): the last frames and the summary, or the error that ends it.
  void End(uint64_t id, Logical* l) {
    v1::ScoreSequenceResponse summary;
    Status s = l->stream.End(&l->answers, &summary);
    if (!s.ok()) {
      auto* a = resp_->get()->add_answers();
      a->set_stream(id);
      FillError(s, a->mutable_error());
      return;
    }
    Answer(id, l->stream, &l->answers);
    auto* a = resp_->get()->add_answers();
    a->set_stream(id);
    *a->mutable_summary() = std::move(summary);
  }

  // The logical stream `id` ends with `s`: what its earlier frames completed is answered
  // first, then the error, and its slot (when it has one) comes back.
  void Error(uint64_t id, const Status& s) {
    auto it = streams_.find(id);
    if (it != streams_.end()) Flush();
    if (s.code() != StatusCode::kCancelled && !cancel_seen())
      service_->error_log_.Info("StreamScoreMany from {}: stream {}: {}", peer_, id, s.ToString());
    auto* a = resp_->get()->add_answers();
    a->set_stream(id);
    FillError(s, a->mutable_error());
    if (it != streams_.end()) Close(it);
  }

  static void FillError(const Status& s, v1::StreamError* e) {
    e->set_code(static_cast<int>(ToGrpcStatus(s).error_code()));
    e->set_message(AsUtf8(s.message()));
  }

  void Close(Streams::iterator it) {
    streams_.erase(it);
    service_->ReleaseStreamSlot();
    metrics_->StreamClosed();
  }

  void CloseAll() {
    while (!streams_.empty()) Close(streams_.begin());
  }

  v1::StreamManyRequest* FreshRequest() override { return request_.Fresh(); }

  NaturalnessService* service_;
  double t0_ = 0;
  ArenaMessage<v1::StreamManyRequest, 64 << 10> request_;
  // Touched by OnReadDone (reads are serialized) and OnDone only.
  Streams streams_;
  std::vector<std::unique_ptr<StreamBatch>> batches_;  // this message's, one per model
  std::vector<uint64_t> queued_;                       // logical streams with frames in them
  std::unique_ptr<Pooled> resp_;  // this message's answers (pooled; null once enqueued)
  int frames_ = 0;
  bool holds_call_slot_ = true;  // under --max-many-calls
};

Status NaturalnessService::AcquireStreamSlot() {
  NATMO_RETURN_IF_ERROR(AdmitUnderMemory("a new stream"));
  return AcquireSlot(&open_streams_, limits_.max_streams, "streams");
}

bool NaturalnessService::ExpireIdleStreams() {
  return limits_.stream_idle_seconds > 0 && idle_.Sweep(Now(), limits_.stream_idle_seconds, kIdleEndsPerSweep);
}

grpc::ServerBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse>* NaturalnessService::StreamScore(
    grpc::CallbackServerContext* ctx) {
  return new StreamReactor(this, ctx);
}

grpc::ServerBidiReactor<v1::StreamManyRequest, v1::StreamManyResponse>* NaturalnessService::StreamScoreMany(
    grpc::CallbackServerContext* ctx) {
  return new StreamManyReactor(this, ctx);
}

}  // namespace natmo::server
