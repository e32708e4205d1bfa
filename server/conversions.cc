#include "server/conversions.h"

#include <fmt/format.h>

#include <cmath>

#include "core/common/utf8.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "core/motion/resample.h"

namespace natmo::server {

namespace {
// `where()` names the quaternion in an error; it is called only then, so a good frame
// builds no strings (they were most of the streaming path's allocations).
template <class Where>
Result<Eigen::Quaterniond> QuatFromProto(const v1::Quaternion& q, const Where& where) {
  Eigen::Quaterniond r(q.w(), q.x(), q.y(), q.z());
  if (!r.coeffs().allFinite()) return InvalidArgument(where() + ": quaternion is not finite");
  const double n = r.norm();
  if (std::abs(n - 1.0) > 1e-3)
    return InvalidArgument(where() + ": quaternion norm is " + std::to_string(n) + ", not 1");
  return r.normalized();
}

std::string MemberKind(const Member& m) {
  return m.group_id >= 0 ? std::string(GroupKindName(FeatureGroups()[m.group_id].kind)) : "all";
}
}  // namespace

Result<CanonicalFrame> FrameFromProto(const v1::Frame& f, const Ensemble& ensemble, std::string_view what,
                                      int64_t index) {
  const auto where = [&] { return std::string(what) + " " + std::to_string(index); };
  if (f.joints_size() != kNumCanonicalJoints)
    return InvalidArgument(where() + ": " + std::to_string(f.joints_size()) +
                           " joint rotations; the 18 canonical joints are needed");
  CanonicalFrame cf;
  const Eigen::Vector3d p(f.root_position().x(), f.root_position().y(), f.root_position().z());
  if (!p.allFinite()) return InvalidArgument(where() + ": root position is not finite");
  cf.root_position = p;
  if (f.has_root_rotation()) {
    NATMO_ASSIGN_OR_RETURN(cf.root_rotation, QuatFromProto(f.root_rotation(), [&] { return where() + ", root rotation"; }));
  }
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    NATMO_ASSIGN_OR_RETURN(Eigen::Quaterniond q, QuatFromProto(f.joints(c), [&] {
                             return where() + ", joint " + std::string(CanonicalJointName(c));
                           }));
    cf.local[c] = ensemble.canonical_body() ? q : ensemble.profile().reference[c].conjugate() * q;
  }
  return cf;
}

Status CheckFramesProfile(std::string_view profile, const Ensemble& ensemble) {
  if (profile.empty()) return Status::Ok();
  if (ensemble.canonical_body()) {
    if (profile == "canonical") return Status::Ok();
    return FailedPrecondition("frames follow profile '" + std::string(profile) + "' but model '" + ensemble.info().name +
                              "' reads canonical-body rotations (profile 'canonical' or empty): retarget the frames "
                              "first, or send the motion file");
  }
  if (profile != ensemble.profile().name)
    return FailedPrecondition("frames follow profile '" + std::string(profile) + "' but model '" + ensemble.info().name +
                              "' was trained on '" + ensemble.profile().name + "'");
  return Status::Ok();
}

Result<double> RateOrDefault(double rate, double unset, std::string_view field) {
  if (rate == 0) return unset;
  if (!(rate > 0) || !(rate <= 10000))
    return InvalidArgument(fmt::format("{} must be 0 (unset) or above 0 and at most 10000 Hz, got {:g}", field, rate));
  return rate;
}

Status CheckFrameLimit(std::string_view what, int64_t frames, double rate, const Limits& limits) {
  if (frames > limits.max_frames)
    return ResourceExhausted(fmt::format("{}{} frames exceed the server's limit of {}", what, frames, limits.max_frames));
  const double at_feature_rate = ResampledFrameCount(static_cast<double>(frames), rate, kFeatureRate);
  if (at_feature_rate > static_cast<double>(limits.max_frames))
    return ResourceExhausted(fmt::format("{}{} frames at {:g} Hz are {:.0f} frames at {:g} Hz, which exceed the "
                                         "server's limit of {}",
                                         what, frames, rate, at_feature_rate, kFeatureRate, limits.max_frames));
  return Status::Ok();
}

Result<RiggedClip> ClipFrames(const v1::Clip& clip, const Ensemble& ensemble, const Limits& limits) {
  if (clip.has_file()) {
    const auto& file = clip.file();
    const std::string name = file.name().empty() ? "<request>" : file.name();
    ReadOptions ro;
    NATMO_ASSIGN_OR_RETURN(ro.amc_frame_rate, RateOrDefault(file.amc_frame_rate(), 120.0, name + ": amc_frame_rate"));
    ro.asf_text = file.asf_data().empty() ? file.asf_text() : file.asf_data();
    ro.animation = file.animation();
    // The longest clip the frame limit allows (at 30 Hz): keyframed readers check it before sampling.
    ro.max_seconds = static_cast<double>(limits.max_frames) / kFeatureRate;
    if (file.sample_rate() != 0) {
      NATMO_ASSIGN_OR_RETURN(ro.sample_rate, RateOrDefault(file.sample_rate(), 0.0, name + ": sample_rate"));
    }
    NATMO_ASSIGN_OR_RETURN(Motion m, ParseMotionBytes(file.format(), file.data().empty() ? file.text() : file.data(), ro,
                                                      name));
    NATMO_RETURN_IF_ERROR(CheckFrameLimit(name + ": ", m.num_frames, m.frame_rate, limits));
    auto rigged = PrepareMotion(ensemble, m);
    if (!rigged.ok()) return rigged.status().WithContext(name);
    return rigged;
  }
  if (clip.has_frames()) {
    const auto& sm = clip.frames();
    NATMO_RETURN_IF_ERROR(CheckFramesProfile(sm.profile(), ensemble));
    if (sm.frame_rate() == 0) return InvalidArgument("frames need a frame_rate");
    NATMO_RETURN_IF_ERROR(RateOrDefault(sm.frame_rate(), 0, "frame_rate").status());
    NATMO_RETURN_IF_ERROR(CheckFrameLimit("", sm.frames_size(), sm.frame_rate(), limits));
    std::vector<CanonicalFrame> in;
    in.reserve(sm.frames_size());
    for (int i = 0; i < sm.frames_size(); ++i) {
      NATMO_ASSIGN_OR_RETURN(CanonicalFrame f, FrameFromProto(sm.frames(i), ensemble, "frame", i));
      in.push_back(f);
    }
    RiggedClip out;
    NATMO_ASSIGN_OR_RETURN(out.frames, ResampleCanonicalFrames(in, sm.frame_rate()));
    out.source_pop = SourceRatePopFor(ensemble, in, sm.frame_rate());
    return out;
  }
  return InvalidArgument("the clip has neither a motion file nor frames");
}

