// The real daemon on loopback, spoken to over gRPC: every RPC, every error, the CLI
// commands, reload (including a failed load and reload under load), TLS and mutual TLS,
// SIGTERM drain, and 64 concurrent streams whose scores equal the offline scores.
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <thread>

#include "client/lib/natmo_client.h"
#include "core/bundle/bundle_io.h"
#include "core/common/rotation.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/bvh.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/server/server_process.h"

namespace natmo {
namespace {

using natmo::testing::Binary;
using natmo::testing::RunCommand;
using natmo::testing::ServerProcess;
using natmo::testing::TempDir;

// One small HMM ensemble on synthetic CMU-named clips, trained once for the suite.
class ServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    fixtures_ = new TempDir();
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(*fixtures_, "train", 6, 120, 500)}, LoadOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    TrainOptions o;
    o.method = "hmm";
    o.states = 4;
    o.fit.max_iterations = 5;
    o.name = "synthetic";
    o.version = 1;
    auto b = TrainBundle(*d, o);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    bundle_ = new v1::ModelBundle(*b);
    for (int i = 0; i < 3; ++i)
      clips_.push_back(fixtures_->Write("clip" + std::to_string(i) + ".bvh",
                                        WriteBvh(natmo::testing::SyntheticWalk(900 + i, 100 + 20 * i))));
  }
  static void TearDownTestSuite() {
    delete bundle_;
    delete fixtures_;
  }
  // A model directory holding the bundle (as models/<name>/<version>/model.natmo).
  static std::string ModelDir(const TempDir& dir, const v1::ModelBundle& b) {
    const std::string p = dir.File("models/" + b.name() + "/" + std::to_string(b.version()) + "/model.natmo");
    std::filesystem::create_directories(std::filesystem::path(p).parent_path());
    EXPECT_TRUE(WriteBundleFile(b, p).ok());
    return dir.File("models");
  }
  // A clip as request frames: retargeted onto the canonical body, as the client library
  // sends a file's frames to a layout-2 model.
  static Result<std::vector<v1::Frame>> RequestFrames(const Motion& m) {
    const auto frames = natmo::testing::CanonicalFramesOf(m);
    if (frames.empty()) return InvalidArgument("the test clip does not retarget");
    return client::FramesToProto(frames);
  }
  // The fixture clips as request frames, and their frame rate.
  static std::vector<std::vector<v1::Frame>> ClipInputs(double* rate) {
    std::vector<std::vector<v1::Frame>> inputs;
    for (const auto& path : clips_) {
      auto motion = LoadMotionFile(path);
      EXPECT_TRUE(motion.ok()) << motion.status().ToString();
      if (!motion.ok()) return {};
      *rate = motion->frame_rate;
      inputs.push_back(*RequestFrames(*motion));
    }
    return inputs;
  }
  static std::unique_ptr<client::Client> Connect(const ServerProcess& s) {
    client::ClientOptions o;
    o.address = s.address();
    return std::move(client::Client::Connect(o)).value();
  }
  static double OfflineScore(const std::string& path) {
    auto e = BuildEnsemble(*bundle_, "offline");
    auto m = LoadMotionFile(path);
    return ScoreMotion(**e, *m)->score;
  }
  static TempDir* fixtures_;
  static void StreamConcurrentlyAndCompareWithUnary(const std::vector<std::string>& server_flags, int streams);
  static v1::ModelBundle* bundle_;
  static std::vector<std::string> clips_;
};
TempDir* ServerTest::fixtures_ = nullptr;
v1::ModelBundle* ServerTest::bundle_ = nullptr;
std::vector<std::string> ServerTest::clips_;

TEST_F(ServerTest, ScoreSequenceMatchesOfflineAndReportsMembersAndFrames) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  ASSERT_TRUE(*c->Healthy());
  v1::ScoreOptions opts;
  opts.set_member_frames(true);
  auto r = c->ScoreFile(clips_[0], {}, opts);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->model_name(), "synthetic");
  EXPECT_DOUBLE_EQ(r->score(), OfflineScore(clips_[0]));
  EXPECT_EQ(r->members_size(), 26);
  EXPECT_EQ(r->frames_size(), r->frames_scored());
  EXPECT_EQ(r->frames(0).member_scores_size(), 26);
  EXPECT_EQ(r->natural(), r->score() >= r->threshold());
  // Structured frames, retargeted by the client as the model reads them, give the same
  // score as the file.
  auto info = c->GetModel({});
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->feature_layout(), 2);
  EXPECT_EQ(info->profile(), "canonical");
  auto motion = LoadMotionFile(clips_[0]);
  v1::ScoreSequenceRequest req;
  auto* sm = req.mutable_clip()->mutable_frames();
  sm->set_frame_rate(motion->frame_rate);
  auto request_frames = client::FramesForModel(*motion, *info);
  ASSERT_TRUE(request_frames.ok());
  sm->set_profile(request_frames->profile_name);
  for (const auto& fr : request_frames->frames) *sm->add_frames() = fr;
  auto r2 = c->Score(req);
  ASSERT_TRUE(r2.ok()) << r2.status().ToString();
  EXPECT_NEAR(r2->score(), r->score(), 1e-9);
}

// A 120-Hz walk with its left forearm thrown 40 degrees on frame 241 alone, which the
// 30-Hz frames (240, 244) skip: the daemon finds the pop at the source rate however the
// clip reaches it (a file, frames at 120 Hz, a 120-Hz stream), where offline scoring does.
TEST_F(ServerTest, APopBetweenTheThirtyHertzFramesIsFoundHoweverTheClipArrives) {
  Motion walk = natmo::testing::SyntheticWalk(900, 480, 120.0);
  const int radius = walk.skeleton.FindJoint("lradius");
  ASSERT_GE(radius, 0);
  walk.rotation(241, radius) =
      (walk.rotation(241, radius) * Eigen::Quaterniond(Eigen::AngleAxisd(40 * kDegToRad, Eigen::Vector3d::UnitZ())))
          .normalized();
  TempDir dir;
  const std::string path = dir.Write("popped.bvh", WriteBvh(walk));
  auto motion = LoadMotionFile(path);
  ASSERT_TRUE(motion.ok()) << motion.status().ToString();
  auto e = BuildEnsemble(*bundle_, "offline");
  ASSERT_TRUE(e.ok());
  auto offline = ScoreMotion(**e, *motion);
  ASSERT_TRUE(offline.ok()) << offline.status().ToString();
  EXPECT_EQ(offline->pop_joint, kLRadius);
  EXPECT_EQ(offline->pop_frame, 60);
  EXPECT_GT(offline->pop, 25.0);
  EXPECT_LT(offline->pop_z, (*e)->info().threshold);

  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  const auto same_pop = [&](const v1::ScoreSequenceResponse& r, const char* how) {
    EXPECT_EQ(r.pop_joint(), "lradius") << how;
    EXPECT_EQ(r.pop_frame(), 60) << how;
    EXPECT_NEAR(r.pop(), offline->pop, 1e-6) << how;
    EXPECT_LT(r.pop_z(), r.threshold()) << how;
  };
  auto file = c->ScoreFile(path);
  ASSERT_TRUE(file.ok()) << file.status().ToString();
  same_pop(*file, "file");
  EXPECT_DOUBLE_EQ(file->score(), offline->score);

  auto request_frames = RequestFrames(*motion);
  ASSERT_TRUE(request_frames.ok());
  v1::ScoreSequenceRequest req;
  req.mutable_clip()->mutable_frames()->set_frame_rate(motion->frame_rate);
  for (const auto& fr : *request_frames) *req.mutable_clip()->mutable_frames()->add_frames() = fr;
  auto frames = c->Score(req);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  same_pop(*frames, "frames");

  v1::StreamStart start;
  start.set_frame_rate(motion->frame_rate);
  auto session = c->OpenStream(start);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  for (const auto& fr : *request_frames) ASSERT_TRUE((*session)->Send(fr));
  (*session)->CloseSend();
  v1::StreamScoreResponse resp;
  std::optional<v1::ScoreSequenceResponse> summary;
  while ((*session)->Read(&resp))
    if (resp.has_summary()) summary = resp.summary();
  ASSERT_TRUE((*session)->Finish().ok());
  ASSERT_TRUE(summary.has_value());
  same_pop(*summary, "stream");
}

