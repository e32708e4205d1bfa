#include "client/lib/natmo_client.h"

#include <filesystem>

#include "core/common/file_util.h"
#include "core/common/text_scanner.h"
#include "core/motion/reader.h"
#include "core/features/features.h"
#include "core/ensemble/clip_scoring.h"
#include "core/retarget/retarget.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace natmo::client {
namespace fs = std::filesystem;

Status FromGrpcStatus(const grpc::Status& s) {
  if (s.ok()) return Status::Ok();
  StatusCode c = StatusCode::kUnavailable;
  switch (s.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT: c = StatusCode::kInvalidArgument; break;
    case grpc::StatusCode::NOT_FOUND: c = StatusCode::kNotFound; break;
    case grpc::StatusCode::FAILED_PRECONDITION: c = StatusCode::kFailedPrecondition; break;
    case grpc::StatusCode::RESOURCE_EXHAUSTED: c = StatusCode::kResourceExhausted; break;
    case grpc::StatusCode::DATA_LOSS: c = StatusCode::kDataLoss; break;
    case grpc::StatusCode::UNIMPLEMENTED: c = StatusCode::kUnimplemented; break;
    case grpc::StatusCode::CANCELLED: c = StatusCode::kCancelled; break;
    case grpc::StatusCode::DEADLINE_EXCEEDED: c = StatusCode::kDeadlineExceeded; break;
    case grpc::StatusCode::INTERNAL: c = StatusCode::kInternal; break;
    default: c = StatusCode::kUnavailable; break;
  }
  return Status(c, s.error_message());
}

Result<v1::Clip> ClipFromFile(const std::string& path, const std::string& asf_path, double amc_rate) {
  MotionFileOptions o;
  o.asf_path = asf_path;
  o.amc_frame_rate = amc_rate;
  return ClipFromFile(path, o);
}

Result<v1::Clip> ClipFromFile(const std::string& path, const MotionFileOptions& options) {
  v1::Clip clip;
  auto* f = clip.mutable_file();
  const MotionReader* reader = ReaderForPath(path);
  if (!reader)
    return InvalidArgument(path + ": unknown motion file type '" + fs::path(path).extension().string() +
                           "' (natmo reads " + ReaderExtensions() + ")");
  // Bytes, not text: a file need not be UTF-8 (a Latin-1 BVH, a binary FBX).
  NATMO_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path, options.max_bytes));
  f->set_data(std::move(bytes));
  f->set_name(path);
  f->set_format(std::string(reader->format()));
  f->set_animation(options.animation);
  f->set_sample_rate(options.sample_rate);
  if (reader->format() == "amc") {
    f->set_amc_frame_rate(options.amc_frame_rate);
    std::string asf = options.asf_path;
    if (asf.empty()) {
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(fs::path(path).parent_path().empty() ? "." : fs::path(path).parent_path(), ec))
        if (ToLower(e.path().extension().string()) == ".asf") {
          if (!asf.empty()) return InvalidArgument(path + ": several .asf files beside it; choose one with --asf");
          asf = e.path().string();
        }
      if (asf.empty()) return NotFound(path + ": no .asf skeleton beside it (give one with --asf)");
    }
    NATMO_ASSIGN_OR_RETURN(std::string asf_bytes, ReadFile(asf, size_t{1} << 26));
    f->set_asf_data(std::move(asf_bytes));
  }
  return clip;
}

namespace {
void PutQuaternion(const Eigen::Quaterniond& q, v1::Quaternion* out) {
  out->set_w(q.w());
  out->set_x(q.x());
  out->set_y(q.y());
  out->set_z(q.z());
}
void PutRoot(const CanonicalFrame& cf, v1::Frame* fr) {
  fr->mutable_root_position()->set_x(cf.root_position.x());
  fr->mutable_root_position()->set_y(cf.root_position.y());
  fr->mutable_root_position()->set_z(cf.root_position.z());
  PutQuaternion(cf.root_rotation, fr->mutable_root_rotation());
}
}  // namespace

Result<std::vector<v1::Frame>> FramesFromMotion(const Motion& motion, const SkeletonProfile& profile) {
  NATMO_ASSIGN_OR_RETURN(ProfileMatch match, MatchProfile(profile, motion.skeleton));
  const Retargeter rig = Retargeter::Legacy(match);
  std::vector<v1::Frame> out(motion.num_frames);
  for (int f = 0; f < motion.num_frames; ++f) {
    // Root world pose via the canonical reduction; joints as the skeleton stores them.
    PutRoot(rig.Frame(motion, f), &out[f]);
    for (int c = 0; c < kNumCanonicalJoints; ++c)
      PutQuaternion(match.joints[c] >= 0 ? motion.rotation(f, match.joints[c]) : profile.reference[c], out[f].add_joints());
  }
  return out;
}

std::vector<v1::Frame> FramesToProto(const std::vector<CanonicalFrame>& frames) {
  std::vector<v1::Frame> out(frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    PutRoot(frames[f], &out[f]);
    for (const auto& q : frames[f].local) PutQuaternion(q, out[f].add_joints());
  }
  return out;
}

Result<Retargeter> RigForModel(const Motion& motion, const v1::ModelInfo& model, const SkeletonProfile* profile) {
  return BindRigForModel(model.name(), model.feature_layout() >= 2 ? 2 : 1, model.profile(), motion, profile);
}

