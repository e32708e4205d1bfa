// Bundles small enough to train in a test or a fuzzer's start-up (seconds even under
// ASan): 2 states or components, 6 buckets, 2 iterations, one thread, deterministic.
#pragma once

#include <string>

#include "core/train/trainer.h"

namespace natmo::testing {

inline Result<v1::ModelBundle> TrainTinyBundle(const TrainingData& data, const std::string& method, bool ensemble) {
  TrainOptions o;
  o.method = method;
  o.ensemble = ensemble;
  o.states = 2;
  o.components = 2;
  o.buckets = 6;
  o.threads = 1;
  o.fit.max_iterations = 2;
  o.version = 1;
  return TrainBundle(data, o);
}

// A calibration as files before the dynamics test (session 26) wrote it: what the tests
// of older files' scores clear, as the test is newer than theirs.
inline void ClearDynamicsCalibration(v1::Calibration* c) {
  c->clear_dynamics_member();
  c->clear_dynamics_mean();
  c->clear_dynamics_stddev();
  c->clear_dynamics_clip_mean();
  c->clear_dynamics_clip_stddev();
}

// The HMM ensemble (or single full-feature HMM) the clip-statistic tests (dip, splice)
// judge synthetic walks with: 4 states, 3 EM iterations, version 1; enough to know a walk
// from a cut between walks.
inline Result<v1::ModelBundle> TrainSmallHmmEnsemble(const TrainingData& data, bool ensemble = true) {
  TrainOptions o;
  o.method = "hmm";
  o.ensemble = ensemble;
  o.states = 4;
  o.fit.max_iterations = 3;
  o.version = 1;
  return TrainBundle(data, o);
}

}  // namespace natmo::testing
