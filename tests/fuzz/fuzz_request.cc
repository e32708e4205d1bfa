// libFuzzer target for what a client sends to ScoreSequence: the request's clip (a
// motion file's text with its rate and skeleton, or structured frames with theirs) as
// the daemon turns it into 30 Hz frames (ClipFrames: rates, the frame limit counted at
// 30 Hz, the skeleton match, each frame's checks), then scored and answered as the daemon
// answers. Any input must end in an error or in finite-or-infinite scores, never in a
// crash, undefined behaviour, a hang, a NaN or more work than the frame limit allows (the
// limit is small here, so a request that slips past it shows up as a timeout).
//
// The model: a tiny calibrated HMM ensemble trained at start on synthetic clips (its
// tempo and coordination tests run too). Seeds: NATMO_FUZZ_WRITE_SEEDS=DIR fuzz_request
// -runs=0 writes a BVH request and a structured-frames request to DIR and exits.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/natmo_client.h"
#include "core/bundle/bundle_io.h"
#include "server/conversions.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using natmo::fuzz::Require;

std::shared_ptr<const natmo::Ensemble>& Model() {
  static std::shared_ptr<const natmo::Ensemble> model;
  return model;
}

void WriteSeeds(const std::string& dir) {
  const natmo::Motion walk = natmo::testing::SyntheticWalk(5, 30);
  natmo::v1::ScoreSequenceRequest file;
  file.mutable_clip()->mutable_file()->set_format("bvh");
  file.mutable_clip()->mutable_file()->set_text(natmo::WriteBvh(walk));
  file.mutable_options()->set_member_frames(true);
  std::ofstream(dir + "/bvh.pb", std::ios::binary) << file.SerializeAsString();

  const auto frames = natmo::testing::CanonicalFramesOf(walk);
  Require(!frames.empty(), "seed frames");
  natmo::v1::ScoreSequenceRequest structured;
  auto* sm = structured.mutable_clip()->mutable_frames();
  sm->set_frame_rate(walk.frame_rate);
  for (const auto& f : natmo::client::FramesToProto(frames)) *sm->add_frames() = f;
  std::ofstream(dir + "/frames.pb", std::ios::binary) << structured.SerializeAsString();
  std::fprintf(stderr, "fuzz_request: wrote %s/bvh.pb and %s/frames.pb\n", dir.c_str(), dir.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  natmo::fuzz::QuietProtobuf();
  natmo::v1::ModelBundle b = natmo::fuzz::TinyBundle("hmm", true);
  auto e = natmo::BuildEnsemble(b, "tiny.natmo");
  Require(e.ok(), "the tiny model did not build");
  Model() = *e;
  natmo::fuzz::WriteSeedsIfAsked(WriteSeeds);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  natmo::v1::ScoreSequenceRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  const natmo::Ensemble& model = *Model();
  natmo::server::Limits limits;
  limits.max_frames = 2000;
  auto clip = natmo::server::ClipFrames(request.clip(), model, limits);
  if (!clip.ok()) return 0;
  Require(clip->frames.size() <= static_cast<size_t>(limits.max_frames), "more 30 Hz frames than the limit lets through");

  auto score = natmo::ScoreRiggedClip(model, *clip);
  if (score.ok()) {
    Require(!std::isnan(score->score), "a request scored NaN");
    natmo::v1::ScoreSequenceResponse response;
    natmo::server::FillResponse(model, *score, request.options(), &response);
  }
  // The same frames streamed, as StreamScoreMany steps them.
  (void)natmo::fuzz::StreamInBatches(Model(), clip->frames, natmo::kFeatureRate);
  return 0;
}
