#include "core/bundle/bundle_io.h"

#include <fmt/format.h>
#include <openssl/sha.h>

#include <cstring>

#include "core/common/file_util.h"
#include "core/features/groups.h"
#include "core/models/hmm.h"
#include "core/models/mixture.h"
#include "core/models/naive_bayes.h"
#include "core/models/slds.h"

namespace natmo {
namespace {

// A calibration's location and scale as a file must hold them: a finite mean, a positive
// finite spread (every z-score divides by it).
bool IsMeanAndSpread(double mean, double stddev) { return std::isfinite(mean) && stddev > 0 && std::isfinite(stddev); }

constexpr char kMagic[8] = {'N', 'A', 'T', 'M', 'O', 'M', 'D', 'L'};

void PutLe(std::string* s, uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i) s->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
uint64_t GetLe(const char* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= static_cast<uint64_t>(static_cast<unsigned char>(p[i])) << (8 * i);
  return v;
}

std::string Sha256Raw(std::string_view bytes) {
  unsigned char md[SHA256_DIGEST_LENGTH];
  SHA256(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), md);
  return std::string(reinterpret_cast<char*>(md), SHA256_DIGEST_LENGTH);
}

Eigen::VectorXd ToVector(const google::protobuf::RepeatedField<double>& r) {
  Eigen::VectorXd v(r.size());
  for (int i = 0; i < r.size(); ++i) v[i] = r.Get(i);
  return v;
}
void FromVector(const Eigen::VectorXd& v, google::protobuf::RepeatedField<double>* r) {
  r->Clear();
  r->Reserve(static_cast<int>(v.size()));
  for (Eigen::Index i = 0; i < v.size(); ++i) r->Add(v[i]);
}

Result<std::shared_ptr<const SequenceModel>> BuildModel(const v1::Member& m, const std::string& where) {
  switch (m.model_case()) {
    case v1::Member::kNaiveBayes: {
      NaiveBayesParams p;
      p.lo = ToVector(m.naive_bayes().lo());
      p.hi = ToVector(m.naive_bayes().hi());
      NATMO_ASSIGN_OR_RETURN(p.log_density, FromProto(m.naive_bayes().log_density(), where + " log_density"));
      p.log_floor = ToVector(m.naive_bayes().log_floor());
      NATMO_RETURN_IF_ERROR(p.Validate().WithContext(where));
      return std::shared_ptr<const SequenceModel>(std::make_shared<NaiveBayesModel>(std::move(p)));
    }
    case v1::Member::kMixture: {
      MixtureParams p;
      p.weights = ToVector(m.mixture().weights());
      NATMO_ASSIGN_OR_RETURN(p.means, FromProto(m.mixture().means(), where + " means"));
      p.variances = ToVector(m.mixture().variances());
      NATMO_RETURN_IF_ERROR(p.Validate().WithContext(where));
      return std::shared_ptr<const SequenceModel>(std::make_shared<MixtureModel>(std::move(p)));
    }
    case v1::Member::kHmm: {
      HmmParams p;
      p.initial = ToVector(m.hmm().initial());
      NATMO_ASSIGN_OR_RETURN(p.transition, FromProto(m.hmm().transition(), where + " transition"));
      NATMO_ASSIGN_OR_RETURN(p.means, FromProto(m.hmm().means(), where + " means"));
      NATMO_ASSIGN_OR_RETURN(p.variances, FromProto(m.hmm().variances(), where + " variances"));
      NATMO_RETURN_IF_ERROR(p.Validate().WithContext(where));
      return std::shared_ptr<const SequenceModel>(std::make_shared<HmmModel>(std::move(p)));
    }
    case v1::Member::kSlds: {
      SldsParams p;
      const auto& s = m.slds();
      p.initial = ToVector(s.initial());
      NATMO_ASSIGN_OR_RETURN(p.transition, FromProto(s.transition(), where + " transition"));
      NATMO_ASSIGN_OR_RETURN(p.init_means, FromProto(s.init_means(), where + " init_means"));
      NATMO_ASSIGN_OR_RETURN(p.init_variances, FromProto(s.init_variances(), where + " init_variances"));
      NATMO_ASSIGN_OR_RETURN(p.noise_variances, FromProto(s.noise_variances(), where + " noise_variances"));
      for (const auto& d : s.dynamics()) {
        NATMO_ASSIGN_OR_RETURN(Eigen::MatrixXd a, FromProto(d, where + " dynamics"));
        p.dynamics.push_back(std::move(a));
      }
      NATMO_RETURN_IF_ERROR(p.Validate().WithContext(where));
      return std::shared_ptr<const SequenceModel>(std::make_shared<SldsModel>(std::move(p)));
    }
    case v1::Member::MODEL_NOT_SET:
      break;
  }
  return DataLoss(where + ": active member has no model parameters");
}

}  // namespace

