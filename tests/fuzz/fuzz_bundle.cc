// libFuzzer target for model files past their checksum: the daemon loads whatever a
// model directory holds (at start and on every reload), and a file can pass the
// SHA-256 check and still be wrong (written by another tool, or by a natmo with a bug).
// The input is a bundle's payload (the ModelBundle message without the header, whose
// checksum no mutation would keep). Whatever BuildEnsemble accepts must survive a save
// and a load, and must score a small clip offline and streamed (three streams stepped
// in batches, as the daemon steps a StreamScoreMany call's) without a crash, undefined
// behaviour, a hang or a NaN.
//
// Seeds: NATMO_FUZZ_WRITE_SEEDS=DIR fuzz_bundle -runs=0 trains tiny bundles of each
// family (the HMM ensemble with its tempo and coordination calibration) on synthetic
// clips, writes their payloads to DIR and exits (scripts/fuzz does this first).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/profile.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using natmo::fuzz::Require;

void WriteSeeds(const std::string& dir) {
  struct Seed {
    const char* method;
    bool ensemble, calibrate;
  };
  // Only one seed keeps the calibration: its tempo and coordination models (64 pose
  // clusters) are ~770 KB, the members of a 2-state ensemble ~12 KB.
  for (const Seed s : {Seed{"hmm", true, false}, Seed{"hmm", false, true}, Seed{"mog", false, false},
                       Seed{"nb", false, false}, Seed{"slds", false, false}}) {
    natmo::v1::ModelBundle b = natmo::fuzz::TinyBundle(s.method, s.ensemble);
    if (!s.calibrate) b.clear_calibration();
    const std::string path = dir + "/" + s.method + (s.ensemble ? "-ensemble" : "-single") +
                             (s.calibrate ? "-calibrated" : "") + ".pb";
    std::ofstream(path, std::ios::binary) << b.SerializeAsString();
    std::fprintf(stderr, "fuzz_bundle: wrote %s\n", path.c_str());
  }
}

// The clip every accepted model scores: a CMU-skeleton walk, as the seeds were trained on.
const natmo::Motion& Clip() {
  static const natmo::Motion clip = natmo::testing::SyntheticWalk(11, 24);
  return clip;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  natmo::fuzz::QuietProtobuf();
  natmo::fuzz::WriteSeedsIfAsked(WriteSeeds);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  natmo::v1::ModelBundle bundle;
  if (!bundle.ParseFromArray(data, static_cast<int>(size))) return 0;
  auto ensemble = natmo::BuildEnsemble(bundle, "fuzz.natmo");
  if (!ensemble.ok()) return 0;
  // What was accepted is written and read back as it was.
  auto reread = natmo::ParseBundle(natmo::SerializeBundle(bundle), "fuzz-rewritten.natmo");
  Require(reread.ok() && natmo::BuildEnsemble(*reread, "fuzz-rewritten.natmo").ok(), "an accepted bundle did not reload");

  auto offline = natmo::ScoreMotion(**ensemble, Clip());
  if (offline.ok()) Require(!std::isnan(offline->score), "an accepted model scored NaN offline");

  auto rig = natmo::BindRig(**ensemble, Clip());
  if (rig.ok()) {
    auto frames = rig->Frames(Clip());
    if (frames.ok()) (void)natmo::fuzz::StreamInBatches(*ensemble, *frames, Clip().frame_rate);
  }
  return 0;
}