TEST_F(ServerTest, ErrorsAreClearAndTheServerKeepsServing) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-frames", "500",
                        "--max-message-mb", "1"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  auto expect = [&](const v1::ScoreSequenceRequest& req, StatusCode code, const std::string& text) {
    auto r = c->Score(req);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), code) << r.status().ToString();
    EXPECT_NE(r.status().message().find(text), std::string::npos) << r.status().message();
  };
  v1::ScoreSequenceRequest bad;
  bad.mutable_clip()->mutable_file()->set_format("bvh");
  bad.mutable_clip()->mutable_file()->set_name("cut.bvh");
  std::string text = WriteBvh(natmo::testing::SyntheticWalk(1, 20));
  bad.mutable_clip()->mutable_file()->set_text(text.substr(0, text.size() - 40));
  expect(bad, StatusCode::kInvalidArgument, "cut.bvh:");
  std::string nan = text;
  const size_t last_line = nan.rfind('\n', nan.size() - 2) + 1;
  nan.replace(last_line, nan.find(' ', last_line) - last_line, "nan");
  bad.mutable_clip()->mutable_file()->set_text(nan);
  // NaN in the root's position: it reaches the canonical body, so it is refused, by frame and line.
  expect(bad, StatusCode::kInvalidArgument, "a value is not finite, and the joint moves the canonical body");
  // The same file as bytes, its root named in Latin-1 (0xFC is 'ü'): the error quotes the
  // name as UTF-8, so a protobuf/gRPC client can decode it.
  {
    v1::ScoreSequenceRequest bytes_req;
    auto* f = bytes_req.mutable_clip()->mutable_file();
    f->set_name("latin1.bvh");
    std::string latin1 = nan;
    const size_t root = latin1.find("ROOT ") + 5;
    latin1.replace(root, latin1.find_first_of("\r\n", root) - root, "H\xfc" "fte");
    f->set_data(latin1);
    expect(bytes_req, StatusCode::kInvalidArgument, "joint 'H\xc3\xbc" "fte': a value is not finite");
    // A binary file that is no motion format natmo reads is refused by name, not parsed.
    f->set_name("render.png");
    f->set_data(std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16));
    expect(bytes_req, StatusCode::kInvalidArgument, "render.png");
    // Binary bytes under a motion name: the reader names the file and what it found.
    f->set_name("scene.fbx");
    expect(bytes_req, StatusCode::kInvalidArgument, "scene.fbx");
    f->set_name("take.glb");
    expect(bytes_req, StatusCode::kInvalidArgument, "take.glb");
  }
  // Wrong skeleton.
  Skeleton other;
  Joint j;
  j.name = "pelvis";
  j.channels = {{Channel::Kind::kRotation, Axis::kZ}};
  other.joints.push_back(j);
  other.source_format = SourceFormat::kBvh;
  bad.mutable_clip()->mutable_file()->set_text(WriteBvh(MakeRestMotion(other, 30, 5)));
  expect(bad, StatusCode::kFailedPrecondition, "wrong skeleton");
  // Unknown model.
  v1::ScoreSequenceRequest unknown;
  *unknown.mutable_clip() = *client::ClipFromFile(clips_[0]);
  unknown.mutable_model()->set_name("nope");
  expect(unknown, StatusCode::kNotFound, "no model 'nope'");
  unknown.mutable_model()->set_name("synthetic");
  unknown.mutable_model()->set_version(9);
  expect(unknown, StatusCode::kNotFound, "has no version 9");
  // Too many frames, too large a message.
  v1::ScoreSequenceRequest big;
  *big.mutable_clip() = *client::ClipFromFile(fixtures_->Write("long.bvh", WriteBvh(natmo::testing::SyntheticWalk(3, 600))));
  expect(big, StatusCode::kResourceExhausted, "exceed the server's limit of 500");
  big.mutable_clip()->mutable_file()->set_text(std::string(2 << 20, ' '));
  expect(big, StatusCode::kResourceExhausted, "");
  // Few frames at a low rate are many at 30 Hz: the limit counts those (20 frames at
  // 0.1 Hz are 5,701), in a file and in structured frames alike, before resampling.
  Motion slow = natmo::testing::SyntheticWalk(4, 20);
  slow.frame_rate = 0.1;
  *big.mutable_clip() = *client::ClipFromFile(fixtures_->Write("slow.bvh", WriteBvh(slow)));
  expect(big, StatusCode::kResourceExhausted, "20 frames at 0.1 Hz are 5701 frames at 30 Hz");
  {
    v1::ScoreSequenceRequest few;
    auto* sm = few.mutable_clip()->mutable_frames();
    sm->set_frame_rate(0.1);
    auto request_frames = RequestFrames(slow);
    ASSERT_TRUE(request_frames.ok()) << request_frames.status().ToString();
    for (const auto& fr : *request_frames) *sm->add_frames() = fr;
    expect(few, StatusCode::kResourceExhausted, "20 frames at 0.1 Hz are 5701 frames at 30 Hz");
    // A stream at 0.1 Hz: its third frame would make 601 frames at 30 Hz.
    v1::StreamStart start;
    start.set_frame_rate(0.1);
    auto stream = c->OpenStream(start);
    ASSERT_TRUE(stream.ok()) << stream.status().ToString();
    for (int i = 0; i < 3; ++i) (*stream)->Send((*request_frames)[static_cast<size_t>(i)]);
    (*stream)->CloseSend();
    v1::StreamScoreResponse resp;
    int answers = 0;
    while ((*stream)->Read(&resp)) answers += resp.has_frame();
    const Status st = (*stream)->Finish();
    EXPECT_EQ(st.code(), StatusCode::kResourceExhausted) << st.ToString();
    EXPECT_NE(st.message().find("stream: 3 frames at 0.1 Hz are 601 frames at 30 Hz"), std::string::npos) << st.message();
    EXPECT_LE(answers, 601);
    // A rate that is not a rate is an error, never silently the default.
    sm->set_frame_rate(std::nan(""));
    expect(few, StatusCode::kInvalidArgument, "frame_rate must be 0 (unset) or above 0");
    sm->set_frame_rate(-30);
    expect(few, StatusCode::kInvalidArgument, "got -30");
    v1::ScoreSequenceRequest amc = few;
    *amc.mutable_clip() = *client::ClipFromFile(clips_[0]);
    amc.mutable_clip()->mutable_file()->set_amc_frame_rate(-1);
    expect(amc, StatusCode::kInvalidArgument, "amc_frame_rate must be 0 (unset)");
    start.set_frame_rate(-5);
    auto negative = c->OpenStream(start);
    ASSERT_TRUE(negative.ok()) << negative.status().ToString();
    (*negative)->CloseSend();
    while ((*negative)->Read(&resp)) {
    }
    const Status refused = (*negative)->Finish();
    EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument) << refused.ToString();
    EXPECT_NE(refused.message().find("StreamStart frame_rate must be"), std::string::npos) << refused.message();
  }
  // Bad structured frames.
  v1::ScoreSequenceRequest frames;
  frames.mutable_clip()->mutable_frames()->set_frame_rate(30);
  frames.mutable_clip()->mutable_frames()->add_frames()->add_joints()->set_w(1);
  expect(frames, StatusCode::kInvalidArgument, "frame 0: 1 joint rotations");
  // Still serving.
  EXPECT_TRUE(c->ScoreFile(clips_[1]).ok());
  EXPECT_TRUE(*c->Healthy());
}

// `streams` concurrent StreamScore calls, each answered frame by frame, each summary equal
// to the unary score of the same clip.
void ServerTest::StreamConcurrentlyAndCompareWithUnary(const std::vector<std::string>& server_flags, int streams) {
  TempDir dir;
  std::vector<std::string> args = {"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic"};
  args.insert(args.end(), server_flags.begin(), server_flags.end());
  ServerProcess server(args);
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  std::vector<double> offline;
  for (const auto& p : clips_) offline.push_back(c->ScoreFile(p)->score());
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int s = 0; s < streams; ++s)
    threads.emplace_back([&, s] {
      const std::string& path = clips_[s % clips_.size()];
      auto motion = LoadMotionFile(path);
      v1::StreamStart start;
      start.set_frame_rate(motion->frame_rate);
      auto session = c->OpenStream(start);
      if (!session.ok()) return (void)++failures;
      auto frames_to_send = RequestFrames(*motion);
      if (!frames_to_send.ok()) return (void)++failures;
      for (const auto& fr : *frames_to_send)
        if (!(*session)->Send(fr)) return (void)++failures;
      (*session)->CloseSend();
      v1::StreamScoreResponse resp;
      int frames = 0;
      double summary = 0;
      bool got_summary = false;
      while ((*session)->Read(&resp)) {
        if (resp.has_frame()) {
          if (resp.frame().frame() != frames) ++failures;
          ++frames;
        } else {
          summary = resp.summary().score();
          got_summary = true;
        }
      }
      if (!(*session)->Finish().ok() || !got_summary || frames != motion->num_frames ||
          std::abs(summary - offline[s % clips_.size()]) > 1e-9 * std::max(1.0, std::abs(summary)))
        ++failures;
    });
  for (auto& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0) << server.log();
}