void ToProto(const Eigen::MatrixXd& m, v1::Matrix* out) {
  out->set_rows(static_cast<int32_t>(m.rows()));
  out->set_cols(static_cast<int32_t>(m.cols()));
  auto* d = out->mutable_data();
  d->Clear();
  d->Reserve(static_cast<int>(m.size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) d->Add(m(r, c));
}

Result<Eigen::MatrixXd> FromProto(const v1::Matrix& m, const std::string& what) {
  if (m.rows() < 0 || m.cols() < 0 || static_cast<int64_t>(m.rows()) * m.cols() != m.data_size())
    return DataLoss(what + ": matrix says " + std::to_string(m.rows()) + "x" + std::to_string(m.cols()) + " but holds " +
                    std::to_string(m.data_size()) + " values");
  Eigen::MatrixXd out(m.rows(), m.cols());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) out(r, c) = m.data(r * m.cols() + c);
  return out;
}

void PcaToProto(const Pca& pca, v1::Pca* out) {
  out->Clear();
  if (pca.is_identity()) return;
  FromVector(pca.mean.transpose(), out->mutable_mean());
  if (pca.scale.size()) FromVector(pca.scale.transpose(), out->mutable_scale());
  ToProto(pca.components, out->mutable_components());
  out->set_kept_variance(pca.kept_variance);
}

void TempoModelToProto(const TempoModel& tempo, v1::TempoModel* out) {
  out->Clear();
  ToProto(tempo.centroids, out->mutable_centroids());
  FromVector(tempo.mean, out->mutable_mean());
  FromVector(tempo.stddev, out->mutable_stddev());
}

void CoordinationModelToProto(const CoordinationModel& m, v1::CoordinationModel* out) {
  out->Clear();
  out->set_window_frames(m.window_frames);
  out->set_statistic(CoordinationModel::kStatistic);
  out->set_visible_residual_deg(m.visible_residual_deg);
  for (const auto& j : m.joints) {
    auto* pj = out->add_joints();
    pj->set_canonical_joint(j.canonical);
    ToProto(j.weights, pj->mutable_weights());
    ToProto(j.inverse_covariance, pj->mutable_inverse_covariance());
    pj->set_max_mean(j.max_mean);
    pj->set_max_stddev(j.max_stddev);
    pj->set_energy_mean(j.energy_mean);
    pj->set_energy_stddev(j.energy_stddev);
  }
}

void ModelToProto(const SequenceModel& model, v1::Member* out) {
  switch (model.family()) {
    case ModelFamily::kNaiveBayes: {
      const auto& p = static_cast<const NaiveBayesModel&>(model).params();
      auto* nb = out->mutable_naive_bayes();
      FromVector(p.lo, nb->mutable_lo());
      FromVector(p.hi, nb->mutable_hi());
      ToProto(p.log_density, nb->mutable_log_density());
      FromVector(p.log_floor, nb->mutable_log_floor());
      break;
    }
    case ModelFamily::kMixture: {
      const auto& p = static_cast<const MixtureModel&>(model).params();
      auto* mo = out->mutable_mixture();
      FromVector(p.weights, mo->mutable_weights());
      ToProto(p.means, mo->mutable_means());
      FromVector(p.variances, mo->mutable_variances());
      break;
    }
    case ModelFamily::kHmm: {
      const auto& p = static_cast<const HmmModel&>(model).params();
      auto* h = out->mutable_hmm();
      FromVector(p.initial, h->mutable_initial());
      ToProto(p.transition, h->mutable_transition());
      ToProto(p.means, h->mutable_means());
      ToProto(p.variances, h->mutable_variances());
      break;
    }
    case ModelFamily::kSlds: {
      const auto& p = static_cast<const SldsModel&>(model).params();
      auto* s = out->mutable_slds();
      FromVector(p.initial, s->mutable_initial());
      ToProto(p.transition, s->mutable_transition());
      ToProto(p.init_means, s->mutable_init_means());
      ToProto(p.init_variances, s->mutable_init_variances());
      ToProto(p.noise_variances, s->mutable_noise_variances());
      s->clear_dynamics();
      for (const auto& a : p.dynamics) ToProto(a, s->add_dynamics());
      break;
    }
  }
  out->set_num_parameters(model.num_parameters());
}

