#include "core/ensemble/clip_scoring.h"

#include <algorithm>
#include <atomic>
#include <limits>

#include "core/common/scratch.h"
#include "core/features/groups.h"
#include "core/motion/resample.h"

namespace natmo {

int LargestWindow(const Ensemble& ensemble) {
  int w = 1;
  for (const Member& m : ensemble.members()) w = std::max(w, m.norm.window_frames);
  return w;
}

int PieceStart(const std::vector<int>& splits, int t) {
  const auto after = std::upper_bound(splits.begin(), splits.end(), t);
  return after == splits.begin() ? 0 : *(after - 1);
}

namespace {
// Trailing-window normalized scores (window ending at each frame), shared by offline and streaming.
double TrailingWindowScore(const Member& m, const Eigen::VectorXd& prefix, Eigen::Index t) {
  const Eigen::Index w = std::max(1, m.norm.window_frames);
  const Eigen::Index a = std::max<Eigen::Index>(0, t + 1 - w);
  const double mean = (prefix[t + 1] - prefix[a]) / static_cast<double>(t + 1 - a);
  return (mean - m.norm.window_mean) / m.norm.window_stddev;
}
}  // namespace

void ClipStatisticsAccumulator::Add(const FeatureSequence& seq) {
  ForEachRow(seq, [this](const FeatureRow& row) { Add(row); });
}

ClipStatistics ClipStatisticsAccumulator::Get() const {
  ClipStatistics s;
  s.tempo = tempo_.Statistic();
  s.smoothness = tempo_.Smoothness();
  s.coordination = coordination_.Statistic(&s.coordination_joint, &s.coordination_frame);
  s.burst = burst_.Get();
  s.pop = pop_.Get();
  return s;
}

ClipScore Summarize(const Ensemble& ensemble, SequenceScore sequence, std::vector<int> splits,
                    const ClipStatistics& stats) {
  ClipScore out;
  const auto& members = ensemble.members();
  const Eigen::Index t_len = sequence.frame_log_likelihood.rows();
  const Eigen::Index nm = static_cast<Eigen::Index>(members.size());
  out.windowed.resize(t_len, nm);
  out.frame_score.assign(t_len, std::numeric_limits<double>::infinity());
  out.frame_worst.assign(t_len, -1);
  out.running_score.assign(t_len, std::numeric_limits<double>::infinity());
  Eigen::VectorXd prefix(t_len + 1);
  WindowMinima minima(LargestWindow(ensemble), members.size());
  std::vector<char> counts(t_len), gain_counts(t_len);
  for (Eigen::Index t = 0; t < t_len; ++t) {
    const int piece_start = PieceStart(splits, static_cast<int>(t));
    counts[t] = minima.Counts(static_cast<int>(t), piece_start);
    gain_counts[t] = WindowMinima::GainCounts(static_cast<int>(t), piece_start);
  }
  for (Eigen::Index i = 0; i < nm; ++i) {
    const Member& m = members[i];
    if (!m.active || !m.model) {
      out.windowed.col(i).setConstant(std::numeric_limits<double>::infinity());
      continue;
    }
    prefix[0] = 0;
    for (Eigen::Index t = 0; t < t_len; ++t) prefix[t + 1] = prefix[t] + sequence.frame_log_likelihood(t, i);
    for (Eigen::Index t = 0; t < t_len; ++t) {
      const double w = TrailingWindowScore(m, prefix, t);
      out.windowed(t, i) = w;
      minima.AddMember(static_cast<size_t>(i), static_cast<int>(t), counts[t], w);
      if (w < out.frame_score[t]) {
        out.frame_score[t] = w;
        out.frame_worst[t] = static_cast<int>(i);
      }
      out.running_score[t] = std::min(out.running_score[t], Normalize(m.norm, prefix[t + 1], static_cast<int>(t + 1)));
    }
  }
  for (int t = 0; t < static_cast<int>(t_len); ++t) minima.AddFrame(t, counts[t], out.frame_score[t]);
  // Every member's lowest gain (the trainer calibrates the test from them), not only the tested ones'.
  if (sequence.frame_gain.rows() == t_len) {
    for (Eigen::Index i = 0; i < nm; ++i) {
      if (!members[i].active || !members[i].model || !members[i].model->has_dynamics_gain()) continue;
      for (Eigen::Index t = 0; t < t_len; ++t)
        minima.AddGain(static_cast<size_t>(i), static_cast<int>(t), gain_counts[t], sequence.frame_gain(t, i));
    }
  }
  ClipScore totals = SummarizeTotals(ensemble, std::move(sequence), std::move(splits), stats, minima);
  totals.windowed = std::move(out.windowed);
  totals.frame_score = std::move(out.frame_score);
  totals.frame_worst = std::move(out.frame_worst);
  totals.running_score = std::move(out.running_score);
  return totals;
}

namespace {
// A member a user can act on: it reads one joint, the root or a limb, not the whole body
// (nor is it the single full-feature model, group -1).
bool ReadsAPlace(const Member& m) {
  return m.group_id >= 0 && FeatureGroups()[m.group_id].kind != GroupKind::kFullBody;
}

// The lowest of the members' z-scores (`z[i]`; +inf for a member off) and the member it
// names: the lowest of those that read a joint or a limb (a full-body member reads every
// joint), unless only full-body members scored; -1 when none did. The dip and dynamics tests.
struct LowestMember {
  double z = std::numeric_limits<double>::infinity();
  int member = -1;
};
LowestMember LowestMemberZ(const std::vector<Member>& members, const std::vector<double>& z) {
  LowestMember out;
  double place_z = std::numeric_limits<double>::infinity();
  int any_member = -1;
  for (size_t i = 0; i < members.size() && i < z.size(); ++i) {
    if (z[i] < out.z) out.z = z[i], any_member = static_cast<int>(i);
    if (z[i] < place_z && ReadsAPlace(members[i])) place_z = z[i], out.member = static_cast<int>(i);
  }
  if (out.member < 0) out.member = any_member;
  return out;
}

// ClipScore::decided_by, place and place_frame (the statistics' z-scores already set).
void NamePlace(const Ensemble& ensemble, const SequenceScore& sequence, const WindowMinima& windows, const Burst& burst,
               ClipScore* out) {
  const auto& members = ensemble.members();
  const auto scored = [&](size_t i) { return members[i].active && std::isfinite(sequence.members[i].normalized); };
  // The scored member of the lowest `value`, members that read a place first.
  const auto lowest = [&](auto value) {
    int best = -1, best_place = -1;
    for (size_t i = 0; i < members.size(); ++i) {
      if (!scored(i)) continue;
      const double v = value(i);
      if (best < 0 || v < value(static_cast<size_t>(best))) best = static_cast<int>(i);
      if (ReadsAPlace(members[i]) && (best_place < 0 || v < value(static_cast<size_t>(best_place))))
        best_place = static_cast<int>(i);
    }
    return best_place >= 0 ? best_place : best;
  };
  const auto member_window = [&](size_t i) {
    return i < windows.members() ? windows.member(i).Get() : std::numeric_limits<double>::infinity();
  };
  const auto member_of_joint = [&](int joint) {
    for (size_t i = 0; i < members.size(); ++i)
      if (scored(i) && members[i].group_id == joint) return static_cast<int>(i);
    return -1;
  };
  const std::pair<const char*, double> tests[] = {
      {"sequence", sequence.score}, {"window", out->window_z},        {"tempo", out->tempo_z},
      {"coordination", out->coordination_z}, {"smoothness", out->smoothness_z}, {"dip", out->dip_z},
      {"splice", out->splice_z}, {"pop", out->pop_z}, {"dynamics", out->dynamics_z}};
  const auto* decider = &tests[0];
  for (const auto& t : tests)
    if (t.second < decider->second) decider = &t;
  out->decided_by = decider->first;
  const std::string d = decider->first;
  int member = -1, joint = -1, frame = -1;
  if (d == "dip") {
    member = out->dip_member, frame = out->dip_frame;
  } else if (d == "dynamics") {
    member = out->dynamics_member, frame = out->dynamics_frame;
  } else if (d == "splice") {
    joint = out->burst_joint, frame = out->burst_frame;
  } else if (d == "pop") {
    joint = out->pop_joint, frame = out->pop_frame;
  } else if (d == "coordination") {
    joint = out->coordination_joint, frame = out->coordination_frame;
  } else if (d == "window") {
    member = lowest(member_window);
  } else if ((d == "smoothness" && out->smoothness > ensemble.info().calibration.smoothness_mean) ||
             (d == "tempo" && out->tempo > ensemble.info().calibration.tempo_mean)) {
    joint = burst.jitter_joint;  // too rough or too fast: jitter, and its worst joint
  } else {  // sequence, slowed or too smooth motion: the member the clip is least like
    member = lowest([&](size_t i) { return sequence.members[i].normalized; });
  }
  if (member >= 0 && frame < 0 && (d == "window" || d == "sequence") && static_cast<size_t>(member) < windows.members())
    frame = windows.member(static_cast<size_t>(member)).frame();
  if (joint >= 0 && member < 0) member = member_of_joint(joint);
  // A full-body member names nothing. The joint out of coordination, if its worst window
  // overlaps the verdict's and is worse than the calibration clips' usual worst, does: a
  // knee that no longer extends is a pose, not an acceleration. Else the joint most over
  // its own acceleration level in the window that ends there may (a window ending at
  // `frame` reads the frames before it). Within a window's length instead of overlapping,
  // glitches were named worse (SLDS single on testset2: 0.86 -> 0.83).
  if (member >= 0 && !ReadsAPlace(members[member]) && frame >= 0) {
    const int first = frame - LargestWindow(ensemble) - 1, last = frame + 1;
    const int coordination_window = ensemble.info().calibration.coordination.window_frames;
    const bool out_of_coordination_here = out->coordination_joint >= 0 && out->coordination_z < 0 &&
                                          out->coordination_frame <= last &&
                                          out->coordination_frame + coordination_window >= first;
    const int near = burst.JointNear(first, last);
    if (out_of_coordination_here) joint = out->coordination_joint, member = -1;
    else if (near >= 0) joint = near, member = -1;
  }
  out->place = member >= 0 ? members[member].name : joint >= 0 ? std::string(CanonicalJointName(joint)) : "";
  out->place_frame = (d == "tempo" || d == "smoothness") ? -1 : frame;
}
}  // namespace

ClipScore SummarizeTotals(const Ensemble& ensemble, SequenceScore sequence, std::vector<int> splits,
                          const ClipStatistics& stats, const WindowMinima& windows) {
  ClipScore out;
  const auto& members = ensemble.members();
  out.window_score = std::isfinite(windows.window_score()) ? windows.window_score() : 0.0;  // 0: no frames
  // Each member's dip: its worst window below the clip's level, both on its window scale.
  out.member_dip.assign(members.size(), std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < members.size() && i < windows.members(); ++i) {
    const MemberScore& ms = sequence.members[i];
    const double worst = windows.member(i).Get();
    if (!members[i].active || !std::isfinite(ms.normalized) || !std::isfinite(worst)) continue;
    const double level = (ms.per_frame - members[i].norm.window_mean) / members[i].norm.window_stddev;
    out.member_dip[i] = worst - level;
  }
  out.member_gain.assign(members.size(), std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < members.size() && i < windows.members(); ++i)
    if (members[i].active && std::isfinite(sequence.members[i].normalized)) out.member_gain[i] = windows.lowest_gain(i);
  for (size_t i = 0; i < members.size(); ++i)
    if (members[i].active && sequence.members[i].normalized < ensemble.info().threshold)
      out.flagged.push_back(static_cast<int>(i));
  std::sort(out.flagged.begin(), out.flagged.end(),
            [&](int a, int b) { return sequence.members[a].normalized < sequence.members[b].normalized; });
  out.tempo = stats.tempo;
  out.coordination = stats.coordination;
  out.coordination_joint = stats.coordination_joint;
  out.coordination_frame = stats.coordination_frame;
  out.smoothness = stats.smoothness;
  out.burst = stats.burst.statistic;
  out.score = sequence.score;
  const Calibration& cal = ensemble.info().calibration;
  out.frame_threshold = ensemble.info().threshold;
  if (cal.enabled) {
    out.window_z = (out.window_score - cal.window_mean) / cal.window_stddev;
    out.frame_threshold = cal.window_mean + ensemble.info().threshold * cal.window_stddev;
    // With this natmo's calibration (the splice test's), "too rough" needs jitter a person
    // can see (BurstAccumulator::kVisibleJitterDeg), and "too fast" jitter that is visible
    // or local (Burst::JitterIsLocal): sub-degree jitter over the whole body raises log
    // omega as fast motion does, but no one sees it. Files before it judge both sides.
    const bool rough_counts = !cal.burst || stats.burst.jitter_deg >= BurstAccumulator::kVisibleJitterDeg;
    if (!cal.tempo.empty()) {
      const double d = stats.tempo - cal.tempo_mean;
      const bool fast_counts = rough_counts || stats.burst.JitterIsLocal();
      out.tempo_z = (d > 0 && !fast_counts ? 0.0 : -std::abs(d)) / cal.tempo_stddev;
    }
    if (!cal.coordination.empty())
      out.coordination_z = -(stats.coordination - cal.coordination_mean) / cal.coordination_stddev;
    if (cal.smoothness) {
      const double d = stats.smoothness - cal.smoothness_mean;
      out.smoothness_z = (d > 0 && !rough_counts ? 0.0 : -std::abs(d)) / cal.smoothness_stddev;
    }
    if (cal.dip()) {
      // The verdict takes the lowest z of all members, the place the lowest of those that read one.
      std::vector<double> z(std::min(members.size(), cal.dip_mean.size()));
      for (size_t i = 0; i < z.size(); ++i) z[i] = (out.member_dip[i] - cal.dip_mean[i]) / cal.dip_stddev[i];
      const LowestMember lowest = LowestMemberZ(members, z);
      out.dip_member = lowest.member;
      if (out.dip_member >= 0) {
        out.dip_z = (lowest.z - cal.dip_clip_mean) / cal.dip_clip_stddev;
        out.dip_frame = windows.member(static_cast<size_t>(out.dip_member)).frame();
      } else {
        out.dip_z = 0.0;  // every member off
      }
      if (cal.burst) {
        out.burst_z = -(stats.burst.statistic - cal.burst_mean) / cal.burst_stddev;
        out.splice_z = (out.burst_z + out.dip_z) / std::sqrt(2.0);
        out.burst_frame = stats.burst.frame;
        out.burst_joint = stats.burst.joint;
      }
    }
    if (!cal.pop.empty()) {
      // The joint most over its own calibration level; a clip whose every pop is under
      // what a person sees is no worse than the calibration clips.
      int joint = -1;
      const double statistic = cal.pop.JointStatistic(stats.pop, &joint);
      out.pop_z = -(statistic - cal.pop.clip_mean) / cal.pop.clip_stddev;
      const int largest = stats.pop.Largest();
      if (largest < 0 || stats.pop.joints[largest].excess_deg < PopModel::kVisiblePopDeg) out.pop_z = std::max(out.pop_z, 0.0);
      if (joint >= 0) {
        out.pop = stats.pop.joints[joint].excess_deg;
        out.pop_joint = joint;
        out.pop_frame = stats.pop.joints[joint].frame;
        out.pop_frames = stats.pop.joints[joint].frames;
      }
    }
    if (cal.dynamics()) {
      // As the dip test, over the tested members (a member off, or with no frame counted,
      // has an infinite lowest gain).
      std::vector<double> z(members.size(), std::numeric_limits<double>::infinity());
      for (size_t j = 0; j < cal.dynamics_members.size(); ++j) {
        const auto i = static_cast<size_t>(cal.dynamics_members[j]);
        if (i < z.size()) z[i] = (out.member_gain[i] - cal.dynamics_mean[j]) / cal.dynamics_stddev[j];
      }
      const LowestMember lowest = LowestMemberZ(members, z);
      out.dynamics_member = lowest.member;
      if (out.dynamics_member >= 0) {
        out.dynamics_z = (lowest.z - cal.dynamics_clip_mean) / cal.dynamics_clip_stddev;
        out.dynamics_frame = windows.gain_frame(static_cast<size_t>(out.dynamics_member));
      }
    }
    out.score = std::min({out.score, out.window_z, out.tempo_z, out.coordination_z, out.smoothness_z, out.dip_z,
                          out.splice_z, out.pop_z, out.dynamics_z});
    const auto flag = [&](int i) {
      if (std::find(out.flagged.begin(), out.flagged.end(), i) == out.flagged.end()) out.flagged.push_back(i);
    };
    // A member that dips, or whose frame its past does not predict, is localized like one
    // whose sequence score is low.
    if (out.dip_member >= 0 && out.dip_z < ensemble.info().threshold) flag(out.dip_member);
    if (out.dynamics_member >= 0 && out.dynamics_z < ensemble.info().threshold) flag(out.dynamics_member);
    // A joint out of coordination, or the joint that bursts most in a splice, is localized
    // like a member: its joint group is flagged.
    const auto flag_joint = [&](int joint) {
      for (int i = 0; i < static_cast<int>(members.size()); ++i)
        if (members[i].active && members[i].group_id == joint) flag(i);  // groups 0..17: the joints
    };
    if (out.coordination_z < ensemble.info().threshold && out.coordination_joint >= 0) flag_joint(out.coordination_joint);
    if (out.splice_z < ensemble.info().threshold && out.burst_joint >= 0) flag_joint(out.burst_joint);
    if (out.pop_z < ensemble.info().threshold && out.pop_joint >= 0) flag_joint(out.pop_joint);
    NamePlace(ensemble, sequence, windows, stats.burst, &out);
  }
  out.sequence = std::move(sequence);
  out.splits = std::move(splits);
  return out;
}

Result<ClipScore> ScoreCanonicalFrames(const Ensemble& ensemble, const std::vector<CanonicalFrame>& frames,
                                       const CancelFn& cancel, const Pop& source_pop) {
  if (frames.empty()) return InvalidArgument("the clip has no frames");
  NATMO_ASSIGN_OR_RETURN(FeatureSequence fs, ExtractFeaturesFromFrames(frames, kFeatureRate));
  return ScoreCanonicalFramesFromFeatures(ensemble, fs, cancel, source_pop);
}

Result<ClipScore> ScoreCanonicalFramesFromFeatures(const Ensemble& ensemble, const FeatureSequence& fs,
                                                   const CancelFn& cancel, const Pop& source_pop) {
  NATMO_ASSIGN_OR_RETURN(SequenceScore s, ScoreFeatures(ensemble, fs, cancel));
  if (cancel && cancel()) return Cancelled("scoring cancelled");
  ClipStatisticsAccumulator stats(ensemble);
  stats.Add(fs);
  ClipStatistics st = stats.Get();
  st.pop.KeepLarger(source_pop);
  return Summarize(ensemble, std::move(s), fs.splits, st);
}

bool ReadsSourceRatePops(const Ensemble& ensemble, double rate) {
  return ensemble.info().calibration.pop.source_rate && SourceRatePopAccumulator::Applies(rate);
}

Pop SourceRatePopFor(const Ensemble& ensemble, const std::vector<CanonicalFrame>& frames, double rate) {
  return ReadsSourceRatePops(ensemble, rate) ? SourceRatePop(frames, rate) : Pop();
}

namespace {
Result<Retargeter> BindLegacy(std::string_view model_name, const SkeletonProfile& model_profile, const Motion& motion) {
  auto match = MatchProfile(model_profile, motion.skeleton);
  if (!match.ok())
    return FailedPrecondition("wrong skeleton for model '" + std::string(model_name) +
                              "' (feature layout 1, bound to profile '" + model_profile.name +
                              "'): " + match.status().message());
  return Retargeter::Legacy(*match);
}
}  // namespace

Result<Retargeter> BindRigForModel(std::string_view model_name, int feature_layout, const std::string& model_profile,
                                   const Motion& motion, const SkeletonProfile* profile) {
  if (feature_layout == kFeatureLayoutProfile) {
    NATMO_ASSIGN_OR_RETURN(SkeletonProfile p, FindProfile(model_profile));
    return BindLegacy(model_name, p, motion);
  }
  RetargetOptions o;
  o.profile = profile;
  auto rig = Retargeter::Create(motion.skeleton, o, &motion);
  if (!rig.ok())
    return FailedPrecondition("wrong skeleton for model '" + std::string(model_name) +
                              "': it does not map onto the canonical body: " + rig.status().message());
  return rig;
}

Result<Retargeter> BindRig(const Ensemble& ensemble, const Motion& motion, const SkeletonProfile* profile) {
  // A layout-1 file binds with the profile it carries, not the built-in of that name.
  if (!ensemble.canonical_body()) return BindLegacy(ensemble.info().name, ensemble.profile(), motion);
  return BindRigForModel(ensemble.info().name, ensemble.info().feature_layout, ensemble.profile().name, motion, profile);
}

Result<RiggedClip> PrepareMotion(const Ensemble& ensemble, const Motion& motion, const SkeletonProfile* profile) {
  NATMO_ASSIGN_OR_RETURN(Retargeter rig, BindRig(ensemble, motion, profile));
  RiggedClip out;
  out.present = rig.present();
  out.warnings = motion.warnings;
  NATMO_ASSIGN_OR_RETURN(out.frames,
                         CanonicalFramesAtFeatureRate(motion, rig, &out.warnings,
                                                      ReadsSourceRatePops(ensemble, motion.frame_rate) ? &out.source_pop : nullptr));
  if (rig.rest_source() == RestSource::kEstimated) out.warnings.push_back("rest pose " + rig.rest_detail());
  return out;
}

std::unique_ptr<Ensemble> ForAbsentJoints(const Ensemble& ensemble, const std::array<bool, kNumCanonicalJoints>& present,
                                          std::vector<std::string>* warnings) {
  if (std::all_of(present.begin(), present.end(), [](bool b) { return b; })) return nullptr;
  std::string absent, off;
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (!present[c]) absent += (absent.empty() ? "" : ", ") + std::string(CanonicalJointName(c));
  std::vector<Member> members = ensemble.members();
  for (Member& m : members) {
    const bool reads_absent = m.group_id < 0 ? true : !GroupIsActive(FeatureGroups()[m.group_id], present);
    if (!m.active || !reads_absent) continue;
    m.active = false;
    off += (off.empty() ? "" : ", ") + m.name;
  }
  EnsembleInfo info = ensemble.info();
  info.calibration.tempo = TempoModel();
  info.calibration.coordination = CoordinationModel();
  info.calibration.smoothness = false;
  info.calibration.burst = false;
  if (warnings)
    warnings->push_back("the rig has no " + absent + ": members off (" + (off.empty() ? "none" : off) +
                        "), and the tempo, smoothness, coordination and burst statistics, which read every joint");
  return std::make_unique<Ensemble>(std::move(info), ensemble.profile(), std::move(members));
}

Result<ClipScore> ScoreRiggedClip(const Ensemble& ensemble, const RiggedClip& clip, const CancelFn& cancel) {
  std::vector<std::string> warnings = clip.warnings;
  const std::unique_ptr<Ensemble> masked = ForAbsentJoints(ensemble, clip.present, &warnings);
  if (masked && masked->active_by_cost().empty())
    return FailedPrecondition("model '" + ensemble.info().name + "' has no member that reads only joints this rig has (" +
                              warnings.back() + ")");
  NATMO_ASSIGN_OR_RETURN(ClipScore out,
                         ScoreCanonicalFrames(masked ? *masked : ensemble, clip.frames, cancel, clip.source_pop));
  out.warnings = std::move(warnings);
  return out;
}

Result<ClipScore> ScoreMotion(const Ensemble& ensemble, const Motion& motion, const CancelFn& cancel,
                              const SkeletonProfile* profile) {
  NATMO_ASSIGN_OR_RETURN(RiggedClip clip, PrepareMotion(ensemble, motion, profile));
  return ScoreRiggedClip(ensemble, clip, cancel);
}

// ---------------------------------------------------------------------------------
namespace {
constexpr const char* kWaitingInBatch = "the stream's last frames wait in a StreamBatch that has not run";
}  // namespace

StreamScorer::StreamScorer(std::shared_ptr<const Ensemble> ensemble, double input_rate, bool member_scores)
    : ensemble_(std::move(ensemble)),
      input_rate_(input_rate),
      step_(input_rate / kFeatureRate),
      keep_member_scores_(member_scores),
      stats_(*ensemble_) {
  const auto& members = ensemble_->members();
  states_.resize(members.size());
  cumulative_.assign(members.size(), 0.0);
  selected_.resize(members.size());
  projected_.resize(members.size());
  for (size_t i = 0; i < members.size(); ++i) {
    if (!members[i].active || !members[i].model) continue;
    states_[i] = members[i].model->NewStream();
    selected_[i].resize(static_cast<Eigen::Index>(members[i].columns.size()));
    projected_[i].resize(members[i].model->dims());
  }
  ll_rows_ = LargestWindow(*ensemble_);
  windows_ = WindowMinima(ll_rows_, members.size());
  recent_ll_.assign(static_cast<size_t>(ll_rows_) * members.size(), 0.0);
  if (ReadsSourceRatePops(*ensemble_, input_rate)) source_pop_.emplace(input_rate);
}


Status StreamScorer::Push(const CanonicalFrame& f, std::vector<FrameResult>* ready, StreamBatch* batch) {
  if (finished_) return FailedPrecondition("stream already finished");
  if (batch && batch->ensemble() != ensemble_.get())
    return InvalidArgument("a stream's frames can only join a batch of its own model");
  if (!batch && prepared_ != scored_) return FailedPrecondition(kWaitingInBatch);
  if (source_pop_) source_pop_->Add(f);
  // Resample: output frame k sits at input index k * step_; emit every one in (n-1, n].
  const long long n = in_count_++;
  while (next_out_ <= static_cast<double>(n) + 1e-9) {
    const double frac = static_cast<double>(n) - next_out_;  // distance back from frame n
    const CanonicalFrame out = (n == 0 || frac < 1e-9) ? f : InterpolateCanonicalFrame(last_in_, f, 1.0 - frac);
    NATMO_RETURN_IF_ERROR(Resampled(out, ready, batch));
    next_out_ += step_;
  }
  last_in_ = f;
  return Status::Ok();
}

Status StreamScorer::Resampled(const CanonicalFrame& f, std::vector<FrameResult>* ready, StreamBatch* batch) {
  window_.push_back(f);
  if (window_.size() == 2) return ScoreFrame(nullptr, window_[0], &window_[1], ready, batch);
  if (window_.size() == 3) {
    NATMO_RETURN_IF_ERROR(ScoreFrame(&window_[0], window_[1], &window_[2], ready, batch));
    window_.erase(window_.begin());
  }
  return Status::Ok();
}

Status StreamScorer::Finish(std::vector<FrameResult>* ready) {
  if (prepared_ != scored_) return FailedPrecondition(kWaitingInBatch);
  if (finished_) return Status::Ok();
  finished_ = true;
  if (window_.size() == 1) return ScoreFrame(nullptr, window_[0], nullptr, ready, nullptr);
  if (window_.size() == 2) return ScoreFrame(&window_[0], window_[1], nullptr, ready, nullptr);
  return Status::Ok();
}

Status StreamScorer::ScoreFrame(const CanonicalFrame* prev, const CanonicalFrame& cur, const CanonicalFrame* next,
                                std::vector<FrameResult>* ready, StreamBatch* batch) {
  const int t = prepared_;
  Pending p;
  p.ready = ready;
  // A hemisphere crossing starts a new piece: every member's filter restarts, as offline.
  if (prev && CrossesHemisphere(*prev, cur)) {
    splits_.push_back(t);
    p.restart = true;
  }
  ComputeFeatureRow(prev, cur, next, kFeatureRate, &p.row);
  if (!p.row.allFinite()) return InvalidArgument("frame " + std::to_string(t) + ": features are not finite");
  stats_.Add(p.row);
  ++prepared_;
  if (batch) {
    batch->entries_.push_back({this, std::move(p)});
    return Status::Ok();
  }
  const size_t nm = ensemble_->members().size();
  member_ll_.resize(nm);
  member_gain_.resize(nm);
  for (size_t i = 0; i < nm; ++i) member_ll_[i] = StepMember(i, p, &member_gain_[i]);
  Finalize(p, member_ll_.data(), member_gain_.data());
  return Status::Ok();
}

double StreamScorer::StepMember(size_t i, const Pending& p, double* gain) {
  const Member& m = ensemble_->members()[i];
  *gain = 0.0;
  if (!states_[i]) return 0.0;
  if (p.restart) states_[i] = m.model->NewStream();
  for (size_t c = 0; c < m.columns.size(); ++c) selected_[i][static_cast<Eigen::Index>(c)] = p.row[m.columns[c]];
  const Eigen::VectorXd* x = &selected_[i];
  if (!m.pca.is_identity()) {
    m.pca.ProjectRow(selected_[i].transpose(), &projected_[i]);
    x = &projected_[i];
  }
  const double ll = m.model->Step(states_[i].get(), *x);
  *gain = m.model->LastGain(*states_[i]);
  return std::isfinite(ll) ? ll : -1e300;
}

void StreamScorer::Finalize(const Pending& p, const double* member_ll, const double* member_gain) {
  const auto& members = ensemble_->members();
  const Eigen::Index nm = static_cast<Eigen::Index>(members.size());
  const int t = scored_;
  const int piece_start = PieceStart(splits_, t);
  const bool counts = windows_.Counts(t, piece_start);
  // The trailing windows need the last ll_rows_ frames' log-likelihoods, nothing older.
  const auto slot = [&](int frame) { return recent_ll_.data() + static_cast<size_t>(frame % ll_rows_) * members.size(); };
  double* const ll_t = slot(t);
  FrameResult r;
  r.frame = t;
  r.score = std::numeric_limits<double>::infinity();
  r.running_score = std::numeric_limits<double>::infinity();
  if (keep_member_scores_) r.member_scores.assign(members.size(), std::numeric_limits<double>::infinity());
  for (Eigen::Index i = 0; i < nm; ++i) {
    const Member& m = members[i];
    ll_t[i] = member_ll[i];
    if (!states_[i]) continue;
    const double ll = member_ll[i];
    cumulative_[i] += ll;
    // Trailing window mean over the stored frame log-likelihoods.
    const int w = std::max(1, m.norm.window_frames);
    const int a = std::max(0, t + 1 - w);
    double sum = 0.0;
    for (int k = a; k <= t; ++k) sum += slot(k)[i];
    const double mean = sum / (t + 1 - a);
    const double ws = (mean - m.norm.window_mean) / m.norm.window_stddev;
    if (keep_member_scores_) r.member_scores[i] = ws;
    windows_.AddMember(static_cast<size_t>(i), t, counts, ws);
    if (ws < r.score) {
      r.score = ws;
      r.worst_member = static_cast<int>(i);
    }
    r.running_score = std::min(r.running_score, Normalize(m.norm, cumulative_[i], t + 1));
  }
  windows_.AddFrame(t, counts, r.score);
  const bool gain_counts = WindowMinima::GainCounts(t, piece_start);
  for (Eigen::Index i = 0; i < nm; ++i)
    if (states_[i] && members[i].model->has_dynamics_gain()) windows_.AddGain(static_cast<size_t>(i), t, gain_counts, member_gain[i]);
  ++scored_;
  p.ready->push_back(std::move(r));
}

void StreamBatch::Run(ForkJoinPool* pool) {
  const auto& members = ensemble_->members();
  const size_t nm = members.size();
  // entries x members, row-major. Per thread, not per batch: a daemon's batches live for
  // one message each, and a run then allocates nothing once the buffers fit.
  thread_local std::vector<double> entry_ll, entry_gain;
  thread_local std::vector<size_t> wave_end;
  entry_ll.assign(entries_.size() * nm, 0.0);
  entry_gain.assign(entries_.size() * nm, 0.0);
  // Waves, the same for every member: a wave holds each stream at most once (a stream's
  // later frame waits for the next wave, so every filter still steps its frames in order).
  // A scorer's wave_ == wave_id: it has a frame in the current wave. Ids are unique across
  // runs and threads, so a mark left by an earlier run never matches.
  static std::atomic<long long> next_wave_id{1};
  wave_end.clear();
  for (size_t e = 0; e < entries_.size();) {
    const long long wave_id = next_wave_id.fetch_add(1, std::memory_order_relaxed);
    for (; e < entries_.size() && entries_[e].scorer->wave_ != wave_id; ++e) entries_[e].scorer->wave_ = wave_id;
    wave_end.push_back(e);
  }
  // Member-major: one member's parameters stay in cache across every stream's frame, and
  // its per-frame arithmetic runs over the whole wave at once (SequenceModel::StepBatch).
  // Members are independent (each touches only its own filters and its own column of
  // entry_ll), so with a pool they run on several threads, costliest first; the results
  // are the same bits either way.
  const std::vector<size_t>& order = ensemble_->active_by_cost();
  // This thread's buffers by name: inside the task, on a worker, the names would be the
  // worker's own thread_locals.
  double* const ll = entry_ll.data();
  double* const gain = entry_gain.data();
  const std::vector<size_t>& waves = wave_end;
  const auto member_task = [this, &order, ll, gain, &waves](int k) {
    StepMember(order[static_cast<size_t>(k)], ll, gain, waves);
  };
  if (pool && entries_.size() >= kParallelEntries) {
    pool->Run(static_cast<int>(order.size()), member_task);
  } else {
    for (size_t k = 0; k < order.size(); ++k) member_task(static_cast<int>(k));
  }
  for (size_t e = 0; e < entries_.size(); ++e)
    entries_[e].scorer->Finalize(entries_[e].pending, entry_ll.data() + e * nm, entry_gain.data() + e * nm);
  entries_.clear();
}

void StreamBatch::StepMember(size_t i, double* entry_ll, double* entry_gain, const std::vector<size_t>& wave_end) {
  const Member& m = ensemble_->members()[i];
  const size_t nm = ensemble_->members().size();
  // A thread's buffers, kept across runs (an Eigen matrix reallocates at each new size,
  // and sizes change member by member).
  thread_local ScratchVector<double> selected_buffer, projected_buffer, ll_buffer;
  thread_local std::vector<size_t> wave;
  thread_local std::vector<StreamState*> states;
  size_t e0 = 0;
  for (const size_t e1 : wave_end) {
    wave.clear();
    states.clear();
    for (size_t e = e0; e < e1; ++e) {
      StreamScorer* scorer = entries_[e].scorer;
      if (!scorer->states_[i]) continue;  // an inactive member: log-likelihood 0
      if (entries_[e].pending.restart) scorer->states_[i] = m.model->NewStream();
      wave.push_back(e);
      states.push_back(scorer->states_[i].get());
    }
    e0 = e1;
    if (wave.empty()) continue;
    const auto rows = static_cast<Eigen::Index>(wave.size());
    const auto cols = static_cast<Eigen::Index>(m.columns.size());
    Eigen::Map<Eigen::MatrixXd> selected(GrowTo(&selected_buffer, wave.size() * m.columns.size()), rows, cols);
    for (size_t w = 0; w < wave.size(); ++w)
      for (size_t c = 0; c < m.columns.size(); ++c)
        selected(static_cast<Eigen::Index>(w), static_cast<Eigen::Index>(c)) = entries_[wave[w]].pending.row[m.columns[c]];
    const Eigen::Index out_cols = m.pca.is_identity() ? 0 : m.pca.output_dims();
    Eigen::Map<Eigen::MatrixXd> projected(GrowTo(&projected_buffer, static_cast<size_t>(rows * out_cols)), rows, out_cols);
    m.pca.ProjectInPlace(selected, projected);
    double* ll = GrowTo(&ll_buffer, wave.size());
    if (m.pca.is_identity()) m.model->StepBatch(states.data(), selected, ll);
    else m.model->StepBatch(states.data(), projected, ll);
    for (size_t w = 0; w < wave.size(); ++w) entry_ll[wave[w] * nm + i] = std::isfinite(ll[w]) ? ll[w] : -1e300;
    if (m.model->has_dynamics_gain())
      for (size_t w = 0; w < wave.size(); ++w) entry_gain[wave[w] * nm + i] = m.model->LastGain(*states[w]);
  }
}

Result<ClipScore> StreamScorer::Summary() const {
  if (scored_ == 0) return InvalidArgument("the stream had no frames");
  if (prepared_ != scored_) return FailedPrecondition(kWaitingInBatch);
  const auto& members = ensemble_->members();
  SequenceScore s;
  s.frames = scored_;
  s.members.resize(members.size());
  s.score = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < members.size(); ++i) {
    if (!states_[i] && !(members[i].active && members[i].model)) {
      s.members[i].normalized = std::numeric_limits<double>::infinity();
      continue;
    }
    s.members[i].log_likelihood = cumulative_[i];
    s.members[i].per_frame = cumulative_[i] / scored_;
    s.members[i].normalized = Normalize(members[i].norm, cumulative_[i], scored_);
    if (s.members[i].normalized < s.score) {
      s.score = s.members[i].normalized;
      s.worst_member = static_cast<int>(i);
    }
  }
  ClipStatistics stats = stats_.Get();
  if (source_pop_) stats.pop.KeepLarger(source_pop_->Get());
  return SummarizeTotals(*ensemble_, std::move(s), splits_, stats, windows_);
}

}  // namespace natmo
