#include "core/ensemble/ensemble.h"

#include <algorithm>
#include <limits>

#include "core/features/groups.h"

namespace natmo {

int64_t Ensemble::num_parameters() const {
  int64_t n = 0;
  for (const Member& m : members_) {
    if (!m.active || !m.model) continue;
    n += m.model->num_parameters();
    if (!m.pca.is_identity()) n += m.pca.components.size() + m.pca.mean.size();
  }
  return n;
}

Ensemble::Ensemble(EnsembleInfo info, SkeletonProfile profile, std::vector<Member> members)
    : info_(std::move(info)), profile_(std::move(profile)), members_(std::move(members)) {
  for (size_t i = 0; i < members_.size(); ++i)
    if (members_[i].active && members_[i].model) active_by_cost_.push_back(i);
  std::stable_sort(active_by_cost_.begin(), active_by_cost_.end(), [&](size_t a, size_t b) {
    return members_[a].model->num_parameters() > members_[b].model->num_parameters();
  });
}

Result<SequenceScore> ScoreFeatures(const Ensemble& ensemble, const FeatureSequence& features, const CancelFn& cancel) {
  const auto& members = ensemble.members();
  SequenceScore out;
  out.frames = features.num_frames;
  if (features.num_frames <= 0) return InvalidArgument("no frames to score");
  out.members.resize(members.size());
  out.frame_log_likelihood = Eigen::MatrixXd::Zero(features.num_frames, static_cast<Eigen::Index>(members.size()));
  out.frame_gain = Eigen::MatrixXd::Zero(features.num_frames, static_cast<Eigen::Index>(members.size()));
  Eigen::VectorXd per_frame, gain;
  for (size_t i = 0; i < members.size(); ++i) {
    const Member& m = members[i];
    MemberScore& ms = out.members[i];
    if (!m.active || !m.model) {
      ms.normalized = std::numeric_limits<double>::infinity();
      continue;
    }
    if (cancel && cancel()) return Cancelled("scoring cancelled");
    for (const FeaturePiece& piece : features.pieces) {
      const Eigen::MatrixXd x = m.pca.Project(SelectColumns(piece.data, m.columns));
      if (m.model->has_dynamics_gain()) {
        ms.log_likelihood += m.model->LogLikelihoodAndGain(x, &per_frame, &gain);
        out.frame_gain.col(static_cast<Eigen::Index>(i)).segment(piece.start_frame, gain.size()) = gain;
      } else {
        ms.log_likelihood += m.model->LogLikelihood(x, &per_frame);
      }
      out.frame_log_likelihood.col(static_cast<Eigen::Index>(i)).segment(piece.start_frame, per_frame.size()) =
          per_frame;
    }
    if (!std::isfinite(ms.log_likelihood)) ms.log_likelihood = -1e300;  // impossible under the model: worst score
    ms.per_frame = ms.log_likelihood / out.frames;
    ms.normalized = Normalize(m.norm, ms.log_likelihood, out.frames);
  }
  out.score = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < members.size(); ++i)
    if (members[i].active && out.members[i].normalized < out.score) {
      out.score = out.members[i].normalized;
      out.worst_member = static_cast<int>(i);
    }
  if (out.worst_member < 0) return FailedPrecondition("ensemble has no active member");
  return out;
}

}  // namespace natmo
