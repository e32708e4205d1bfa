// natmo's C++ client library: a thin, typed wrapper over the natmo.v1.Naturalness stub
// with TLS, deadlines, file helpers and a blocking streaming session.
//
//   auto client = natmo::client::Client::Connect({.address = "127.0.0.1:50051"});
//   auto r = (*client)->ScoreFile("walk.bvh");
//   if (r.ok() && !r->natural()) ...
//
// Thread-safe: one Client may serve many threads (gRPC channels are).
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/motion/motion_file.h"
#include "core/motion/motion.h"
#include "core/motion/profile.h"
#include "core/retarget/canonical_body.h"
#include "core/retarget/retarget.h"
#include "natmo/v1/naturalness.grpc.pb.h"

namespace natmo::client {

struct ClientOptions {
  std::string address = "127.0.0.1:50051";
  // TLS: a CA to verify the server (enables TLS); a client certificate + key for mTLS.
  std::string tls_ca_file;
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_server_name;  // override the name checked in the server certificate
  double deadline_seconds = 30.0;
  // Its own TCP connection rather than one shared with other channels to the same address
  // (load generators spread streams over several connections).
  bool private_connection = false;
};

// gRPC status -> natmo Status (same codes, same message).
Status FromGrpcStatus(const grpc::Status& s);

// A motion file as a request clip: its bytes, its format from the extension; an .amc with
// its .asf (beside it unless options.asf_path); the animation and sample rate to read.
Result<v1::Clip> ClipFromFile(const std::string& path, const MotionFileOptions& options);
Result<v1::Clip> ClipFromFile(const std::string& path, const std::string& asf_path = "", double amc_rate = 120.0);

// Request frames for `motion` under a layout-1 `profile`: each canonical joint's local
// rotation as the skeleton stores it, the root's world pose in meters. NOT_FOUND when the
// skeleton does not fit the profile.
Result<std::vector<v1::Frame>> FramesFromMotion(const Motion& motion, const SkeletonProfile& profile);
// Canonical frames as request frames.
std::vector<v1::Frame> FramesToProto(const std::vector<CanonicalFrame>& frames);

// How `model` reads `motion`'s rig: the canonical body (layout 2; mapped automatically or by
// `profile`), or the model's profile (layout 1; FAILED_PRECONDITION when it does not fit).
Result<Retargeter> RigForModel(const Motion& motion, const v1::ModelInfo& model, const SkeletonProfile* profile = nullptr);

// `motion` as request frames the way `model` reads them (StructuredMotion clips, streams):
// retargeted onto the canonical body for layout-2 models (the rig mapped automatically, or
// by `profile`), under the model's profile for layout-1 ones. `profile_name` is what the
// frames follow, for StreamStart and StructuredMotion.
struct ModelFrames {
  std::vector<v1::Frame> frames;
  std::string profile_name;
  std::vector<std::string> warnings;
};
Result<ModelFrames> FramesForModel(const Motion& motion, const v1::ModelInfo& model,
                                   const SkeletonProfile* profile = nullptr);

class StreamSession;
class StreamManySession;

class Client {
 public:
  static Result<std::unique_ptr<Client>> Connect(const ClientOptions& options);

  Result<v1::ScoreSequenceResponse> Score(const v1::ScoreSequenceRequest& request);
  Result<v1::ScoreSequenceResponse> ScoreFile(const std::string& path, const v1::ModelSpec& model = {},
                                              const v1::ScoreOptions& options = {});
  Result<v1::ScoreTransitionsResponse> ScoreTransitions(const v1::ScoreTransitionsRequest& request);
  Result<v1::ListModelsResponse> ListModels();
  Result<v1::ModelInfo> GetModel(const v1::ModelSpec& model);
  // grpc.health.v1 Check: true when SERVING.
  Result<bool> Healthy(const std::string& service = "");
  // Opens a StreamScore call and sends its StreamStart. No deadline (streams are long).
  Result<std::unique_ptr<StreamSession>> OpenStream(const v1::StreamStart& start);
  // Opens a StreamScoreMany call (many logical streams over one call). No deadline.
  std::unique_ptr<StreamManySession> OpenStreamMany();

  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  Client(std::shared_ptr<grpc::Channel> channel, double deadline);
  void SetDeadline(grpc::ClientContext* ctx) const;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Naturalness::Stub> stub_;
  double deadline_;
};

// One blocking bidi call, what both streaming sessions share: Read answers, half-close,
// Finish for the call's status, Cancel. Send and Read may run on two threads; each on
// its own is not thread-safe.
template <class Request, class Response>
class BidiSession {
 public:
  // Half-closes: no more messages; the server answers what is left and finishes.
  bool CloseSend() { return rw_->WritesDone(); }
  // False when the call is over; then Finish() tells why.
  bool Read(Response* response) { return rw_->Read(response); }
  Status Finish() { return FromGrpcStatus(rw_->Finish()); }
  void Cancel() { ctx_.TryCancel(); }

 protected:
  friend class Client;
  grpc::ClientContext ctx_;
  std::unique_ptr<grpc::ClientReaderWriter<Request, Response>> rw_;
};

// One StreamScore call: Send frames, Read answers (FrameScore per frame; after CloseSend,
// the last frame's and the summary).
class StreamSession final : public BidiSession<v1::StreamScoreRequest, v1::StreamScoreResponse> {
 public:
  bool Send(const v1::Frame& frame);
};

// One StreamScoreMany call: Send messages of items (starts, frames, ends of any logical
// streams), Read messages of answers; CloseSend ends every logical stream still open.
class StreamManySession final : public BidiSession<v1::StreamManyRequest, v1::StreamManyResponse> {
 public:
  bool Send(const v1::StreamManyRequest& request) { return rw_->Write(request); }
};

}  // namespace natmo::client