// Summaries on the summary lane (the daemon's default).
// ScoreSequence's and ScoreTransitions' requests are parsed by the daemon's handler, not by
// gRPC: on the gRPC thread when small, on the bulk lane from --bulk-kib (here 1 KiB, so
// every clip goes there). Both score as offline; bytes that are no request message get
// INVALID_ARGUMENT saying so.
TEST_F(ServerTest, ScoreSequenceIsParsedByTheDaemonOnEitherLane) {
  for (const char* bulk_kib : {"1024", "1"}) {
    SCOPED_TRACE(std::string("--bulk-kib ") + bulk_kib);
    TempDir dir;
    ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--bulk-kib", bulk_kib});
    ASSERT_GT(server.port(), 0) << server.log();
    auto c = Connect(server);
    for (const auto& clip : clips_) {
      auto scored = c->ScoreFile(clip);
      ASSERT_TRUE(scored.ok()) << scored.status().ToString() << server.log();
      EXPECT_NEAR(scored->score(), OfflineScore(clip), 1e-6);
    }
    grpc::TemplatedGenericStub<grpc::ByteBuffer, grpc::ByteBuffer> generic(c->channel());
    for (const std::string method : {"ScoreSequence", "ScoreTransitions"})
    for (size_t size : {size_t{40}, size_t{4000}}) {  // under and over 1 KiB
      SCOPED_TRACE(method);
      const std::string junk(size, '\xff');
      grpc::Slice slice(junk);
      grpc::ByteBuffer request(&slice, 1), response;
      grpc::ClientContext ctx;
      grpc::CompletionQueue cq;
      auto call = generic.PrepareUnaryCall(&ctx, "/natmo.v1.Naturalness/" + method, request, &cq);
      call->StartCall();
      grpc::Status st;
      call->Finish(&response, &st, reinterpret_cast<void*>(1));
      void* tag = nullptr;
      bool ok = false;
      ASSERT_TRUE(cq.Next(&tag, &ok));
      EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
      EXPECT_NE(st.error_message().find("is not a " + method + "Request message"), std::string::npos)
          << st.error_message();
      EXPECT_NE(st.error_message().find(std::to_string(size) + " bytes"), std::string::npos) << st.error_message();
      cq.Shutdown();
      while (cq.Next(&tag, &ok)) {
      }
    }
    auto again = c->ScoreFile(clips_[0]);
    ASSERT_TRUE(again.ok()) << again.status().ToString();
    EXPECT_FALSE(server.Exited());
  }
}

TEST_F(ServerTest, StreamingAnswersEveryFrameAndAgreesWithUnaryFor64ConcurrentStreams) {
  StreamConcurrentlyAndCompareWithUnary({}, 64);
}

// --bulk-threads 0: no lanes, each summary on the gRPC thread that read the client's close.
TEST_F(ServerTest, StreamSummariesWithoutLanesAgreeWithUnaryToo) {
  StreamConcurrentlyAndCompareWithUnary({"--bulk-threads", "0"}, 16);
}

TEST_F(ServerTest, StreamProtocolErrors) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-streams", "1"});
  ASSERT_GT(server.port(), 0);
  auto c = Connect(server);
  // A frame before StreamStart is refused... (OpenStream always sends a start, so use a bad profile)
  v1::StreamStart start;
  start.set_profile("bandai-namco");
  auto s = c->OpenStream(start);
  ASSERT_TRUE(s.ok());
  v1::StreamScoreResponse resp;
  EXPECT_FALSE((*s)->Read(&resp));
  Status st = (*s)->Finish();
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition) << st.ToString();
  // Over the stream limit: one open stream, a second is refused.
  auto first = c->OpenStream(v1::StreamStart());
  ASSERT_TRUE(first.ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  auto second = c->OpenStream(v1::StreamStart());
  ASSERT_TRUE(second.ok());
  EXPECT_FALSE((*second)->Read(&resp));
  EXPECT_EQ((*second)->Finish().code(), StatusCode::kResourceExhausted);
  (*first)->CloseSend();
  while ((*first)->Read(&resp)) {
  }
  EXPECT_EQ((*first)->Finish().code(), StatusCode::kInvalidArgument);  // no frames at all
}

// Every open stream keeps its frames' coordination residuals and joint accelerations until its summary, and all
// of them share one budget (--max-stream-history-mb): the stream that finds it full fails
// with RESOURCE_EXHAUSTED naming the flag, the daemon keeps serving, and the memory of a
// stream that has ended counts as free again.
TEST_F(ServerTest, StreamHistoriesShareOneBudget) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic",
                        "--max-stream-history-mb", "1"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  const Motion long_walk = natmo::testing::SyntheticWalk(5, 4000);  // at 30 Hz
  auto frames = RequestFrames(long_walk);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  // Sends the first n frames in one stream; its answers and its final status.
  auto run = [&](size_t n) -> std::pair<int, Status> {
    v1::StreamStart start;
    start.set_frame_rate(30);
    auto stream = c->OpenStream(start);
    if (!stream.ok()) return {0, stream.status()};
    for (size_t i = 0; i < n && (*stream)->Send((*frames)[i]); ++i) {
    }
    (*stream)->CloseSend();
    v1::StreamScoreResponse resp;
    int answers = 0;
    while ((*stream)->Read(&resp)) answers += resp.has_frame();
    return {answers, (*stream)->Finish()};
  };
  // A frame keeps 18 joints x 4 floats of coordination residuals, its pose cluster (a
  // byte, to measure the residuals in degrees) and 18 floats of joint accelerations (the
  // burst statistic), each in chunks of 256 frames (73,728 + 256 + 18,432 B): 11 of each
  // fit in 1 MiB, 2,816 frames, and the frame that needs the 12th is refused.
  const auto [answers, status] = run(frames->size());
  EXPECT_EQ(status.code(), StatusCode::kResourceExhausted) << status.ToString();
  EXPECT_NE(status.message().find("--max-stream-history-mb"), std::string::npos) << status.message();
  EXPECT_EQ(answers, 2816);
  // That stream has ended: its history is freed (once the server has let the call go,
  // which may be a moment after the client saw its status), and a stream of 2,500
  // frames is scored in full.
  std::pair<int, Status> after{0, Status::Ok()};
  for (int attempt = 0; attempt < 50; ++attempt) {
    after = run(2500);
    if (after.second.code() != StatusCode::kResourceExhausted) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(after.second.ok()) << after.second.ToString();
  EXPECT_EQ(after.first, 2500);
  // Both streams' shares given back (the gauge falls to 0 once the server lets them go;
  // up to 10 s, for the sanitizer tree beside a parallel ctest).
  double held = -1;
  for (int attempt = 0; attempt < 200 && held != 0; ++attempt) {
    if (attempt) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    held = server.Metric("natmo_stream_history_bytes");
  }
  EXPECT_EQ(held, 0.0);
  // While a stream is open, the gauge holds its whole chunks: 100 frames, one of each.
  v1::StreamStart start;
  start.set_frame_rate(30);
  auto open = c->OpenStream(start);
  ASSERT_TRUE(open.ok()) << open.status().ToString();
  for (size_t i = 0; i < 100; ++i) ASSERT_TRUE((*open)->Send((*frames)[i]));
  v1::StreamScoreResponse resp;
  for (int i = 0; i < 99; ++i) ASSERT_TRUE((*open)->Read(&resp));  // frame 99 waits for frame 100
  EXPECT_EQ(server.Metric("natmo_stream_history_bytes"), 73728.0 + 18432.0 + 256.0);
  (*open)->CloseSend();
  while ((*open)->Read(&resp)) {
  }
  EXPECT_TRUE((*open)->Finish().ok());
}