std::string Sha256Hex(std::string_view bytes) {
  const std::string raw = Sha256Raw(bytes);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned char c : raw) {
    out.push_back(hex[c >> 4]);
    out.push_back(hex[c & 15]);
  }
  return out;
}

std::string SerializeBundle(const v1::ModelBundle& bundle) {
  std::string payload;
  bundle.SerializeToString(&payload);
  std::string out(kMagic, sizeof kMagic);
  PutLe(&out, kBundleFormatLatest, 4);
  PutLe(&out, 0, 4);
  PutLe(&out, payload.size(), 8);
  out += Sha256Raw(payload);
  out += payload;
  return out;
}

Result<v1::ModelBundle> ParseBundle(std::string_view bytes, const std::string& source) {
  if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    return InvalidArgument(source + ": not a natmo model file (no NATMOMDL header)");
  if (bytes.size() < kBundleHeaderBytes)
    return DataLoss(source + ": truncated: " + std::to_string(bytes.size()) + " bytes, shorter than the header");
  const uint32_t version = static_cast<uint32_t>(GetLe(bytes.data() + 8, 4));
  if (version > kBundleFormatLatest)
    return Unimplemented(source + ": model format version " + std::to_string(version) +
                         " is newer than this natmo reads (up to " + std::to_string(kBundleFormatLatest) +
                         "); upgrade natmo");
  if (version == 0) return DataLoss(source + ": model format version 0 is invalid");
  const uint64_t size = GetLe(bytes.data() + 16, 8);
  const std::string_view payload = bytes.substr(kBundleHeaderBytes);
  if (payload.size() != size)
    return DataLoss(source + ": truncated or padded: the header promises " + std::to_string(size) +
                    " payload bytes, the file holds " + std::to_string(payload.size()));
  if (Sha256Raw(payload) != bytes.substr(24, 32)) return DataLoss(source + ": checksum mismatch: the file is corrupt");
  v1::ModelBundle bundle;
  if (!bundle.ParseFromArray(payload.data(), static_cast<int>(payload.size())))
    return DataLoss(source + ": payload is not a valid model bundle");
  return bundle;
}

Status WriteBundleFile(const v1::ModelBundle& bundle, const std::string& path) {
  return WriteFileAtomic(path, SerializeBundle(bundle));
}

Result<v1::ModelBundle> ReadBundleFile(const std::string& path) {
  NATMO_ASSIGN_OR_RETURN(std::string bytes, ReadFile(path, size_t{4} << 30));
  return ParseBundle(bytes, path);
}

