// The daemon's calls on gRPC's async completion-queue API, polled by natmo's own threads
// (RunCompletionQueue; one by default). Why not the callback API: gRPC 1.51 runs it on at
// least two "nexting" threads that hand the poller role to each other, ~5 context switches
// per streamed message and ~0.08 cores at 1,000 streams (docs/PERFORMANCE.md, session 14).
// Streaming handlers keep the callback API's shape (BidiReactor); unary handlers are plain
// functions, run on the polling thread when cheap or on a WorkQueue when they score.
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <mutex>

#include "server/work_queue.h"

namespace natmo::server {

// Every operation started on the completion queue names one of these.
class CompletionTag {
 public:
  virtual void Complete(bool ok) = 0;

 protected:
  ~CompletionTag() = default;
};

// An operation's completion as a member function call.
template <class Owner>
class MemberTag final : public CompletionTag {
 public:
  MemberTag(Owner* owner, void (Owner::*method)(bool)) : owner_(owner), method_(method) {}
  void Complete(bool ok) override { (owner_->*method_)(ok); }

 private:
  Owner* owner_;
  void (Owner::*method_)(bool);
};

// A polling thread's loop: runs completions until `cq` is shut down and drained.
inline void RunCompletionQueue(grpc::ServerCompletionQueue* cq) {
  void* tag = nullptr;
  bool ok = false;
  while (cq->Next(&tag, &ok)) static_cast<CompletionTag*>(tag)->Complete(ok);
}

template <class Request, class Response>
class BidiCall;

// What a bidi streaming handler implements, as with the callback API's ServerBidiReactor:
// at most one read and one write in flight, Finish once. After a client cancels, pending
// and later reads and writes complete with ok = false; the reactor still calls Finish.
// OnDone comes last, after Finish and every read and write have completed, and never
// alongside another of its calls: the reactor deletes itself there.
template <class Request, class Response>
class BidiReactor {
 public:
  virtual ~BidiReactor() = default;
  virtual void OnReadDone(bool ok) = 0;
  virtual void OnWriteDone(bool ok) = 0;
  virtual void OnDone() = 0;

 protected:
  explicit BidiReactor(BidiCall<Request, Response>* call) : call_(call) {}
  void StartRead(Request* request) { call_->Read(request); }
  void StartWrite(const Response* response) { call_->Write(response); }
  void Finish(const grpc::Status& status) { call_->Finish(status); }
  grpc::ServerContext* context() { return call_->context(); }

 private:
  BidiCall<Request, Response>* call_;
};

// How one bidi method is awaited (the service's RequestX on the queue) and started.
template <class Request, class Response>
struct BidiMethod {
  std::function<void(grpc::ServerContext*, grpc::ServerAsyncReaderWriter<Response, Request>*, CompletionTag*)> request;
  std::function<BidiReactor<Request, Response>*(BidiCall<Request, Response>*)> start;
};

// One bidi call. The async API needs its context and stream before the call arrives, so
// the call object waits on the queue first, and makes its reactor when the call comes.
// It owns itself: deleted after its reactor's OnDone.
template <class Request, class Response>
class BidiCall {
 public:
  // Waits for the next call of `method` (which outlives every call).
  static void Await(const BidiMethod<Request, Response>* method) { new BidiCall(method); }

  grpc::ServerContext* context() { return &ctx_; }
  void Read(Request* request) {
    Begin();
    stream_.Read(request, &read_done_);
  }
  void Write(const Response* response) {
    Begin();
    stream_.Write(*response, &write_done_);
  }
  void Finish(const grpc::Status& status) {
    Begin();
    stream_.Finish(status, &finish_done_);
  }

 private:
  explicit BidiCall(const BidiMethod<Request, Response>* method) : method_(method), stream_(&ctx_) {
    ctx_.AsyncNotifyWhenDone(&call_done_);
    method_->request(&ctx_, &stream_, &arrived_);
  }