// StreamScoreMany calls are limited whatever they carry (--max-many-calls): an empty call
// still holds memory. Over the limit a call is refused with RESOURCE_EXHAUSTED; a finished
// call gives its place back.
TEST_F(ServerTest, StreamScoreManyCallsAreLimited) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-many-calls", "1"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  v1::StreamManyResponse resp;
  auto first = c->OpenStreamMany();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  auto second = c->OpenStreamMany();
  second->CloseSend();  // without the limit: an empty call that finishes OK
  EXPECT_FALSE(second->Read(&resp));
  const Status refused = second->Finish();
  EXPECT_EQ(refused.code(), StatusCode::kResourceExhausted) << refused.ToString();
  EXPECT_NE(refused.message().find("StreamScoreMany calls (limit 1)"), std::string::npos) << refused.ToString();
  first->CloseSend();
  EXPECT_FALSE(first->Read(&resp));
  EXPECT_TRUE(first->Finish().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // OnDone gives the place back
  auto third = c->OpenStreamMany();
  third->CloseSend();
  EXPECT_FALSE(third->Read(&resp));
  EXPECT_TRUE(third->Finish().ok()) << server.log();
}

// StreamScoreMany: logical streams interleaved over one call answer as separate StreamScore
// calls do (every frame score and the summary, to float rounding: a message's frames are scored as
// one batch, emissions as one product); an error ends only its own logical
// stream; half-closing ends the rest; each logical stream holds a --max-streams slot, and
// the slots come back when the call ends.
TEST_F(ServerTest, StreamScoreManyMultiplexesLogicalStreams) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-streams", "4"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  double rate = 0;
  const auto inputs = ClipInputs(&rate);
  ASSERT_EQ(inputs.size(), clips_.size());
  std::vector<std::vector<v1::FrameScore>> expected_frames;
  std::vector<v1::ScoreSequenceResponse> expected_summary;
  for (const auto& input : inputs) {
    v1::StreamStart start;
    start.set_frame_rate(rate);
    auto session = c->OpenStream(start);
    ASSERT_TRUE(session.ok());
    for (const auto& f : input) ASSERT_TRUE((*session)->Send(f));
    (*session)->CloseSend();
    expected_frames.emplace_back();
    v1::StreamScoreResponse resp;
    while ((*session)->Read(&resp)) {
      if (resp.has_frame()) expected_frames.back().push_back(resp.frame());
      if (resp.has_summary()) expected_summary.push_back(resp.summary());
    }
    ASSERT_TRUE((*session)->Finish().ok());
  }
  ASSERT_EQ(expected_summary.size(), clips_.size());

  auto many = c->OpenStreamMany();
  std::map<uint64_t, std::vector<v1::FrameScore>> frames;
  std::map<uint64_t, v1::ScoreSequenceResponse> summaries;
  std::map<uint64_t, v1::StreamError> errors;
  std::thread reader([&] {
    v1::StreamManyResponse resp;
    while (many->Read(&resp))
      for (const auto& a : resp.answers()) {
        if (a.has_frame()) frames[a.stream()].push_back(a.frame());
        if (a.has_summary()) summaries[a.stream()] = a.summary();
        if (a.has_error()) errors[a.stream()] = a.error();
      }
  });
  v1::StreamStart good;
  good.set_frame_rate(rate);
  v1::StreamStart bad_profile = good;
  bad_profile.set_profile("bandai-namco");
  auto start = [&](v1::StreamManyRequest* r, uint64_t id, const v1::StreamStart& st) {
    auto* item = r->add_items();
    item->set_stream(id);
    *item->mutable_start() = st;
  };
  v1::StreamManyRequest first;
  for (uint64_t id = 10; id < 13; ++id) start(&first, id, good);
  start(&first, 13, bad_profile);  // refused: its slot comes back at once
  start(&first, 14, good);
  start(&first, 14, good);         // a second start ends logical stream 14
  start(&first, 15, good);         // the fourth slot; never sent a frame
  start(&first, 16, good);         // a fifth: over the limit
  auto* stray = first.add_items();  // a frame for a stream that was never opened
  stray->set_stream(99);
  *stray->mutable_frame() = inputs[0][0];
  ASSERT_TRUE(many->Send(first));
  // One frame of each clip per message, as a crowd's frames would arrive; clip 0 is ended
  // explicitly, clips 1 and 2 by the half-close.
  for (size_t t = 0; t < inputs.back().size(); ++t) {
    v1::StreamManyRequest r;
    for (size_t k = 0; k < inputs.size(); ++k) {
      if (t < inputs[k].size()) {
        auto* item = r.add_items();
        item->set_stream(10 + k);
        *item->mutable_frame() = inputs[k][t];
      }
      if (k == 0 && t + 1 == inputs[0].size()) {
        auto* end = r.add_items();
        end->set_stream(10);
        end->set_end(true);
      }
    }
    ASSERT_TRUE(many->Send(r));
  }
  many->CloseSend();
  reader.join();
  Status st = many->Finish();
  EXPECT_TRUE(st.ok()) << st.ToString();

  for (size_t k = 0; k < inputs.size(); ++k) {
    const uint64_t id = 10 + k;
    ASSERT_EQ(frames[id].size(), expected_frames[k].size()) << id;
    // Float rounding: a batch's HMM products sum in another order than one stream's.
    auto near = [](double a, double b) { return std::abs(a - b) <= 1e-6 * std::max(1.0, std::abs(b)); };
    for (size_t f = 0; f < frames[id].size(); ++f) {
      EXPECT_EQ(frames[id][f].frame(), expected_frames[k][f].frame());
      EXPECT_TRUE(near(frames[id][f].score(), expected_frames[k][f].score())) << id << " frame " << f;
      EXPECT_TRUE(near(frames[id][f].running_score(), expected_frames[k][f].running_score())) << id << " frame " << f;
      EXPECT_EQ(frames[id][f].worst_member(), expected_frames[k][f].worst_member());
    }
    ASSERT_TRUE(summaries.count(id)) << id;
    EXPECT_TRUE(near(summaries[id].score(), expected_summary[k].score())) << id;
    EXPECT_EQ(summaries[id].frames_scored(), expected_summary[k].frames_scored());
    EXPECT_FALSE(errors.count(id)) << errors[id].message();
  }
  auto code = [&](uint64_t id) { return errors.count(id) ? errors[id].code() : -1; };
  EXPECT_EQ(code(13), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION)) << errors[13].message();
  EXPECT_EQ(code(14), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT)) << errors[14].message();
  EXPECT_NE(errors[14].message().find("second StreamStart"), std::string::npos) << errors[14].message();
  EXPECT_EQ(code(15), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT)) << errors[15].message();  // no frames
  EXPECT_EQ(code(16), static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED)) << errors[16].message();
  EXPECT_EQ(code(99), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT)) << errors[99].message();
  EXPECT_NE(errors[99].message().find("logical stream 99 is not open"), std::string::npos) << errors[99].message();
  EXPECT_FALSE(frames.count(13) || frames.count(14) || frames.count(16) || frames.count(99));

  // Every slot came back: a new call opens four logical streams (and refuses a fifth).
  auto again = c->OpenStreamMany();
  v1::StreamManyRequest r;
  for (uint64_t id = 0; id < 5; ++id) start(&r, id, good);
  ASSERT_TRUE(again->Send(r));
  again->CloseSend();
  int exhausted = 0, no_frames = 0;
  v1::StreamManyResponse resp;
  while (again->Read(&resp))
    for (const auto& a : resp.answers()) {
      ASSERT_TRUE(a.has_error());
      exhausted += a.error().code() == static_cast<int>(grpc::StatusCode::RESOURCE_EXHAUSTED);
      no_frames += a.error().code() == static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT);
    }
  const Status again_status = again->Finish();
  EXPECT_TRUE(again_status.ok()) << again_status.ToString();
  EXPECT_EQ(exhausted, 1);
  EXPECT_EQ(no_frames, 4);
}