Result<std::shared_ptr<const Ensemble>> BuildEnsemble(const v1::ModelBundle& b, const std::string& source) {
  NATMO_ASSIGN_OR_RETURN(SkeletonProfile profile, ParseProfile(b.profile_json(), source + " (profile)"));
  if (b.feature_layout_version() > kFeatureLayoutCanonicalBody)
    return Unimplemented(source + ": model uses feature layout " + std::to_string(b.feature_layout_version()) +
                         ", newer than this natmo computes (up to " + std::to_string(kFeatureLayoutCanonicalBody) +
                         "); upgrade natmo");
  if (b.feature_dims() != kFeatureDims || b.feature_layout_version() < kFeatureLayoutProfile)
    return FailedPrecondition(source + ": model uses feature layout " + std::to_string(b.feature_layout_version()) +
                              " with " + std::to_string(b.feature_dims()) + " dims; natmo computes layouts 1 and 2 (151)");
  if (b.feature_layout_version() == kFeatureLayoutProfile && !profile.complete())
    return DataLoss(source + ": a layout-1 model's profile must name every canonical joint");
  if (std::abs(b.frame_rate() - kFeatureRate) > 1e-9)
    return FailedPrecondition(source + ": model rate " + std::to_string(b.frame_rate()) + " Hz is not natmo's 30 Hz");
  if (b.members_size() == 0) return DataLoss(source + ": bundle has no members");
  std::vector<Member> members;
  for (int i = 0; i < b.members_size(); ++i) {
    const v1::Member& pm = b.members(i);
    const std::string where = source + ": member " + std::to_string(i) + " (" + pm.group_name() + ")";
    Member m;
    m.group_id = pm.group_id();
    m.name = pm.group_name();
    m.active = pm.active();
    for (int c : pm.columns()) {
      if (c < 0 || c >= kFeatureDims) return DataLoss(where + ": feature column " + std::to_string(c) + " out of range");
      m.columns.push_back(c);
    }
    if (m.columns.empty()) return DataLoss(where + ": reads no feature column");
    if (m.group_id >= kNumGroups || m.group_id < -1) return DataLoss(where + ": unknown group id");
    if (m.group_id >= 0 && FeatureGroups()[m.group_id].columns != m.columns)
      return FailedPrecondition(where + ": columns differ from natmo's definition of group " + m.name);
    if (pm.has_pca() && pm.pca().components().rows() > 0) {
      m.pca.mean = ToVector(pm.pca().mean()).transpose();
      if (pm.pca().scale_size()) m.pca.scale = ToVector(pm.pca().scale()).transpose();
      NATMO_ASSIGN_OR_RETURN(m.pca.components, FromProto(pm.pca().components(), where + " PCA"));
      m.pca.kept_variance = pm.pca().kept_variance();
      NATMO_RETURN_IF_ERROR(m.pca.Validate().WithContext(where));
      if (m.pca.input_dims() != static_cast<int>(m.columns.size()))
        return DataLoss(where + ": PCA input is " + std::to_string(m.pca.input_dims()) + "-D for " +
                        std::to_string(m.columns.size()) + " columns");
    }
    const auto& n = pm.normalization();
    m.norm = {n.mean(), n.stddev(), n.window_frames(), n.window_mean(), n.window_stddev()};
    if (m.active) {
      NATMO_ASSIGN_OR_RETURN(m.model, BuildModel(pm, where));
      const int want = m.pca.is_identity() ? static_cast<int>(m.columns.size()) : m.pca.output_dims();
      if (m.model->dims() != want)
        return DataLoss(where + ": model reads " + std::to_string(m.model->dims()) + "-D vectors, its input is " +
                        std::to_string(want) + "-D");
      if (!IsMeanAndSpread(n.mean(), n.stddev()) || !(n.window_stddev() > 0) ||
          n.window_frames() < 1)
        return DataLoss(where + ": normalization statistics are invalid");
    }
    members.push_back(std::move(m));
  }
  EnsembleInfo info{b.name(), b.version(), b.method(), b.ensemble(), b.threshold(), b.threshold_source(), {},
                    static_cast<int>(b.feature_layout_version())};
  if (b.has_calibration()) {
    const auto& c = b.calibration();
    if (!(c.window_stddev() > 0) || !(c.tempo_stddev() > 0) || !std::isfinite(c.window_mean()) || !std::isfinite(c.tempo_mean()))
      return DataLoss(source + ": calibration statistics are invalid");
    Calibration& cal = info.calibration;
    cal.enabled = true;
    cal.window_mean = c.window_mean();
    cal.window_stddev = c.window_stddev();
    cal.tempo_mean = c.tempo_mean();
    cal.tempo_stddev = c.tempo_stddev();
    if (c.smoothness_stddev() != 0) {
      if (!IsMeanAndSpread(c.smoothness_mean(), c.smoothness_stddev()))
        return DataLoss(source + ": smoothness calibration statistics are invalid");
      cal.smoothness = true;
      cal.smoothness_mean = c.smoothness_mean();
      cal.smoothness_stddev = c.smoothness_stddev();
    }
    if (c.dip_mean_size() != 0 || c.dip_stddev_size() != 0) {
      if (c.dip_mean_size() != b.members_size() || c.dip_stddev_size() != b.members_size())
        return DataLoss(fmt::format("{}: dip calibration has {} means and {} spreads for {} members", source,
                                    c.dip_mean_size(), c.dip_stddev_size(), b.members_size()));
      for (int i = 0; i < b.members_size(); ++i)
        if (!IsMeanAndSpread(c.dip_mean(i), c.dip_stddev(i)))
          return DataLoss(fmt::format("{}: dip calibration of member {} ({}) is invalid", source, i,
                                      b.members(i).group_name()));
      if (!IsMeanAndSpread(c.dip_clip_mean(), c.dip_clip_stddev()))
        return DataLoss(source + ": dip calibration's clip statistics are invalid");
      cal.dip_clip_mean = c.dip_clip_mean();
      cal.dip_clip_stddev = c.dip_clip_stddev();
      cal.dip_mean.assign(c.dip_mean().begin(), c.dip_mean().end());
      cal.dip_stddev.assign(c.dip_stddev().begin(), c.dip_stddev().end());
    }
    if (c.burst_stddev() != 0) {
      if (!IsMeanAndSpread(c.burst_mean(), c.burst_stddev()))
        return DataLoss(source + ": burst calibration statistics are invalid");
      if (!cal.dip()) return DataLoss(source + ": burst calibration without the dip test's (the splice test needs both)");
      cal.burst = true;
      cal.burst_mean = c.burst_mean();
      cal.burst_stddev = c.burst_stddev();
    }
    if (c.pop_joint_mean_size() > 0 || c.pop_joint_stddev_size() > 0) {
      if (c.pop_joint_mean_size() != kNumCanonicalJoints || c.pop_joint_stddev_size() != kNumCanonicalJoints)
        return DataLoss(fmt::format("{}: pop calibration has {} means and {} spreads for {} joints", source,
                                    c.pop_joint_mean_size(), c.pop_joint_stddev_size(), kNumCanonicalJoints));
      for (int j = 0; j < kNumCanonicalJoints; ++j)
        if (!IsMeanAndSpread(c.pop_joint_mean(j), c.pop_joint_stddev(j)))
          return DataLoss(fmt::format("{}: pop calibration of joint {} is invalid", source, CanonicalJointName(j)));
      if (!IsMeanAndSpread(c.pop_clip_mean(), c.pop_clip_stddev()))
        return DataLoss(source + ": pop calibration's clip statistics are invalid");
      cal.pop.joint_mean.assign(c.pop_joint_mean().begin(), c.pop_joint_mean().end());
      cal.pop.joint_stddev.assign(c.pop_joint_stddev().begin(), c.pop_joint_stddev().end());
      cal.pop.clip_mean = c.pop_clip_mean();
      cal.pop.clip_stddev = c.pop_clip_stddev();
      cal.pop.source_rate = c.pop_source_rate();
    }
    if (c.dynamics_member_size() > 0 || c.dynamics_mean_size() > 0 || c.dynamics_stddev_size() > 0) {
      if (c.dynamics_mean_size() != c.dynamics_member_size() || c.dynamics_stddev_size() != c.dynamics_member_size())
        return DataLoss(fmt::format("{}: dynamics calibration has {} members, {} means and {} spreads", source,
                                    c.dynamics_member_size(), c.dynamics_mean_size(), c.dynamics_stddev_size()));
      std::vector<bool> seen(members.size(), false);
      for (int j = 0; j < c.dynamics_member_size(); ++j) {
        const int i = c.dynamics_member(j);
        if (i < 0 || i >= static_cast<int>(members.size()) || seen[static_cast<size_t>(i)])
          return DataLoss(fmt::format("{}: dynamics calibration entry {} names member {} ({} members, each once)", source,
                                      j, i, members.size()));
        seen[static_cast<size_t>(i)] = true;
        const Member& m = members[static_cast<size_t>(i)];
        if (m.model && !m.model->has_dynamics_gain())
          return DataLoss(fmt::format("{}: dynamics calibration names member {} ({}), whose model family has no dynamics gain",
                                      source, i, m.name));
        if (!IsMeanAndSpread(c.dynamics_mean(j), c.dynamics_stddev(j)))
          return DataLoss(fmt::format("{}: dynamics calibration of member {} ({}) is invalid", source, i, m.name));
      }
      if (!IsMeanAndSpread(c.dynamics_clip_mean(), c.dynamics_clip_stddev()))
        return DataLoss(source + ": dynamics calibration's clip statistics are invalid");
      cal.dynamics_members.assign(c.dynamics_member().begin(), c.dynamics_member().end());
      cal.dynamics_mean.assign(c.dynamics_mean().begin(), c.dynamics_mean().end());
      cal.dynamics_stddev.assign(c.dynamics_stddev().begin(), c.dynamics_stddev().end());
      cal.dynamics_clip_mean = c.dynamics_clip_mean();
      cal.dynamics_clip_stddev = c.dynamics_clip_stddev();
    }
    if (c.has_tempo_model()) {
      TempoModel& t = info.calibration.tempo;
      NATMO_ASSIGN_OR_RETURN(t.centroids, FromProto(c.tempo_model().centroids(), source + ": tempo model centroids"));
      t.mean = ToVector(c.tempo_model().mean());
      t.stddev = ToVector(c.tempo_model().stddev());
      NATMO_RETURN_IF_ERROR(t.Validate().WithContext(source));
      t.Prepare();
    }
    if (c.has_coordination_model()) {
      if (!c.has_tempo_model()) return DataLoss(source + ": coordination model without the tempo model's pose clusters");
      if (!(c.coordination_stddev() > 0) || !std::isfinite(c.coordination_mean()))
        return DataLoss(source + ": coordination calibration statistics are invalid");
      info.calibration.coordination_mean = c.coordination_mean();
      info.calibration.coordination_stddev = c.coordination_stddev();
      if (c.coordination_model().statistic() != CoordinationModel::kStatistic)
        return FailedPrecondition(
            source + ": its coordination test is calibrated for statistic " +
            std::to_string(c.coordination_model().statistic()) + " and this natmo computes statistic " +
            std::to_string(CoordinationModel::kStatistic) +
            "; recalibrate it on its training data with `natmo-train --data DIR --out NEW recalibrate FILE`");
      CoordinationModel& m = info.calibration.coordination;
      m.window_frames = c.coordination_model().window_frames();
      m.visible_residual_deg = c.coordination_model().visible_residual_deg();
      for (const auto& pj : c.coordination_model().joints()) {
        CoordinationModel::Joint j;
        j.canonical = pj.canonical_joint();
        const std::string what = source + ": coordination joint " + std::to_string(j.canonical);
        NATMO_ASSIGN_OR_RETURN(j.weights, FromProto(pj.weights(), what + " weights"));
        NATMO_ASSIGN_OR_RETURN(j.inverse_covariance, FromProto(pj.inverse_covariance(), what + " precision"));
        j.max_mean = pj.max_mean();
        j.max_stddev = pj.max_stddev();
        j.energy_mean = pj.energy_mean();
        j.energy_stddev = pj.energy_stddev();
        m.joints.push_back(std::move(j));
      }
      const int clusters = static_cast<int>(info.calibration.tempo.centroids.rows());
      NATMO_RETURN_IF_ERROR(m.Validate(clusters).WithContext(source));
      m.Prepare(clusters);
    }
  }
  return std::shared_ptr<const Ensemble>(std::make_shared<Ensemble>(std::move(info), std::move(profile), std::move(members)));
}

Result<std::shared_ptr<const Ensemble>> LoadEnsembleFile(const std::string& path) {
  NATMO_ASSIGN_OR_RETURN(v1::ModelBundle b, ReadBundleFile(path));
  return BuildEnsemble(b, path);
}

}  // namespace natmo