Result<ModelFrames> FramesForModel(const Motion& motion, const v1::ModelInfo& model, const SkeletonProfile* profile) {
  ModelFrames out;
  if (model.feature_layout() >= 2) {  // 0: a server from before the canonical body, layout 1
    NATMO_ASSIGN_OR_RETURN(Retargeter rig, RigForModel(motion, model, profile));
    NATMO_ASSIGN_OR_RETURN(std::vector<CanonicalFrame> frames, rig.Frames(motion, &out.warnings));
    if (!rig.all_present())
      out.warnings.push_back("the rig lacks some canonical joints; as frames they are sent as identity rotations");
    out.frames = FramesToProto(frames);
    out.profile_name = "canonical";
    return out;
  }
  NATMO_ASSIGN_OR_RETURN(SkeletonProfile p, FindProfile(model.profile()));
  NATMO_ASSIGN_OR_RETURN(out.frames, FramesFromMotion(motion, p));
  out.profile_name = p.name;
  return out;
}

Result<std::unique_ptr<Client>> Client::Connect(const ClientOptions& o) {
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (o.tls_ca_file.empty() && o.tls_cert_file.empty()) {
    creds = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    if (!o.tls_ca_file.empty()) {
      NATMO_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFile(o.tls_ca_file, 1 << 20));
    }
    if (!o.tls_cert_file.empty() || !o.tls_key_file.empty()) {
      if (o.tls_cert_file.empty() || o.tls_key_file.empty())
        return InvalidArgument("a client certificate needs both --tls-cert and --tls-key");
      NATMO_ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadFile(o.tls_cert_file, 1 << 20));
      NATMO_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadFile(o.tls_key_file, 1 << 20));
    }
    creds = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(256 * 1024 * 1024);
  args.SetMaxSendMessageSize(256 * 1024 * 1024);
  if (!o.tls_server_name.empty()) args.SetSslTargetNameOverride(o.tls_server_name);
  if (o.private_connection) args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto channel = grpc::CreateCustomChannel(o.address, creds, args);
  return std::unique_ptr<Client>(new Client(channel, o.deadline_seconds));
}

Client::Client(std::shared_ptr<grpc::Channel> channel, double deadline)
    : channel_(std::move(channel)), stub_(v1::Naturalness::NewStub(channel_)), deadline_(deadline) {}

void Client::SetDeadline(grpc::ClientContext* ctx) const {
  if (deadline_ > 0)
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(static_cast<int64_t>(deadline_ * 1000)));
}

Result<v1::ScoreSequenceResponse> Client::Score(const v1::ScoreSequenceRequest& request) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::ScoreSequenceResponse resp;
  NATMO_RETURN_IF_ERROR(FromGrpcStatus(stub_->ScoreSequence(&ctx, request, &resp)));
  return resp;
}

Result<v1::ScoreSequenceResponse> Client::ScoreFile(const std::string& path, const v1::ModelSpec& model,
                                                    const v1::ScoreOptions& options) {
  v1::ScoreSequenceRequest req;
  NATMO_ASSIGN_OR_RETURN(*req.mutable_clip(), ClipFromFile(path));
  *req.mutable_model() = model;
  *req.mutable_options() = options;
  return Score(req);
}

Result<v1::ScoreTransitionsResponse> Client::ScoreTransitions(const v1::ScoreTransitionsRequest& request) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::ScoreTransitionsResponse resp;
  NATMO_RETURN_IF_ERROR(FromGrpcStatus(stub_->ScoreTransitions(&ctx, request, &resp)));
  return resp;
}

Result<v1::ListModelsResponse> Client::ListModels() {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::ListModelsResponse resp;
  NATMO_RETURN_IF_ERROR(FromGrpcStatus(stub_->ListModels(&ctx, v1::ListModelsRequest(), &resp)));
  return resp;
}

Result<v1::ModelInfo> Client::GetModel(const v1::ModelSpec& model) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  v1::GetModelRequest req;
  *req.mutable_model() = model;
  v1::ModelInfo resp;
  NATMO_RETURN_IF_ERROR(FromGrpcStatus(stub_->GetModel(&ctx, req, &resp)));
  return resp;
}

Result<bool> Client::Healthy(const std::string& service) {
  auto stub = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  NATMO_RETURN_IF_ERROR(FromGrpcStatus(stub->Check(&ctx, req, &resp)));
  return resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

Result<std::unique_ptr<StreamSession>> Client::OpenStream(const v1::StreamStart& start) {
  auto s = std::unique_ptr<StreamSession>(new StreamSession());
  s->rw_ = stub_->StreamScore(&s->ctx_);
  v1::StreamScoreRequest req;
  *req.mutable_start() = start;
  if (!s->rw_->Write(req)) return FromGrpcStatus(s->rw_->Finish());
  return s;
}

std::unique_ptr<StreamManySession> Client::OpenStreamMany() {
  auto s = std::unique_ptr<StreamManySession>(new StreamManySession());
  s->rw_ = stub_->StreamScoreMany(&s->ctx_);
  return s;
}

bool StreamSession::Send(const v1::Frame& frame) {
  v1::StreamScoreRequest req;
  *req.mutable_frame() = frame;
  return rw_->Write(req);
}

}  // namespace natmo::client