// A message of ends followed at once by the client's close queues two summary-lane tasks
// for one call, the second possibly before the first has returned. With one flag for
// "work pending" the first task's return cleared it, the reactor was deleted under the
// second, and the daemon died in about one call in 25 (session 20): lane tasks are counted.
TEST_F(ServerTest, StreamScoreManyEndsThenCloseOnManyCallsKeepTheDaemonServing) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  double rate = 0;
  const auto inputs = ClipInputs(&rate);
  ASSERT_FALSE(inputs.empty());
  v1::StreamStart good;
  good.set_frame_rate(rate);
  const size_t frames = std::min<size_t>(20, inputs[0].size());
  for (int call = 0; call < 100; ++call) {
    auto many = c->OpenStreamMany();
    v1::StreamManyRequest r;
    for (uint64_t id = 0; id < 3; ++id) {
      auto* item = r.add_items();
      item->set_stream(id);
      *item->mutable_start() = good;
    }
    for (size_t t = 0; t < frames; ++t)
      for (uint64_t id = 0; id < 3; ++id) {
        auto* item = r.add_items();
        item->set_stream(id);
        *item->mutable_frame() = inputs[0][t];
      }
    ASSERT_TRUE(many->Send(r));
    v1::StreamManyRequest ends;  // ends 0 and 1 on the lane; the close then ends 2 there too
    for (uint64_t id = 0; id < 2; ++id) {
      auto* item = ends.add_items();
      item->set_stream(id);
      item->set_end(true);
    }
    ASSERT_TRUE(many->Send(ends));
    many->CloseSend();
    int summaries = 0;
    v1::StreamManyResponse resp;
    while (many->Read(&resp))
      for (const auto& a : resp.answers()) {
        summaries += a.has_summary();
        EXPECT_FALSE(a.has_error()) << "call " << call << ": " << a.error().message();
      }
    const Status st = many->Finish();
    ASSERT_TRUE(st.ok()) << "call " << call << ": " << st.ToString() << "\n" << server.log();
    EXPECT_EQ(summaries, 3) << "call " << call;
  }
  EXPECT_FALSE(server.Exited()) << server.log();
}

// --scoring-threads and --bdp-probe change only speed: a message's members stepped on
// helper threads, over a connection whose window the probe grows, answer with the same
// bits as the daemon without either. Twelve logical streams (the clips, each four times,
// phase-shifted) send one frame each per message: 12 frames, above the size at which a
// batch hands members out.
TEST_F(ServerTest, StreamScoreManyHelperThreadsAndTheBdpProbeGiveTheSameBits) {
  double rate = 0;
  const auto inputs = ClipInputs(&rate);
  ASSERT_EQ(inputs.size(), clips_.size());
  constexpr uint64_t kStreams = 12;
  auto scores = [&](const char* helpers, bool bdp_probe) {
    TempDir dir;
    std::vector<std::string> flags = {"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic",
                                      "--scoring-threads", helpers};
    if (bdp_probe) flags.push_back("--bdp-probe");
    ServerProcess server(flags);
    EXPECT_GT(server.port(), 0) << server.log();
    std::map<uint64_t, std::vector<double>> out;
    if (server.port() <= 0) return out;
    // The flags took effect: the daemon says how many helpers it started, and the probe's state.
    EXPECT_NE(server.log().find(std::string(helpers) + " scoring helper thread(s)"), std::string::npos) << server.log();
    EXPECT_NE(server.log().find(bdp_probe ? "HTTP/2 BDP probe on" : "HTTP/2 BDP probe off"), std::string::npos)
        << server.log();
    auto c = Connect(server);
    auto many = c->OpenStreamMany();
    std::thread reader([&] {
      v1::StreamManyResponse resp;
      while (many->Read(&resp))
        for (const auto& a : resp.answers()) {
          if (a.has_frame()) out[a.stream()].push_back(a.frame().score());
          if (a.has_summary()) out[a.stream()].push_back(a.summary().score());
          EXPECT_FALSE(a.has_error()) << a.error().message();
        }
    });
    v1::StreamManyRequest r;
    for (uint64_t id = 0; id < kStreams; ++id) {
      auto* item = r.add_items();
      item->set_stream(id);
      item->mutable_start()->set_frame_rate(rate);
    }
    EXPECT_TRUE(many->Send(r));
    const size_t length = inputs[0].size();
    for (size_t t = 0; t < length; ++t) {
      r.Clear();
      for (uint64_t id = 0; id < kStreams; ++id) {
        const auto& clip = inputs[id % inputs.size()];
        auto* item = r.add_items();
        item->set_stream(id);
        *item->mutable_frame() = clip[(t + 5 * id) % clip.size()];
      }
      EXPECT_TRUE(many->Send(r));
    }
    many->CloseSend();
    reader.join();
    EXPECT_TRUE(many->Finish().ok());
    return out;
  };
  const auto alone = scores("0", false), helped = scores("1", true);
  ASSERT_EQ(alone.size(), kStreams);
  ASSERT_EQ(helped.size(), kStreams);
  for (const auto& [id, s] : alone) {
    ASSERT_GT(s.size(), 10u) << id;
    EXPECT_EQ(helped.at(id), s) << "logical stream " << id;
  }
}