Result<v1::ScoreSequenceResponse> ScoreMotionResponse(const Ensemble& ensemble, const Motion& motion,
                                                      const v1::ScoreOptions& options) {
  NATMO_ASSIGN_OR_RETURN(ClipScore s, ScoreMotion(ensemble, motion));
  v1::ScoreSequenceResponse r;
  FillResponse(ensemble, s, options, &r);
  return r;
}

void FillResponse(const Ensemble& e, const ClipScore& s, const v1::ScoreOptions& options,
                  v1::ScoreSequenceResponse* out) {
  out->set_model_name(e.info().name);
  out->set_model_version(e.info().version);
  out->set_score(s.score);
  out->set_sequence_score(s.sequence.score);
  out->set_window_z(s.window_z);
  out->set_tempo(s.tempo);
  out->set_tempo_z(s.tempo_z);
  out->set_coordination(s.coordination);
  out->set_coordination_z(s.coordination_z);
  if (s.coordination_joint >= 0) out->set_coordination_joint(std::string(CanonicalJointName(s.coordination_joint)));
  out->set_coordination_frame(s.coordination_frame);
  out->set_smoothness(s.smoothness);
  out->set_smoothness_z(s.smoothness_z);
  out->set_dip_z(s.dip_z);
  if (s.dip_member >= 0) out->set_dip_member(e.members()[s.dip_member].name);
  out->set_dip_frame(s.dip_frame);
  out->set_burst(s.burst);
  out->set_burst_z(s.burst_z);
  out->set_splice_z(s.splice_z);
  out->set_burst_frame(s.burst_frame);
  if (s.burst_joint >= 0) out->set_burst_joint(std::string(CanonicalJointName(s.burst_joint)));
  out->set_pop(s.pop);
  out->set_pop_z(s.pop_z);
  out->set_pop_frame(s.pop_frame);
  out->set_pop_frames(s.pop_frames);
  if (s.pop_joint >= 0) out->set_pop_joint(std::string(CanonicalJointName(s.pop_joint)));
  out->set_dynamics_z(s.dynamics_z);
  if (s.dynamics_member >= 0) out->set_dynamics_member(e.members()[s.dynamics_member].name);
  out->set_dynamics_frame(s.dynamics_frame);
  out->set_decided_by(s.decided_by);
  out->set_place(s.place);
  out->set_place_frame(s.place_frame);
  out->set_threshold(e.info().threshold);
  out->set_natural(s.natural(e));
  out->set_worst_member(s.sequence.worst_member >= 0 ? e.members()[s.sequence.worst_member].name : "");
  for (size_t i = 0; i < e.members().size(); ++i) {
    const Member& m = e.members()[i];
    auto* ms = out->add_members();
    ms->set_name(m.name);
    ms->set_kind(MemberKind(m));
    const bool scored = m.active && s.member_scored(i);
    ms->set_active(scored);
    if (scored) {
      ms->set_score(s.sequence.members[i].normalized);
      ms->set_log_likelihood_per_frame(s.sequence.members[i].per_frame);
      ms->set_flagged(s.sequence.members[i].normalized < e.info().threshold);
    }
  }
  for (int f : s.flagged) out->add_flagged(e.members()[f].name);
  out->set_frames_scored(s.sequence.frames);
  for (int sp : s.splits) out->add_splits(sp);
  for (const auto& w : s.warnings) out->add_warnings(AsUtf8(w));  // warnings quote file text
  out->set_window_score(s.window_score);
  out->set_frame_threshold(s.frame_threshold);
  out->set_window_frames(e.members().empty() ? 0 : e.members()[0].norm.window_frames);
  if (options.omit_frames()) return;
  for (int t = 0; t < s.sequence.frames; ++t) {
    auto* fs = out->add_frames();
    fs->set_frame(t);
    fs->set_score(s.frame_score[t]);
    if (s.frame_worst[t] >= 0) fs->set_worst_member(e.members()[s.frame_worst[t]].name);
    fs->set_running_score(s.running_score[t]);
    if (options.member_frames())
      for (Eigen::Index i = 0; i < s.windowed.cols(); ++i) fs->add_member_scores(s.windowed(t, i));
  }
}

void FillFrameScore(const Ensemble& e, const StreamScorer::FrameResult& r, bool member_frames, v1::FrameScore* out) {
  out->set_frame(r.frame);
  out->set_score(r.score);
  if (r.worst_member >= 0) out->set_worst_member(e.members()[r.worst_member].name);
  out->set_running_score(r.running_score);
  if (member_frames)
    for (double v : r.member_scores) out->add_member_scores(v);
}

}  // namespace natmo::server
