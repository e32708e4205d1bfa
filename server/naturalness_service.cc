#include "server/naturalness_service.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <deque>
#include <mutex>

#include "core/features/groups.h"
#include "core/motion/transition.h"
#include "server/grpc_status.h"

namespace natmo::server {
namespace {

double Now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

CancelFn CancelOf(grpc::CallbackServerContext* ctx) {
  return [ctx] { return ctx->IsCancelled() || ctx->deadline() < std::chrono::system_clock::now(); };
}

Status CheckDeadline(grpc::CallbackServerContext* ctx) {
  if (ctx->IsCancelled()) return Cancelled("the client cancelled the call");
  if (ctx->deadline() < std::chrono::system_clock::now()) return Status(StatusCode::kDeadlineExceeded, "deadline exceeded");
  return Status::Ok();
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

grpc::ServerUnaryReactor* NaturalnessService::Finish(grpc::CallbackServerContext* ctx, const char* method,
                                                     const Status& s, double t0) {
  metrics_->Request(method, CodeName(s), Now() - t0);
  if (!s.ok() && s.code() != StatusCode::kCancelled) spdlog::info("{} from {}: {}", method, ctx->peer(), s.ToString());
  auto* reactor = ctx->DefaultReactor();
  reactor->Finish(ToGrpcStatus(s));
  return reactor;
}

Status NaturalnessService::DoScoreSequence(grpc::CallbackServerContext* ctx, const v1::ScoreSequenceRequest& req,
                                           v1::ScoreSequenceResponse* resp) {
  NATMO_ASSIGN_OR_RETURN(auto model, registry_->Get(req.model()));
  std::vector<std::string> warnings;
  NATMO_ASSIGN_OR_RETURN(std::vector<CanonicalFrame> frames, ClipFrames(req.clip(), *model->ensemble, limits_, &warnings));
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  NATMO_ASSIGN_OR_RETURN(ClipScore score, ScoreCanonicalFrames(*model->ensemble, frames, CancelOf(ctx)));
  score.warnings = warnings;
  NATMO_RETURN_IF_ERROR(CheckDeadline(ctx));
  FillResponse(*model->ensemble, score, req.options(), resp);
  metrics_->FramesScored(score.sequence.frames);
  return Status::Ok();
}

grpc::ServerUnaryReactor* NaturalnessService::ScoreSequence(grpc::CallbackServerContext* ctx,
                                                            const v1::ScoreSequenceRequest* req,
                                                            v1::ScoreSequenceResponse* resp) {
  const double t0 = Now();
  return Finish(ctx, "ScoreSequence", DoScoreSequence(ctx, *req, resp), t0);
}

Status NaturalnessService::DoScoreTransitions(grpc::CallbackServerContext* ctx, const v1::ScoreTransitionsRequest& req,
                                              v1::ScoreTransitionsResponse* resp) {
  NATMO_ASSIGN_OR_RETURN(auto model, registry_->Get(req.model()));
  if (req.transitions_size() > limits_.max_transitions)
    return ResourceExhausted(std::to_string(req.transitions_size()) + " transitions exceed the limit of " +
                             std::to_string(limits_.max_transitions));
  const Ensemble& e = *model->ensemble;
  std::vector<Motion> clips;
  for (int i = 0; i < req.clips_size(); ++i) {
    std::vector<std::string> warnings;
    auto frames = ClipFrames(req.clips(i), e, limits_, &warnings);
    if (!frames.ok()) return frames.status().WithContext("clip " + std::to_string(i));
    clips.push_back(CanonicalMotion(*frames));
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
      out->set_error(spliced.status().message());
      continue;
    }
    auto score = ScoreCanonicalFrames(e, FromCanonicalMotion(*spliced), CancelOf(ctx));
    if (!score.ok()) {
      if (score.status().code() == StatusCode::kCancelled) return score.status();
      out->set_error(score.status().message());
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
                                                               const v1::ScoreTransitionsRequest* req,
                                                               v1::ScoreTransitionsResponse* resp) {
  const double t0 = Now();
  return Finish(ctx, "ScoreTransitions", DoScoreTransitions(ctx, *req, resp), t0);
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

// --------------------------------------------------------------------------------------
// StreamScore: one reactor per call. Reads and writes run on gRPC's threads; the mutex
// guards the write queue and the finish state.
class StreamReactor final : public grpc::ServerBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse> {
 public:
  StreamReactor(NaturalnessService* service, grpc::CallbackServerContext* ctx) : service_(service), ctx_(ctx) {
    t0_ = Now();
    const int open = ++service_->open_streams_;
    service_->metrics_->StreamOpened();
    if (open > service_->limits_.max_streams) {
      Fail(ResourceExhausted("too many concurrent streams (limit " + std::to_string(service_->limits_.max_streams) + ")"));
      return;
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    const double arrived = Now();
    if (!ok) {  // the client half-closed: last frame, then the summary
      OnClientDone();
      return;
    }
    Status s = HandleRequest(arrived);
    if (!s.ok()) {
      Fail(s);
      return;
    }
    StartRead(&request_);
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mu_);
    // A frame answer is out: its latency runs from the frame's arrival to here.
    if (ok && queue_.front().arrived > 0) service_->metrics_->FrameLatency(Now() - queue_.front().arrived);
    queue_.pop_front();
    if (!ok) {
      // The client went away; nothing more can be written.
      queue_.clear();
      if (!finished_) {
        finished_ = true;
        ReleaseSlot();
        Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client gone"));
      }
      return;
    }
    if (!queue_.empty()) {
      StartWrite(&queue_.front().message);
    } else if (finish_pending_ && !finished_) {
      finished_ = true;
      ReleaseSlot();
      Finish(ToGrpcStatus(final_status_));
    }
  }

  void OnDone() override {
    service_->metrics_->StreamClosed();
    service_->metrics_->Request("StreamScore", CodeName(final_status_), Now() - t0_);
    {
      std::lock_guard<std::mutex> lock(mu_);
      ReleaseSlot();
    }
    delete this;
  }

  void OnCancel() override {}

 private:
  Status HandleRequest(double arrived) {
    if (request_.has_start()) {
      if (scorer_) return InvalidArgument("a second StreamStart in one stream");
      const auto& st = request_.start();
      NATMO_ASSIGN_OR_RETURN(model_, service_->registry_->Get(st.model()));
      if (!st.profile().empty() && st.profile() != model_->ensemble->profile().name)
        return FailedPrecondition("stream frames follow profile '" + st.profile() + "' but model '" +
                                  model_->ensemble->info().name + "' needs '" + model_->ensemble->profile().name + "'");
      const double rate = st.frame_rate() > 0 ? st.frame_rate() : kFeatureRate;
      if (!std::isfinite(rate) || rate > 10000) return InvalidArgument("frame_rate must be between 0 and 10000 Hz");
      member_frames_ = st.member_frames();
      scorer_ = std::make_unique<StreamScorer>(model_->ensemble, rate);
      return Status::Ok();
    }
    if (!request_.has_frame()) return InvalidArgument("empty stream message: send StreamStart, then frames");
    if (!scorer_) return InvalidArgument("the first stream message must be StreamStart");
    if (++frames_in_ > service_->limits_.max_frames)
      return ResourceExhausted("stream exceeds the server's limit of " + std::to_string(service_->limits_.max_frames) +
                               " frames");
    NATMO_ASSIGN_OR_RETURN(CanonicalFrame f, FrameFromProto(request_.frame(), model_->ensemble->profile(),
                                                            "stream frame " + std::to_string(frames_in_ - 1)));
    ready_.clear();
    NATMO_RETURN_IF_ERROR(scorer_->Push(f, &ready_));
    Emit(arrived);
    return Status::Ok();
  }

  void Emit(double arrived) {
    if (ready_.empty()) return;
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& r : ready_) {
      v1::StreamScoreResponse resp;
      FillFrameScore(*model_->ensemble, r, member_frames_, resp.mutable_frame());
      Enqueue(std::move(resp), arrived);
    }
    service_->metrics_->FramesScored(static_cast<double>(ready_.size()));
  }

  void OnClientDone() {
    if (!scorer_) {
      Fail(InvalidArgument("the stream closed before StreamStart"));
      return;
    }
    ready_.clear();
    Status s = scorer_->Finish(&ready_);
    if (s.ok()) Emit(Now());
    auto summary = s.ok() ? scorer_->Summary() : Result<ClipScore>(s);
    if (!summary.ok()) {
      Fail(summary.status());
      return;
    }
    v1::StreamScoreResponse resp;
    v1::ScoreOptions opts;
    opts.set_omit_frames(true);  // the frames were streamed already
    FillResponse(*model_->ensemble, *summary, opts, resp.mutable_summary());
    std::lock_guard<std::mutex> lock(mu_);
    Enqueue(std::move(resp));
    RequestFinish(Status::Ok());
  }

  // Call with mu_ held.
  // `arrived`: when the frame that produced this answer arrived (0 for the summary).
  void Enqueue(v1::StreamScoreResponse resp, double arrived = 0) {
    if (finished_) return;
    queue_.push_back({std::move(resp), arrived});
    if (queue_.size() == 1) StartWrite(&queue_.front().message);
  }

  // Call with mu_ held: finish once the queued writes are out.
  void RequestFinish(const Status& s) {
    if (finish_pending_) return;
    final_status_ = s;
    finish_pending_ = true;
    if (queue_.empty() && !finished_) {
      finished_ = true;
      ReleaseSlot();
      Finish(ToGrpcStatus(s));
    }
  }

  // Call with mu_ held. The stream's slot under --max-streams is freed when the server
  // finishes the call, not in OnDone: the client can see the status (and open its next
  // stream) before gRPC runs OnDone.
  void ReleaseSlot() {
    if (slot_released_) return;
    slot_released_ = true;
    --service_->open_streams_;
  }

  void Fail(const Status& s) {
    if (s.code() != StatusCode::kCancelled) spdlog::info("StreamScore from {}: {}", ctx_->peer(), s.ToString());
    std::lock_guard<std::mutex> lock(mu_);
    RequestFinish(s);
  }

  NaturalnessService* service_;
  grpc::CallbackServerContext* ctx_;
  double t0_ = 0;
  v1::StreamScoreRequest request_;
  std::shared_ptr<const LoadedModel> model_;
  std::unique_ptr<StreamScorer> scorer_;
  bool member_frames_ = false;
  int64_t frames_in_ = 0;
  std::vector<StreamScorer::FrameResult> ready_;
  std::mutex mu_;
  struct Outgoing {
    v1::StreamScoreResponse message;
    double arrived;
  };
  std::deque<Outgoing> queue_;
  bool finish_pending_ = false, finished_ = false, slot_released_ = false;
  Status final_status_;
};

grpc::ServerBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse>* NaturalnessService::StreamScore(
    grpc::CallbackServerContext* ctx) {
  return new StreamReactor(this, ctx);
}

}  // namespace natmo::server