// A client that does not read until the daemon says it paused reading (its log, once per
// call): true once it has, false after a minute. Waiting on the pause, not a fixed time,
// holds under sanitizers too. The tests run the daemon with --max-queued-answers 1 (one
// answer message queued pauses the reads): the transport alone can absorb all of a
// test's answers (it did under ASan, 14,000 with member scores), so only a small queue
// makes every call pause and resume many times.
bool AwaitReadPause(const ServerProcess& server) {
  for (int i = 0; i < 3000; ++i) {
    if (server.log().find("reading paused until it catches up") != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// A client that stops reading: the server stops reading its requests while answers wait
// (bounded memory) and resumes when they drain; nothing is lost either way.
TEST_F(ServerTest, StreamScoreManyPausesForASlowReader) {
  TempDir dir;
  ServerProcess server(
      {"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-queued-answers", "1"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  double rate = 0;  // ClipInputs' rate: the last clip's, clips_[2]
  const auto inputs = ClipInputs(&rate);
  ASSERT_EQ(inputs.size(), clips_.size());
  const auto& input = inputs[2];
  auto many = c->OpenStreamMany();
  v1::StreamManyRequest r;
  auto* s = r.add_items();
  s->set_stream(7);
  s->mutable_start()->set_frame_rate(rate);
  s->mutable_start()->set_member_frames(true);  // large answers fill the transport sooner
  ASSERT_TRUE(many->Send(r));
  int answered = 0, summaries = 0;
  bool paused = false;
  std::thread reader([&] {
    paused = AwaitReadPause(server);
    v1::StreamManyResponse resp;
    while (many->Read(&resp))
      for (const auto& a : resp.answers()) {
        answered += a.has_frame() && a.frame().member_scores_size() == 26;
        summaries += a.has_summary();
      }
  });
  const int rounds = 10;  // 1,400 answers: the call pauses and resumes many times
  for (int k = 0; k < rounds; ++k)
    for (const auto& f : input) {
      v1::StreamManyRequest one;
      auto* item = one.add_items();
      item->set_stream(7);
      *item->mutable_frame() = f;
      ASSERT_TRUE(many->Send(one));
    }
  many->CloseSend();
  reader.join();
  EXPECT_TRUE(many->Finish().ok());
  EXPECT_EQ(answered, rounds * static_cast<int>(input.size()));
  EXPECT_EQ(summaries, 1);
  EXPECT_TRUE(paused) << server.log();
  EXPECT_NE(server.log().find("StreamScoreMany from"), std::string::npos) << server.log();
}

// The same for one stream per call: the daemon stops reading while --max-queued-answers
// answers wait, and every answer still arrives, in order, once the client reads.
// Calls that go quiet are ended by the idle sweep (--stream-idle-seconds) with
// DEADLINE_EXCEEDED naming the flag, 16 a pass: calls that never sent a StreamStart (their
// close fails), calls that started and went quiet, and StreamScoreMany calls. Ending a
// call fails its pending read, which queues the call's close on the summary lane; gRPC
// frees the call's context once OnDone returns, which it mostly did before the lane got
// there, and the close read the context (the client's address, for its log line): the
// daemon died in one hostile-clients run. ASan cannot see that read (it is inside
// libgrpc++), so the test checks what it can: the close of a call that has ended does
// nothing (no log line of its failure), and the daemon keeps serving.
TEST_F(ServerTest, IdleCallsAreEndedByTheSweepAndTheServerKeepsServing) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic",
                        "--stream-idle-seconds", "1", "--max-streams", "256"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  auto stub = v1::Naturalness::NewStub(c->channel());
  constexpr int kSilent = 48, kStarted = 24, kMany = 8;
  struct Call {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReaderWriter<v1::StreamScoreRequest, v1::StreamScoreResponse>> rw;
  };
  for (int round = 0; round < 2; ++round) {
    std::vector<std::unique_ptr<Call>> calls;
    for (int i = 0; i < kSilent + kStarted; ++i) {
      auto call = std::make_unique<Call>();
      call->rw = stub->StreamScore(&call->ctx);
      if (i >= kSilent) {
        v1::StreamScoreRequest start;
        start.mutable_start();
        ASSERT_TRUE(call->rw->Write(start));
      }
      calls.push_back(std::move(call));
    }
    std::vector<std::unique_ptr<client::StreamManySession>> many;
    for (int i = 0; i < kMany; ++i) many.push_back(c->OpenStreamMany());
    for (auto& call : calls) {
      v1::StreamScoreResponse resp;
      EXPECT_FALSE(call->rw->Read(&resp));
      const grpc::Status st = call->rw->Finish();
      EXPECT_EQ(st.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << st.error_message();
      EXPECT_NE(st.error_message().find("--stream-idle-seconds"), std::string::npos) << st.error_message();
    }
    for (auto& m : many) {
      v1::StreamManyResponse resp;
      EXPECT_FALSE(m->Read(&resp));
      const Status st = m->Finish();
      EXPECT_EQ(st.code(), StatusCode::kDeadlineExceeded) << st.ToString();
    }
    ASSERT_FALSE(server.Exited()) << server.log();
    auto scored = c->ScoreFile(clips_[0]);
    ASSERT_TRUE(scored.ok()) << scored.status().ToString() << server.log();
    EXPECT_NEAR(scored->score(), OfflineScore(clips_[0]), 1e-6);
  }
  const std::string log = server.log();
  int ended = 0;
  for (size_t at = log.find(" s, ended"); at != std::string::npos; at = log.find(" s, ended", at + 1)) ++ended;
  EXPECT_EQ(ended, 2 * (kSilent + kStarted + kMany)) << log;
  EXPECT_EQ(log.find("the stream closed before StreamStart"), std::string::npos) << log;
  EXPECT_EQ(log.find("the stream had no frames"), std::string::npos) << log;
}

// A client that cancels its calls (before any message, after StreamStart, after frames;
// StreamScoreMany with a logical stream open) gets CANCELLED, and the daemon spends no
// summary on them and writes no log line for them; calls that fail on the client's
// account are logged at --client-error-log-rate lines a second, the rest counted.
TEST_F(ServerTest, CancelledCallsGetNoSummaryAndFailedCallsAreLoggedAtARate) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-streams",
                        "256", "--client-error-log-rate", "5"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  auto stub = v1::Naturalness::NewStub(c->channel());
  double rate = 0;
  const auto inputs = ClipInputs(&rate);
  ASSERT_FALSE(inputs.empty());
  constexpr int kEach = 16, kFrames = 20;
  struct Call {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReaderWriter<v1::StreamScoreRequest, v1::StreamScoreResponse>> rw;
  };
  for (int stage = 0; stage < 3; ++stage) {  // 0: no message, 1: StreamStart, 2: and frames
    std::vector<std::unique_ptr<Call>> calls;
    for (int i = 0; i < kEach; ++i) {
      auto call = std::make_unique<Call>();
      call->rw = stub->StreamScore(&call->ctx);
      if (stage >= 1) {
        v1::StreamScoreRequest start;
        start.mutable_start()->set_frame_rate(rate);
        ASSERT_TRUE(call->rw->Write(start));
      }
      if (stage == 2) {
        v1::StreamScoreRequest frame;
        for (int f = 0; f < kFrames; ++f) {
          *frame.mutable_frame() = inputs[0][f];
          ASSERT_TRUE(call->rw->Write(frame));
        }
        v1::StreamScoreResponse resp;
        ASSERT_TRUE(call->rw->Read(&resp)) << "frames are answered before the cancel";
        EXPECT_TRUE(resp.has_frame());
      }
      calls.push_back(std::move(call));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the starts reach the daemon
    for (auto& call : calls) call->ctx.TryCancel();
    for (auto& call : calls) EXPECT_EQ(call->rw->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  for (int i = 0; i < 4; ++i) {
    auto many = c->OpenStreamMany();
    v1::StreamManyRequest req;
    auto* start = req.add_items();
    start->set_stream(7);
    start->mutable_start()->set_frame_rate(rate);
    for (int f = 0; f < kFrames; ++f) {
      auto* item = req.add_items();
      item->set_stream(7);
      *item->mutable_frame() = inputs[1][f];
    }
    ASSERT_TRUE(many->Send(req));
    v1::StreamManyResponse resp;
    ASSERT_TRUE(many->Read(&resp));
    many->Cancel();
    EXPECT_FALSE(many->Read(&resp)) << "no summary follows the cancel";
    EXPECT_EQ(many->Finish().code(), StatusCode::kCancelled);
  }
  auto scored = c->ScoreFile(clips_[0]);
  ASSERT_TRUE(scored.ok()) << scored.status().ToString() << server.log();
  EXPECT_NEAR(scored->score(), OfflineScore(clips_[0]), 1e-6);
  std::string log = server.log();
  EXPECT_EQ(log.find("closed before StreamStart"), std::string::npos) << log;
  EXPECT_EQ(log.find("had no frames"), std::string::npos) << log;
  EXPECT_EQ(log.find("CANCELLED"), std::string::npos) << log;

  // 40 calls that fail on the client's account, as fast as they go: each gets its status,
  // the log holds a few seconds' rate of them, and the next line written says how many it left out.
  v1::ScoreSequenceRequest unknown;
  unknown.mutable_model()->set_name("no-such-model");
  unknown.mutable_clip()->mutable_file()->set_name("walk.bvh");
  unknown.mutable_clip()->mutable_file()->set_text(WriteBvh(natmo::testing::SyntheticWalk(3, 40)));
  auto count = [](const std::string& text, const std::string& what) {
    int n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 40; ++i) EXPECT_EQ(c->Score(unknown).status().code(), StatusCode::kNotFound);
  const double burst_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  EXPECT_EQ(c->Score(unknown).status().code(), StatusCode::kNotFound);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  log = server.log();
  const int written = count(log, "no-such-model");
  EXPECT_GE(written, 6) << log;  // the burst's first second, and the last call
  EXPECT_LE(written, 5 * (static_cast<int>(burst_seconds) + 2) + 1) << log;
  EXPECT_NE(log.find("more client error(s) not logged"), std::string::npos) << log;
}

TEST_F(ServerTest, StreamScorePausesForASlowReader) {
  TempDir dir;
  ServerProcess server(
      {"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-queued-answers", "1"});
  ASSERT_GT(server.port(), 0) << server.log();
  auto c = Connect(server);
  double rate = 0;  // ClipInputs' rate: the last clip's, clips_[2]
  const auto inputs = ClipInputs(&rate);
  ASSERT_EQ(inputs.size(), clips_.size());
  const auto& input = inputs[2];
  v1::StreamStart start;
  start.set_frame_rate(rate);
  start.set_member_frames(true);  // large answers fill the transport sooner
  auto session = c->OpenStream(start);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  int answered = 0, in_order = 0, summaries = 0;
  bool paused = false;
  std::thread reader([&] {
    paused = AwaitReadPause(server);
    v1::StreamScoreResponse resp;
    while ((*session)->Read(&resp)) {
      if (resp.has_frame()) {
        in_order += resp.frame().frame() == answered;
        answered += resp.frame().member_scores_size() == 26;
      }
      summaries += resp.has_summary();
    }
  });
  const int rounds = 10;  // 1,400 answers: the call pauses and resumes many times
  for (int k = 0; k < rounds; ++k)
    for (const auto& f : input) ASSERT_TRUE((*session)->Send(f));
  (*session)->CloseSend();
  reader.join();
  EXPECT_TRUE((*session)->Finish().ok());
  EXPECT_EQ(answered, rounds * static_cast<int>(input.size()));
  EXPECT_EQ(in_order, answered);
  EXPECT_EQ(summaries, 1);
  EXPECT_TRUE(paused) << server.log();
  EXPECT_NE(server.log().find("StreamScore from"), std::string::npos) << server.log();
}

TEST_F(ServerTest, ModelsTransitionsAndCliCommands) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic"});
  ASSERT_GT(server.port(), 0);
  auto c = Connect(server);
  auto list = c->ListModels();
  ASSERT_TRUE(list.ok());
  ASSERT_GE(list->models_size(), 1);
  bool found = false;
  for (const auto& m : list->models())
    if (m.name() == "synthetic") {
      found = true;
      EXPECT_EQ(m.method(), "hmm");
      EXPECT_EQ(m.data_digest().size(), 64u);
      EXPECT_EQ(m.training_files(), 6);
      EXPECT_EQ(m.members_size(), 26);
    }
  EXPECT_TRUE(found);
  v1::ModelSpec spec;
  spec.set_name("synthetic");
  EXPECT_EQ(c->GetModel(spec)->version(), 1);
  // Transitions: a clip into itself at the same pose is smooth; one far away is not; a bad index errors.
  v1::ScoreTransitionsRequest tr;
  *tr.mutable_model() = spec;
  *tr.add_clips() = *client::ClipFromFile(clips_[0]);
  *tr.add_clips() = *client::ClipFromFile(clips_[1]);
  auto* t0 = tr.add_transitions();
  t0->set_from_clip(0);
  t0->set_from_frame(40);
  t0->set_to_clip(0);
  t0->set_to_frame(51);
  t0->set_blend_frames(10);
  auto* t1 = tr.add_transitions();
  *t1 = *t0;
  t1->set_to_clip(1);
  t1->set_to_frame(80);
  auto* t2 = tr.add_transitions();
  *t2 = *t0;
  t2->set_to_clip(7);
  // Frames and blends near INT_MAX are checked in 64 bits (their int sums overflowed),
  // and a context longer than the clips takes what the clips have.
  auto* t3 = tr.add_transitions();
  *t3 = *t0;
  t3->set_from_frame(std::numeric_limits<int32_t>::max() - 5);
  t3->set_blend_frames(std::numeric_limits<int32_t>::max() - 5);
  auto* t4 = tr.add_transitions();
  *t4 = *t0;
  t4->set_to_frame(std::numeric_limits<int32_t>::min() + 5);  // minus the blend of 10
  auto* t5 = tr.add_transitions();
  *t5 = *t0;
  t5->set_context_frames(std::numeric_limits<int32_t>::max());
  auto r = c->ScoreTransitions(tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_EQ(r->results_size(), 6);
  EXPECT_TRUE(r->results(0).error().empty()) << r->results(0).error();
  EXPECT_TRUE(r->results(1).error().empty());
  EXPECT_NE(r->results(2).error().find("out of range"), std::string::npos);
  EXPECT_NE(r->results(3).error().find("is outside clip A"), std::string::npos) << r->results(3).error();
  EXPECT_NE(r->results(4).error().find("is outside clip B"), std::string::npos) << r->results(4).error();
  EXPECT_TRUE(r->results(5).error().empty()) << r->results(5).error();
  // CLI: score (exit 0/1 by verdict), models, health, stream, transitions, json.
  const std::string natmo = Binary("client/natmo") + " ";
  auto score = RunCommand(natmo + "score --json --model synthetic --server " + server.address() + " " + clips_[0]);
  ASSERT_TRUE(score.exit_code == 0 || score.exit_code == 1) << score.output;
  auto j = nlohmann::json::parse(score.output);
  EXPECT_NEAR(j[0]["score"].get<double>(), OfflineScore(clips_[0]), 1e-9);
  EXPECT_EQ(score.exit_code, j[0]["natural"].get<bool>() ? 0 : 1);
  EXPECT_EQ(RunCommand(natmo + "health --server " + server.address()).output, "SERVING\n");
  EXPECT_NE(RunCommand(natmo + "models --server " + server.address()).output.find("synthetic"), std::string::npos);
  auto stream = RunCommand(natmo + "stream --fast --json --server " + server.address() + " " + clips_[1]);
  ASSERT_TRUE(stream.exit_code == 0 || stream.exit_code == 1) << stream.output;
  EXPECT_NE(stream.output.find("\"running_score\""), std::string::npos);
  const std::string spec_file = dir.Write("t.json", "{\"clips\": [\"" + clips_[0] + "\", \"" + clips_[1] +
                                                        "\"], \"transitions\": [{\"from_clip\": 0, \"from_frame\": 40, "
                                                        "\"to_clip\": 1, \"to_frame\": 60, \"blend_frames\": 8}]}");
  auto trans = RunCommand(natmo + "transitions --json --server " + server.address() + " " + spec_file);
  EXPECT_EQ(trans.exit_code, 0) << trans.output;
  auto missing = RunCommand(natmo + "score --server " + server.address() + " " + dir.File("none.bvh"));
  EXPECT_EQ(missing.exit_code, 2);
  EXPECT_NE(missing.output.find("NOT_FOUND"), std::string::npos);
  auto down = RunCommand(natmo + "health --server 127.0.0.1:1");
  EXPECT_EQ(down.exit_code, 2);
}

// natmo bench-load against the real daemon: every frame sent is answered, latencies are
// measured, the stream limit shows up as counted errors (exit 1), not a hang.
TEST_F(ServerTest, BenchLoadCountsAnswersLatenciesAndErrors) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--max-streams", "8"});
  ASSERT_GT(server.port(), 0);
  const std::string natmo = Binary("client/natmo") + " bench-load --json --server " + server.address() + " ";
  auto ok = RunCommand(natmo + "--streams 8 --unary 1 --rate 60 --seconds 1.5 " + clips_[2]);
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  const auto j = nlohmann::json::parse(ok.output);
  EXPECT_EQ(j["errors"], 0);
  const auto& st = j["streams"];
  EXPECT_EQ(st["count"], 8);
  EXPECT_GE(st["frames_sent"].get<int>(), 8 * 89);  // 60 Hz for 1.5 s
  // At 60 Hz input the model answers every second input frame (30 Hz), the last at close.
  EXPECT_NEAR(st["answers"].get<double>(), st["frames_sent"].get<double>() / 2, 8 * 1.0);
  EXPECT_EQ(st["summaries"], 8);
  const auto& lat = st["frame_latency"];
  EXPECT_GT(lat["count"].get<int>(), 8 * 30);
  EXPECT_GT(lat["p50_ms"].get<double>(), 0.0);
  EXPECT_LE(lat["p50_ms"].get<double>(), lat["p99_ms"].get<double>());
  EXPECT_LE(lat["p99_ms"].get<double>(), lat["max_ms"].get<double>());
  EXPECT_GT(j["unary"]["request_latency"]["count"].get<int>(), 0);
  auto over = RunCommand(natmo + "--streams 12 --seconds 0.5 " + clips_[0]);
  EXPECT_EQ(over.exit_code, 1) << over.output;
  const auto o = nlohmann::json::parse(over.output);
  EXPECT_EQ(o["streams"]["errors"], 4);
  EXPECT_NE(o["first_error"].get<std::string>().find("too many concurrent streams"), std::string::npos);
  // Multiplexed: 8 logical streams over 3 StreamScoreMany calls (3 + 3 + 2), 5 ms ticks,
  // 0.5 s of warm-up and 1 s measured. Each call carries a consecutive run of phases
  // unless --phases spread puts stream g on call g mod 3.
  auto many = RunCommand(natmo + "--streams 8 --multiplex 3 --tick-ms 5 --rate 60 --warmup-seconds 0.5 --seconds 1 " +
                         clips_[2]);
  ASSERT_EQ(many.exit_code, 0) << many.output;
  const auto m = nlohmann::json::parse(many.output)["streams"];
  EXPECT_EQ(m["calls"], 3);
  EXPECT_EQ(m["errors"], 0);
  EXPECT_EQ(m["frames_sent"].get<int>(), 8 * 90);  // every frame that fell due in 1.5 s at 60 Hz
  EXPECT_NEAR(m["answers"].get<double>(), 8 * 45, 8 * 1.0);
  EXPECT_EQ(m["summaries"], 8);
  EXPECT_GE(m["frame_latency"]["count"].get<int>(), 8 * 29);  // the measured second's answers
  // Latency counts from when a frame fell due, so it includes waiting for its tick.
  EXPECT_GT(m["frame_latency"]["p50_ms"].get<double>(), 0.0);
  // The warm-up's frames are answered but reported apart; the timeline holds both, a
  // second each; a frame's wait in the generator is part of its latency.
  const int measured = m["frame_latency"]["count"].get<int>(), warmup = m["warmup_frame_latency"]["count"].get<int>();
  EXPECT_GT(warmup, 8 * 10);
  int in_timeline = 0;
  for (const auto& sec : m["timeline"]) in_timeline += sec["count"].get<int>();
  EXPECT_EQ(in_timeline, measured + warmup);
  EXPECT_EQ(m["timeline"].size(), 2u);
  EXPECT_EQ(m["send_delay"]["count"].get<int>(), measured);
  EXPECT_LE(m["send_delay"]["max_ms"].get<double>(), m["frame_latency"]["max_ms"].get<double>());
  EXPECT_EQ(m["phases"], "grouped");
  EXPECT_EQ(m["streams_per_call"], nlohmann::json::parse("[3, 3, 2]"));
  EXPECT_EQ(m["frames_sent_per_call"], nlohmann::json::parse("[270, 270, 180]"));
  for (const char* phases : {"", "--phases spread "}) {
    auto seven = RunCommand(natmo + "--streams 7 --multiplex 3 --tick-ms 5 --rate 60 --seconds 0.5 " + phases + clips_[2]);
    ASSERT_EQ(seven.exit_code, 0) << seven.output;
    const auto s7 = nlohmann::json::parse(seven.output)["streams"];
    const bool grouped = *phases == '\0';
    EXPECT_EQ(s7["phases"], grouped ? "grouped" : "spread");
    // 7 = 3 + 2 + 2 spread over the calls, 3 + 3 + 1 in consecutive runs.
    EXPECT_EQ(s7["streams_per_call"], nlohmann::json::parse(grouped ? "[3, 3, 1]" : "[3, 2, 2]"));
    EXPECT_EQ(s7["frames_sent_per_call"], nlohmann::json::parse(grouped ? "[90, 90, 30]" : "[90, 60, 60]"));
    EXPECT_EQ(s7["errors"], 0);
    EXPECT_EQ(s7["summaries"], 7);
  }
  auto many_over = RunCommand(natmo + "--streams 12 --multiplex 12 --seconds 0.5 " + clips_[0]);
  EXPECT_EQ(many_over.exit_code, 1) << many_over.output;
  const auto mo = nlohmann::json::parse(many_over.output);
  EXPECT_EQ(mo["streams"]["errors"], 4);  // four logical streams over the limit of 8
  EXPECT_NE(mo["first_error"].get<std::string>().find("too many concurrent streams"), std::string::npos);
}

TEST_F(ServerTest, ReloadPicksUpNewVersionsKeepsServingOnBadFilesAndFailsNoRequestUnderLoad) {
  TempDir dir;
  const std::string models = ModelDir(dir, *bundle_);
  ServerProcess server({"--model-dir", models, "--default-model", "synthetic"});
  ASSERT_GT(server.port(), 0);
  auto c = Connect(server);
  std::atomic<bool> stop{false};
  std::atomic<int> ok{0}, failed{0};
  std::vector<std::thread> load;
  for (int t = 0; t < 4; ++t)
    load.emplace_back([&] {
      while (!stop) {
        auto r = c->ScoreFile(clips_[0]);
        (r.ok() ? ok : failed)++;
      }
    });
  // A corrupt file appears: the old version keeps serving.
  dir.Write("models/synthetic/2/model.natmo", "NATMOMDL garbage");
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  v1::ModelSpec spec;
  spec.set_name("synthetic");
  EXPECT_EQ(c->GetModel(spec)->version(), 1);
  // A good version 2 replaces it (file change detected by the periodic scan).
  v1::ModelBundle v2 = *bundle_;
  v2.set_version(2);
  ASSERT_TRUE(WriteBundleFile(v2, dir.File("models/synthetic/2/model.natmo")).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  EXPECT_EQ(c->GetModel(spec)->version(), 2);
  // SIGHUP reload too (version 3 in a new directory).
  v1::ModelBundle v3 = *bundle_;
  v3.set_version(3);
  std::filesystem::create_directories(dir.File("models/synthetic/3"));
  ASSERT_TRUE(WriteBundleFile(v3, dir.File("models/synthetic/3/model.natmo")).ok());
  server.Signal(SIGHUP);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_EQ(c->GetModel(spec)->version(), 3);
  spec.set_version(1);
  EXPECT_TRUE(c->GetModel(spec).ok());  // old versions stay addressable
  stop = true;
  for (auto& t : load) t.join();
  EXPECT_GT(ok.load(), 10);
  EXPECT_EQ(failed.load(), 0);
  EXPECT_NE(server.log().find("model load failed, keeping what was serving"), std::string::npos);
}

TEST_F(ServerTest, SigtermDrainsInFlightStreamsAndExitsCleanly) {
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--drain-seconds", "5"});
  ASSERT_GT(server.port(), 0);
  auto c = Connect(server);
  auto motion = LoadMotionFile(clips_[0]);
  v1::StreamStart start;
  start.set_frame_rate(30);
  auto session = c->OpenStream(start);
  ASSERT_TRUE(session.ok());
  const auto all = *RequestFrames(*motion);
  auto frame = [&](int f) { return all[f]; };
  for (int f = 0; f < 10; ++f) ASSERT_TRUE((*session)->Send(frame(f)));
  server.Signal(SIGTERM);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // The open stream is still served during the drain.
  for (int f = 10; f < 20; ++f) (*session)->Send(frame(f));
  (*session)->CloseSend();
  v1::StreamScoreResponse resp;
  int frames = 0;
  bool summary = false;
  while ((*session)->Read(&resp)) {
    if (resp.has_frame()) ++frames;
    else summary = true;
  }
  EXPECT_TRUE((*session)->Finish().ok());
  EXPECT_EQ(frames, 20);
  EXPECT_TRUE(summary);
  EXPECT_EQ(server.Wait(10), 0) << server.log();
  EXPECT_NE(server.log().find("draining"), std::string::npos);
}

TEST_F(ServerTest, StartupErrors) {
  TempDir dir;
  dir.Write("models/bad.natmo", "not a model");
  ServerProcess none({"--model-dir", dir.File("models"), "--no-embedded-model"}, false);
  EXPECT_EQ(none.Wait(10), 2);
  EXPECT_NE(none.log().find("no model could be loaded"), std::string::npos) << none.log();
  ServerProcess half_tls({"--tls-cert", dir.File("x.pem")}, false);
  EXPECT_EQ(half_tls.Wait(10), 2);
  EXPECT_NE(half_tls.log().find("refusing to start in plaintext"), std::string::npos) << half_tls.log();
}

// Certificates made with the openssl command: a CA, a server cert for "localhost", a client cert.
void MakeCerts(const TempDir& d) {
  const std::string q = " >/dev/null 2>&1";
  auto run = [&](const std::string& c) { ASSERT_EQ(RunCommand("cd " + d.path() + " && " + c + q).exit_code, 0) << c; };
  run("openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj /CN=natmo-test-ca");
  d.Write("san.cnf", "subjectAltName=DNS:localhost,IP:127.0.0.1\n");
  run("openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost");
  run("openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 -extfile san.cnf");
  run("openssl req -newkey rsa:2048 -nodes -keyout client.key -out client.csr -subj /CN=natmo-client");
  run("openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem -days 2");
}

TEST_F(ServerTest, TlsAndMutualTls) {
  TempDir certs;
  MakeCerts(certs);
  TempDir dir;
  ServerProcess server({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--tls-cert", certs.File("server.pem"), "--tls-key",
                        certs.File("server.key"), "--tls-client-ca", certs.File("ca.pem"), "--require-client-cert"});
  ASSERT_GT(server.port(), 0) << server.log();
  client::ClientOptions o;
  o.address = "localhost:" + std::to_string(server.port());
  o.deadline_seconds = 5;
  o.tls_ca_file = certs.File("ca.pem");
  // Without a client certificate: refused.
  auto no_cert = client::Client::Connect(o);
  EXPECT_FALSE((*no_cert)->Healthy().ok());
  // Plaintext: refused.
  client::ClientOptions plain;
  plain.address = o.address;
  plain.deadline_seconds = 5;
  EXPECT_FALSE((*client::Client::Connect(plain))->Healthy().ok());
  // With one: served.
  o.tls_cert_file = certs.File("client.pem");
  o.tls_key_file = certs.File("client.key");
  auto mtls = client::Client::Connect(o);
  auto h = (*mtls)->Healthy();
  ASSERT_TRUE(h.ok()) << h.status().ToString() << server.log();
  EXPECT_TRUE(*h);
  EXPECT_TRUE((*mtls)->ScoreFile(clips_[0]).ok());
  // Server-only TLS, and the CLI's TLS flags.
  ServerProcess tls({"--model-dir", ModelDir(dir, *bundle_), "--default-model", "synthetic", "--tls-cert", certs.File("server.pem"), "--tls-key",
                     certs.File("server.key")});
  ASSERT_GT(tls.port(), 0);
  auto cli = RunCommand(Binary("client/natmo") + " health --server localhost:" + std::to_string(tls.port()) +
                        " --tls-ca " + certs.File("ca.pem"));
  EXPECT_EQ(cli.exit_code, 0) << cli.output;
}

}  // namespace
}  // namespace natmo
