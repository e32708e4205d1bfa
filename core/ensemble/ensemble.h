// An ensemble (§4): members, each a model over one feature group, combined by the
// paper's rule s = min_i (s_i - mu_i) / sigma_i with s_i = log p(D | theta_i) / T.
// A "single" model is an ensemble with one member over all 151 features. An Ensemble is
// immutable once built and is one servable (STYLE.md §5): it loads and swaps whole.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/features/coordination.h"
#include "core/features/features.h"
#include "core/features/pop.h"
#include "core/features/tempo.h"
#include "core/models/model.h"
#include "core/models/pca.h"
#include "core/motion/profile.h"

namespace natmo {

struct Normalization {
  double mean = 0.0;
  double stddev = 1.0;
  // Windowed per-frame means (window_frames long) on the training data: the scale for
  // per-frame (time-localized) scores.
  int window_frames = 3;
  double window_mean = 0.0;
  double window_stddev = 1.0;
};

struct Member {
  int group_id = -1;         // FeatureGroups() index, -1 = all features
  std::string name;          // group name, "all" for the single model
  std::vector<int> columns;  // feature columns read
  bool active = true;
  Pca pca;
  std::shared_ptr<const SequenceModel> model;  // null when inactive
  Normalization norm;
};

// natmo's extensions beyond the paper's min rule, calibrated on the calibration clips:
// the windowed minimum (short glitches are not averaged away), the pose-conditioned
// tempo statistic (time-stretched motion) and the coordination statistic (a joint pushed
// away from where the rest of the body puts it), as z-scores; the final score is the
// minimum of the sequence score and these.
struct Calibration {
  bool enabled = false;
  double window_mean = 0.0, window_stddev = 1.0;
  double tempo_mean = 0.0, tempo_stddev = 1.0;
  TempoModel tempo;  // empty: no tempo test
  double coordination_mean = 0.0, coordination_stddev = 1.0;
  CoordinationModel coordination;  // empty: no coordination test
  bool smoothness = false;         // false: no smoothness test (files before it)
  double smoothness_mean = 0.0, smoothness_stddev = 1.0;
  // The dip test (ClipScore::dip_z): each member's dip over the calibration clips, trimmed
  // mean and spread, by member index, then the clip statistic's (the lowest member z).
  // Empty: no dip test (files before it).
  std::vector<double> dip_mean, dip_stddev;
  double dip_clip_mean = 0.0, dip_clip_stddev = 1.0;
  bool dip() const { return !dip_mean.empty(); }
  // The splice test (ClipScore::splice_z): the calibration clips' burst statistic, trimmed
  // mean and spread. Needs the dip test. Off in files before it.
  bool burst = false;
  double burst_mean = 0.0, burst_stddev = 1.0;
  // The pop test (ClipScore::pop_z). Empty: off (files before it).
  PopModel pop;
  // The dynamics test (ClipScore::dynamics_z): the members it reads (HMMs of a limb or the
  // whole body), each one's lowest dynamics gain over the calibration clips, trimmed mean
  // and spread (parallel to dynamics_members), then the clip statistic's (the lowest member
  // z). Empty: no dynamics test (files before it).
  std::vector<int> dynamics_members;
  std::vector<double> dynamics_mean, dynamics_stddev;
  double dynamics_clip_mean = 0.0, dynamics_clip_stddev = 1.0;
  bool dynamics() const { return !dynamics_members.empty(); }
};

struct EnsembleInfo {
  std::string name;
  int64_t version = 0;
  std::string method;  // nb | mog | hmm | slds
  bool ensemble = true;
  double threshold = 0.0;
  std::string threshold_source;
  Calibration calibration;
  // kFeatureLayoutCanonicalBody: any humanoid rig; kFeatureLayoutProfile: only skeletons
  // that fit profile() (model files before the canonical body).
  int feature_layout = kFeatureLayoutCanonicalBody;
};

class Ensemble {
 public:
  Ensemble(EnsembleInfo info, SkeletonProfile profile, std::vector<Member> members);
  const EnsembleInfo& info() const { return info_; }
  // Layout 1: the profile clips are bound with. Layout 2: the profile training used, if any
  // (a provenance record; clips of any rig are mapped automatically).
  const SkeletonProfile& profile() const { return profile_; }
  bool canonical_body() const { return info_.feature_layout == kFeatureLayoutCanonicalBody; }
  const std::vector<Member>& members() const { return members_; }
  // Indices of the active members, costliest first (by parameter count, which grows with
  // states and dimensions as a step's cost does): the order to hand them to threads in.
  const std::vector<size_t>& active_by_cost() const { return active_by_cost_; }
  int64_t num_parameters() const;

 private:
  EnsembleInfo info_;
  SkeletonProfile profile_;
  std::vector<Member> members_;
  std::vector<size_t> active_by_cost_;
};

struct MemberScore {
  double log_likelihood = 0.0;  // sum over pieces
  double per_frame = 0.0;       // s_i = log_likelihood / T
  double normalized = 0.0;      // (s_i - mu_i) / sigma_i; +inf for inactive members
};

struct SequenceScore {
  int frames = 0;                    // T, at the feature rate
  double score = 0.0;                // min over active members of normalized
  int worst_member = -1;             // index into members()
  std::vector<MemberScore> members;  // one per member (inactive: normalized = +inf)
  // Per-frame log p(x_t | past) for each member: frames x members (inactive: 0).
  Eigen::MatrixXd frame_log_likelihood;
  // Per-frame dynamics gain (SequenceModel::LogLikelihoodAndGain) of each member that has
  // one: frames x members (others: 0).
  Eigen::MatrixXd frame_gain;
};

// Optional cooperative cancellation (a call its client cancelled, a deadline passed):
// polled between members, so that a cancelled clip stops within one member's cost.
using CancelFn = std::function<bool()>;

// Scores a clip's features. Pieces (hemisphere splits) are scored independently and
// summed. Cost O(T * members * model cost). Thread-safe on a shared const Ensemble.
// CANCELLED when `cancel` says so between members.
Result<SequenceScore> ScoreFeatures(const Ensemble& ensemble, const FeatureSequence& features,
                                    const CancelFn& cancel = {});

// Member normalized score from a member's total log-likelihood over T frames.
inline double Normalize(const Normalization& n, double log_likelihood, int frames) {
  return (log_likelihood / std::max(frames, 1) - n.mean) / n.stddev;
}

}  // namespace natmo
