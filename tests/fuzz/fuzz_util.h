// What the model-file and request fuzzers share: a check that stops the run, protobuf's
// log kept quiet (a mutated message with bad UTF-8 is an expected parse failure, not
// news), and tiny bundles trained on the tests' synthetic clips.
#pragma once

#include <google/protobuf/stubs/logging.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "core/ensemble/clip_scoring.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/tiny_models.h"

namespace natmo::fuzz {

inline void Require(bool ok, const char* what) {
  if (ok) return;
  std::fprintf(stderr, "fuzz: %s\n", what);
  __builtin_trap();
}

inline void QuietProtobuf() {
  google::protobuf::SetLogHandler([](google::protobuf::LogLevel, const char*, int, const std::string&) {});
}

// Seed mode: with NATMO_FUZZ_WRITE_SEEDS=DIR set, `write(DIR)` writes the target's seeds
// and the process exits (scripts/fuzz runs each such target once with -runs=0 first).
inline void WriteSeedsIfAsked(void (*write)(const std::string& dir)) {
  if (const char* dir = std::getenv("NATMO_FUZZ_WRITE_SEEDS")) {
    write(dir);
    std::exit(0);
  }
}

// A tiny bundle of `method` (tests/tiny_models.h) on five synthetic CMU-skeleton walks,
// written and loaded once for every bundle the process trains.
inline v1::ModelBundle TinyBundle(const std::string& method, bool ensemble) {
  static const TrainingData data = [] {
    natmo::testing::TempDir tmp;
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(tmp, "s", 5, 60, 3)}, LoadOptions{});
    Require(d.ok(), "tiny bundle: training data");
    return std::move(d).value();
  }();
  auto b = natmo::testing::TrainTinyBundle(data, method, ensemble);
  Require(b.ok(), "tiny bundle: training");
  return std::move(b).value();
}

// `frames` (at `rate`) streamed as a daemon's StreamScoreMany call streams them: three
// logical streams, the second and third a frame and two behind, each message's frames
// stepped together (StreamBatch, so HMM members take StepBatch). Returns whether every
// stream took every frame and ended; a NaN in any answer or summary stops the run.
inline bool StreamInBatches(const std::shared_ptr<const Ensemble>& ensemble, const std::vector<CanonicalFrame>& frames,
                            double rate) {
  constexpr int kStreams = 3;
  std::vector<std::unique_ptr<StreamScorer>> streams;
  std::vector<std::vector<StreamScorer::FrameResult>> ready(kStreams);
  for (int s = 0; s < kStreams; ++s) streams.push_back(std::make_unique<StreamScorer>(ensemble, rate, s == 0));
  const int n = static_cast<int>(frames.size());
  for (int t = 0; t < n + kStreams - 1; ++t) {
    StreamBatch batch(ensemble, kStreams);
    for (int s = 0; s < kStreams; ++s) {
      const int f = t - s;
      if (f >= 0 && f < n && !streams[s]->Push(frames[f], &ready[s], &batch).ok()) return false;
    }
    batch.Run();
  }
  for (int s = 0; s < kStreams; ++s) {
    if (!streams[s]->Finish(&ready[s]).ok()) return false;
    for (const auto& r : ready[s]) Require(!std::isnan(r.score) && !std::isnan(r.running_score), "a NaN frame score");
    auto summary = streams[s]->Summary();
    if (summary.ok()) Require(!std::isnan(summary->score), "a NaN streamed verdict");
  }
  return true;
}

}  // namespace natmo::fuzz