  void Arrived(bool ok) {
    if (!ok) {  // the server is shutting down; the call never started, so no done tag comes
      delete this;
      return;
    }
    Await(method_);
    Begin();  // held while the reactor starts, so that OnDone cannot overtake it
    reactor_ = method_->start(this);
    End();
  }
  void ReadDone(bool ok) {
    reactor_->OnReadDone(ok);
    End();
  }
  void WriteDone(bool ok) {
    reactor_->OnWriteDone(ok);
    End();
  }
  void FinishDone(bool) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      finished_ = true;
    }
    End();
  }
  void CallDone(bool) {
    bool last;
    {
      std::lock_guard<std::mutex> lock(mu_);
      call_done_seen_ = true;
      last = pending_ == 0 && finished_;
    }
    if (last) Destroy();
  }

  void Begin() {
    std::lock_guard<std::mutex> lock(mu_);
    ++pending_;
  }
  void End() {
    bool last;
    {
      std::lock_guard<std::mutex> lock(mu_);
      last = --pending_ == 0 && finished_ && call_done_seen_;
    }
    if (last) Destroy();
  }
  void Destroy() {
    reactor_->OnDone();
    delete this;
  }

  const BidiMethod<Request, Response>* method_;
  grpc::ServerContext ctx_;
  grpc::ServerAsyncReaderWriter<Response, Request> stream_;
  BidiReactor<Request, Response>* reactor_ = nullptr;
  MemberTag<BidiCall> arrived_{this, &BidiCall::Arrived}, read_done_{this, &BidiCall::ReadDone},
      write_done_{this, &BidiCall::WriteDone}, finish_done_{this, &BidiCall::FinishDone},
      call_done_{this, &BidiCall::CallDone};
  std::mutex mu_;  // completions may run on several polling threads
  int pending_ = 0;  // operations started and not completed (+1 while the reactor starts)
  bool finished_ = false, call_done_seen_ = false;
};

// How one unary method is awaited and handled. `queue` null: the handler runs on the
// polling thread (it must be quick); else on the queue's threads, so that scoring a long
// clip never holds up the streams. A full queue answers RESOURCE_EXHAUSTED.
template <class Request, class Response>
struct UnaryMethod {
  std::function<void(grpc::ServerContext*, Request*, grpc::ServerAsyncResponseWriter<Response>*, CompletionTag*)> request;
  std::function<grpc::Status(grpc::ServerContext*, const Request&, Response*)> handle;
  WorkQueue* queue = nullptr;
};

// One unary call, owning itself like BidiCall. It waits for its done tag too, so that the
// context's IsCancelled() tells a handler on a queue thread that the client has gone.
template <class Request, class Response>
class UnaryCall {
 public:
  static void Await(const UnaryMethod<Request, Response>* method) { new UnaryCall(method); }

 private:
  explicit UnaryCall(const UnaryMethod<Request, Response>* method) : method_(method), responder_(&ctx_) {
    ctx_.AsyncNotifyWhenDone(&call_done_);
    method_->request(&ctx_, &request_, &responder_, &arrived_);
  }

  void Arrived(bool ok) {
    if (!ok) {
      delete this;
      return;
    }
    Await(method_);
    if (!method_->queue) return Run();
    if (!method_->queue->TrySubmit([this] { Run(); }))
      responder_.FinishWithError(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                              "the server is busy: " + std::to_string(method_->queue->max_queued()) +
                                                  " scoring calls already wait; retry later"),
                                 &finish_done_);
  }
  void Run() {
    const grpc::Status status = method_->handle(&ctx_, request_, &response_);
    if (status.ok()) responder_.Finish(response_, status, &finish_done_);
    else responder_.FinishWithError(status, &finish_done_);
  }
  void FinishDone(bool) { Settle(&finished_); }
  void CallDone(bool) { Settle(&call_done_seen_); }
  void Settle(bool* flag) {
    bool last;
    {
      std::lock_guard<std::mutex> lock(mu_);
      *flag = true;
      last = finished_ && call_done_seen_;
    }
    if (last) delete this;
  }

  const UnaryMethod<Request, Response>* method_;
  grpc::ServerContext ctx_;
  Request request_;
  Response response_;
  grpc::ServerAsyncResponseWriter<Response> responder_;
  MemberTag<UnaryCall> arrived_{this, &UnaryCall::Arrived}, finish_done_{this, &UnaryCall::FinishDone},
      call_done_{this, &UnaryCall::CallDone};
  std::mutex mu_;
  bool finished_ = false, call_done_seen_ = false;
};

}  // namespace natmo::server
