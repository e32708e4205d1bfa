#include "core/train/trainer.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <map>
#include <mutex>
#include <numeric>
#include <set>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "core/ensemble/clip_scoring.h"
#include "core/ensemble/ensemble.h"
#include "core/features/tempo.h"
#include "core/features/groups.h"
#include "core/models/hmm.h"
#include "core/models/mixture.h"
#include "core/models/naive_bayes.h"
#include "core/models/slds.h"
#include "core/train/fit.h"

#ifndef NATMO_VERSION
#define NATMO_VERSION "dev"
#endif

namespace natmo {
namespace fs = std::filesystem;

std::vector<const FeaturePiece*> TrainingData::AllPieces() const {
  std::vector<const FeaturePiece*> out;
  for (const auto& c : clips)
    for (const auto& p : c.features.pieces) out.push_back(&p);
  return out;
}

namespace {

std::string FormatDuration(double seconds) {
  if (!(seconds >= 0) || seconds > 1e7) return "?";
  const int s = static_cast<int>(seconds + 0.5);
  if (s >= 3600) return fmt::format("{}h{:02d}m", s / 3600, (s / 60) % 60);
  if (s >= 60) return fmt::format("{}m{:02d}s", s / 60, s % 60);
  return fmt::format("{}s", s);
}

// Runs fn(i) for i in [0, n) on `threads` threads; the first error wins.
Status ParallelFor(int n, int threads, const std::function<Status(int)>& fn) {
  std::atomic<int> next{0};
  std::mutex mu;
  Status first;
  auto worker = [&] {
    while (true) {
      const int i = next.fetch_add(1);
      if (i >= n) return;
      {
        std::lock_guard<std::mutex> lock(mu);
        if (!first.ok()) return;
      }
      Status s = fn(i);
      if (!s.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        if (first.ok()) first = s;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, std::min(threads, n)); ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  return first;
}

double TrimmedMeanStd(std::vector<double> v, double trim, double* stddev) {
  std::sort(v.begin(), v.end());
  const size_t cut = static_cast<size_t>(std::floor(trim * static_cast<double>(v.size())));
  const size_t a = std::min(cut, v.size() / 2), b = v.size() - std::min(cut, v.size() / 2);
  double mean = 0, sq = 0;
  const double n = static_cast<double>(std::max<size_t>(1, b - a));
  for (size_t i = a; i < b; ++i) mean += v[i];
  mean /= n;
  for (size_t i = a; i < b; ++i) sq += (v[i] - mean) * (v[i] - mean);
  *stddev = std::sqrt(sq / std::max(1.0, n - 1.0));
  return mean;
}

// Joint names and bone geometry at 0.1 mm of a centimetre-scale file: equal for copies of one
// skeleton file whatever their line endings, header names or comments.
std::string PerformerDigest(const Skeleton& sk) {
  std::string key;
  const auto add = [&](const Eigen::Vector3d& v) {
    for (int k = 0; k < 3; ++k) key += fmt::format("{:.4f} ", v[k] + 0.0);
  };
  for (const auto& j : sk.joints) {
    key += j.name + ":" + std::to_string(j.parent) + " ";
    add(j.offset);
    if (j.end_offset) add(*j.end_offset);
    key += '\n';
  }
  return Sha256Hex(key).substr(0, 16);
}

// Which of `group`'s clips to hold out of fitting for calibration: whole performers (in
// the order of their digests' hashes, each taken unless it would overshoot the target by
// half again) when there are enough of them, else single files by the hash of their names.
// The target is a fraction of the frames, not of the files: a performer with many short
// takes (CMU subject 13's 62 jumps, 2.8 minutes) is a small share of what was captured.
// Returns whether whole performers were held out.
bool ChooseCalibrationWithin(const std::vector<TrainingClip>& clips, const std::vector<size_t>& group, double fraction,
                             std::vector<bool>* held_out) {
  if (static_cast<int>(group.size()) < kMinClipsToHoldOutOfDatabase) return false;
  std::map<std::string, std::vector<size_t>> by_performer;
  int64_t all_frames = 0;
  for (size_t i : group) {
    by_performer[clips[i].performer].push_back(i);
    all_frames += clips[i].features.num_frames;
  }
  if (static_cast<int>(by_performer.size()) >= kMinPerformersToHoldOut) {
    const auto target = static_cast<int64_t>(std::llround(fraction * static_cast<double>(all_frames)));
    std::vector<std::pair<std::string, const std::vector<size_t>*>> order;
    for (const auto& [performer, members] : by_performer)
      order.emplace_back(Sha256Hex("calibration\n" + performer), &members);
    std::sort(order.begin(), order.end());
    int64_t taken = 0;
    size_t performers_taken = 0;
    std::vector<size_t> chosen;
    for (const auto& [hash, members] : order) {
      if (taken >= target) break;
      if (performers_taken + 1 >= by_performer.size()) break;  // keep someone to fit
      int64_t frames = 0;
      for (size_t i : *members) frames += clips[i].features.num_frames;
      if (taken + frames > target + target / 2) continue;
      chosen.insert(chosen.end(), members->begin(), members->end());
      taken += frames;
      ++performers_taken;
    }
    if (taken * 2 >= target && performers_taken >= 2) {  // else too unequal: fall back to files
      for (size_t i : chosen) (*held_out)[i] = true;
      return true;
    }
  }
  const size_t target = std::min(group.size() - 1,
                                 static_cast<size_t>(std::lround(fraction * static_cast<double>(group.size()))));
  std::vector<std::pair<std::string, size_t>> by_hash;
  for (size_t i : group) by_hash.emplace_back(Sha256Hex("calibration\n" + fs::path(clips[i].path).filename().string()), i);
  std::sort(by_hash.begin(), by_hash.end());
  for (size_t k = 0; k < target; ++k) (*held_out)[by_hash[k].second] = true;
  return false;
}

// The calibration clips of every database (rig convention) chosen within it, so that each
// is both fitted and calibrated on: chosen across databases, CMU's many small subjects
// filled the whole calibration share and no CMU take was fitted in a CMU + Bandai-Namco model.
std::vector<bool> ChooseCalibrationClips(const std::vector<TrainingClip>& clips, double fraction, TrainingData* data) {
  std::vector<bool> held_out(clips.size(), false);
  if (!(fraction > 0) || static_cast<int>(clips.size()) < kMinClipsToHoldOut) return held_out;
  std::map<std::string, std::vector<size_t>> by_database;
  for (size_t i = 0; i < clips.size(); ++i) by_database[clips[i].database].push_back(i);
  bool all_by_performer = true;
  for (const auto& [database, group] : by_database)
    all_by_performer = ChooseCalibrationWithin(clips, group, fraction, &held_out) && all_by_performer;
  data->calibration_by_performer = all_by_performer;
  return held_out;
}

}  // namespace

Result<TrainingData> LoadTrainingData(const std::vector<std::string>& roots, const LoadOptions& options) {
  NATMO_ASSIGN_OR_RETURN(std::vector<std::string> files, FindMotionFiles(roots));
  if (files.empty()) return NotFound("no .bvh or .amc files under the --data paths");
  TrainingData data;
  data.roots = roots;
  std::vector<Result<TrainingClip>> loaded(files.size(), Status(StatusCode::kInternal, "not loaded"));
  std::vector<std::string> digests(files.size());
  std::optional<SkeletonProfile> profile;
  if (!options.profile.empty()) {
    NATMO_ASSIGN_OR_RETURN(SkeletonProfile p, FindProfile(options.profile));
    profile = p;
  }
  std::vector<std::array<bool, kNumCanonicalJoints>> present(files.size());
  std::vector<std::string> conventions(files.size());
  std::mutex mu;
  std::atomic<int> done{0};
  const auto start = std::chrono::steady_clock::now();
  auto load_one = [&](int i) -> Status {
    const std::string& path = files[i];
    auto text = ReadFile(path, options.motion.max_bytes);
    if (!text.ok()) {
      loaded[i] = text.status();
      return Status::Ok();
    }
    digests[i] = Sha256Hex(fs::path(path).filename().string() + '\n' + *text);
    auto motion = LoadMotionFile(path, options.motion);
    if (!motion.ok()) {
      loaded[i] = motion.status();
      return Status::Ok();
    }
    RetargetOptions ro;
    ro.profile = profile ? &*profile : nullptr;
    auto rig = Retargeter::Create(motion->skeleton, ro, &*motion);
    if (!rig.ok()) {
      loaded[i] = rig.status().WithContext(path);
      return Status::Ok();
    }
    present[i] = rig->present();
    conventions[i] = rig->mapping().profile.empty() ? rig->mapping().convention : rig->mapping().profile;
    std::vector<std::string> warnings;
    Pop source_pop;  // every model reads the pops of a clip faster than 30 Hz
    auto frames = CanonicalFramesAtFeatureRate(*motion, *rig, &warnings, &source_pop);
    for (const auto& w : warnings) spdlog::warn("{}: {}", path, w);
    auto feats = frames.ok() ? ExtractFeaturesFromFrames(*frames, kFeatureRate) : Result<FeatureSequence>(frames.status());
    if (!feats.ok()) {
      loaded[i] = feats.status().WithContext(path);
      return Status::Ok();
    }
    loaded[i] = TrainingClip{path, std::move(feats).value(), PerformerDigest(motion->skeleton), conventions[i],
                             source_pop};
    const int d = ++done;
    if (d % 200 == 0 || d == static_cast<int>(files.size())) {
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      spdlog::info("loading motion: {}/{} files, {:.1f}s elapsed, ETA {}", d, files.size(), el,
                   FormatDuration(el / d * (static_cast<double>(files.size()) - d)));
    }
    return Status::Ok();
  };
  NATMO_RETURN_IF_ERROR(ParallelFor(static_cast<int>(files.size()), options.threads, load_one));
  std::string all_digests;
  std::vector<TrainingClip> usable;
  data.present.fill(true);
  std::map<std::string, int> convention_count;
  for (size_t i = 0; i < files.size(); ++i) {
    if (!loaded[i].ok()) {
      if (!options.skip_bad_files) return loaded[i].status();
      spdlog::warn("skipping {}: {}", files[i], loaded[i].status().ToString());
      continue;
    }
    for (int c = 0; c < kNumCanonicalJoints; ++c) data.present[c] = data.present[c] && present[i][c];
    ++convention_count[conventions[i].empty() ? "mixed" : conventions[i]];
    all_digests += digests[i];
    usable.push_back(std::move(loaded[i]).value());
  }
  if (usable.empty()) return NotFound("no usable training clip");
  const std::vector<bool> held_out = ChooseCalibrationClips(usable, options.calibration_fraction, &data);
  std::set<std::string> fitted_performers, held_performers;
  for (size_t i = 0; i < usable.size(); ++i) {
    if (held_out[i]) {
      held_performers.insert(usable[i].performer);
      data.calibration_frames += usable[i].features.num_frames;
      data.calibration.push_back(std::move(usable[i]));
      continue;
    }
    fitted_performers.insert(usable[i].performer);
    data.frames += usable[i].features.num_frames;
    data.pieces += static_cast<int>(usable[i].features.pieces.size());
    data.clips.push_back(std::move(usable[i]));
  }
  data.performers = static_cast<int>(fitted_performers.size());
  data.calibration_performers = static_cast<int>(held_performers.size());
  if (profile) {
    data.profile = *profile;
  } else {
    // A record of the rigs, not a binding: the most common convention ("a+b" for two).
    std::vector<std::pair<int, std::string>> by_count;
    for (const auto& [name, n] : convention_count) by_count.emplace_back(-n, name);
    std::sort(by_count.begin(), by_count.end());
    data.profile.name = by_count.size() == 1 ? by_count[0].second : by_count[0].second + "+" + by_count[1].second;
    data.profile.json = nlohmann::json{{"name", data.profile.name},
                                       {"description", "rigs of the training data, retargeted onto the canonical body"}}
                            .dump();
  }
  data.digest = Sha256Hex(all_digests);
  return data;
}

std::vector<int> MemberIds(const TrainOptions& options) {
  if (!options.ensemble) return {-1};
  std::vector<int> ids;
  for (int g = 0; g < kNumGroups; ++g) ids.push_back(g);
  return ids;
}

int MemberSize(const TrainOptions& o, int id) {
  const bool big = id < 0 || FeatureGroups()[id].kind == GroupKind::kFullBody;
  if (o.method == "hmm") return o.states > 0 ? o.states : (big ? 180 : 60);
  if (o.method == "slds") return o.states > 0 ? o.states : (big ? 50 : 5);
  if (o.method == "mog") return o.components > 0 ? o.components : 500;
  return o.buckets;
}

namespace {

std::vector<int> MemberColumns(int id) {
  if (id >= 0) return FeatureGroups()[id].columns;
  std::vector<int> all(kFeatureDims);
  for (int i = 0; i < kFeatureDims; ++i) all[i] = i;
  return all;
}

std::string MemberName(int id) { return id >= 0 ? FeatureGroups()[id].name : "all"; }

bool MemberActive(const TrainingData& data, int id) {
  if (id < 0) return true;
  return GroupIsActive(FeatureGroups()[id], data.present);
}

// A cheap cost estimate (relative units) for ordering work and the ETA.
double MemberCost(const TrainOptions& o, int id) {
  const double k = MemberSize(o, id);
  const double d = static_cast<double>(MemberColumns(id).size());
  if (o.method == "hmm") return k * k + k * d;
  if (o.method == "slds") return k * d * d;
  if (o.method == "mog") return k * d;
  return d;
}

}  // namespace

Result<v1::Member> TrainMember(const TrainingData& data, int id, const TrainOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  v1::Member out;
  out.set_group_id(id);
  out.set_group_name(MemberName(id));
  const std::vector<int> columns = MemberColumns(id);
  for (int c : columns) out.add_columns(c);
  out.set_active(MemberActive(data, id));
  if (!out.active()) return out;

  // Training sequences: this member's columns of every piece.
  Sequences seqs;
  for (const FeaturePiece* p : data.AllPieces()) seqs.push_back(SelectColumns(p->data, columns));
  const bool use_pca = o.method == "hmm" || o.method == "slds";
  Pca pca;
  if (use_pca) {
    const bool full = id < 0 || FeatureGroups()[id].kind == GroupKind::kFullBody;
    pca = FitPca(Stack(seqs), full ? 0.99 : 0.999, o.standardize_pca);
    for (auto& s : seqs) s = pca.Project(s);
    PcaToProto(pca, out.mutable_pca());
  }
  FitOptions fo = o.fit;
  fo.seed = o.seed * 1000003ull + static_cast<uint64_t>(id + 1);
  if (o.feature_noise > 0) {
    // Isotropic feature noise seen through the member's projection: var_c = sum_d (U_dc s_d n)^2.
    const Eigen::Index din = static_cast<Eigen::Index>(columns.size());
    if (pca.is_identity()) {
      fo.min_variance = Eigen::RowVectorXd::Constant(din, o.feature_noise * o.feature_noise);
    } else {
      const Eigen::VectorXd s = pca.scale.size() ? Eigen::VectorXd(pca.scale.transpose()) : Eigen::VectorXd::Ones(din);
      fo.min_variance = (pca.components.array().colwise() * (s.array() * o.feature_noise)).square().colwise().sum();
    }
  }
  const int size = MemberSize(o, id);
  const std::string label = fmt::format("{} {}", o.method, out.group_name());
  fo.on_iteration = [&](int it, double ll, int64_t frames) {
    spdlog::info("[{}] iteration {}/{}  log-likelihood/frame {:.4f}", label, it, fo.max_iterations,
                 ll / static_cast<double>(frames));
  };
  FitReport report;
  std::shared_ptr<const SequenceModel> model;
  if (o.method == "nb") {
    NATMO_ASSIGN_OR_RETURN(NaiveBayesParams p, FitNaiveBayes(Stack(seqs), size));
    model = std::make_shared<NaiveBayesModel>(std::move(p));
  } else if (o.method == "mog") {
    NATMO_ASSIGN_OR_RETURN(MixtureParams p, FitMixture(Stack(seqs), size, fo, &report));
    model = std::make_shared<MixtureModel>(std::move(p));
  } else if (o.method == "hmm") {
    NATMO_ASSIGN_OR_RETURN(HmmParams p, FitHmm(seqs, size, fo, &report));
    model = std::make_shared<HmmModel>(std::move(p));
  } else if (o.method == "slds") {
    NATMO_ASSIGN_OR_RETURN(SldsParams p, FitSlds(seqs, size, fo, &report));
    model = std::make_shared<SldsModel>(std::move(p));
  } else {
    return InvalidArgument("unknown method '" + o.method + "' (nb, mog, hmm, slds)");
  }
  ModelToProto(*model, &out);

  // Normalization: scores of the calibration clips (held out, or the training clips), trimmed.
  std::vector<double> clip_scores, window_means;
  const int w = std::max(1, o.window_frames);
  Eigen::VectorXd per_frame;
  const bool held_out = !data.calibration.empty() && !o.normalize_members_on_training;
  double total_ll = 0;  // over the fitted clips
  if (held_out)
    for (const auto& s : seqs) total_ll += model->LogLikelihood(s, &per_frame);
  for (const auto& clip : held_out ? data.calibration : data.clips) {
    double ll = 0;
    Eigen::VectorXd frames(clip.features.num_frames);
    for (const auto& piece : clip.features.pieces) {
      Eigen::MatrixXd x = SelectColumns(piece.data, columns);
      if (use_pca) x = pca.Project(x);
      ll += model->LogLikelihood(x, &per_frame);
      frames.segment(piece.start_frame, per_frame.size()) = per_frame;
    }
    if (!std::isfinite(ll))
      return Internal(label + ": a " + (held_out ? "calibration" : "training") + " clip scores non-finite: " + clip.path);
    if (!held_out) total_ll += ll;
    clip_scores.push_back(ll / clip.features.num_frames);
    for (Eigen::Index s = 0; s + w <= frames.size(); s += std::max(1, w / 2))
      window_means.push_back(frames.segment(s, w).mean());
    if (frames.size() < w) window_means.push_back(frames.mean());
  }
  if (!std::isfinite(total_ll)) return Internal(label + ": the training clips score non-finite");
  auto* n = out.mutable_normalization();
  double sd = 0, wsd = 0;
  n->set_mean(TrimmedMeanStd(clip_scores, o.trim_fraction, &sd));
  n->set_stddev(std::max(sd, 1e-6 * std::max(1.0, std::abs(n->mean()))));
  n->set_trim_fraction(o.trim_fraction);
  n->set_sequences(static_cast<int>(clip_scores.size()));
  n->set_window_frames(w);
  n->set_window_mean(TrimmedMeanStd(window_means, o.trim_fraction, &wsd));
  n->set_window_stddev(std::max(wsd, 1e-6 * std::max(1.0, std::abs(n->window_mean()))));
  auto* tr = out.mutable_training();
  tr->set_iterations(report.iterations);
  tr->set_converged(report.converged);
  tr->set_final_log_likelihood(total_ll);
  tr->set_final_log_likelihood_per_frame(total_ll / static_cast<double>(data.frames));
  for (double v : report.log_likelihood_trace) tr->add_log_likelihood_trace(v);
  tr->set_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  if (report.reseeded > 0) spdlog::info("[{}] re-seeded {} empty state(s)/component(s)", label, report.reseeded);
  return out;
}

v1::ModelBundle BundleSkeleton(const TrainingData& data, const TrainOptions& o) {
  v1::ModelBundle b;
  b.set_name(o.name.empty() ? fmt::format("{}-{}-{}", data.profile.name, o.method, o.ensemble ? "ensemble" : "single")
                            : o.name);
  b.set_version(o.version > 0 ? o.version : static_cast<int64_t>(std::time(nullptr)));
  b.set_method(o.method);
  b.set_ensemble(o.ensemble);
  b.set_profile_name(data.profile.name);
  b.set_profile_json(data.profile.json);
  b.set_frame_rate(kFeatureRate);
  b.set_feature_dims(kFeatureDims);
  b.set_feature_layout_version(kFeatureLayoutCanonicalBody);
  auto* p = b.mutable_provenance();
  p->set_data_digest(data.digest);
  p->set_frames(data.frames);
  p->set_sequences(data.pieces);
  p->set_files(static_cast<int>(data.clips.size()));
  p->set_calibration_files(static_cast<int>(data.calibration.size()));
  p->set_performers(data.performers);
  p->set_calibration_performers(data.calibration_performers);
  p->set_calibration_by_performer(data.calibration_by_performer);
  p->set_calibration_frames(data.calibration_frames);
  p->set_description(o.data_description);
  p->set_seed(o.seed);
  p->set_code_version(NATMO_VERSION);
  for (const auto& r : data.roots) p->add_data_roots(r);
  p->set_command_line(o.command_line);
  return b;
}

namespace {

std::string CheckpointPath(const TrainOptions& o, int id) {
  return (fs::path(o.checkpoint_dir) / fmt::format("member-{}-{}.natmo", o.method, id < 0 ? "all" : std::to_string(id)))
      .string();
}

// A checkpoint is reused only if it came from the same data, hold-out, method, seed and sizes.
bool CheckpointMatches(const v1::ModelBundle& cp, const v1::ModelBundle& want, const TrainOptions& o, int id) {
  return cp.members_size() == 1 && cp.members(0).group_id() == id && cp.method() == want.method() &&
         cp.provenance().data_digest() == want.provenance().data_digest() && cp.provenance().seed() == o.seed &&
         cp.provenance().calibration_files() == want.provenance().calibration_files() &&
         cp.profile_name() == want.profile_name() && cp.threshold_source() == fmt::format("size:{}", MemberSize(o, id));
}

}  // namespace

namespace {

// Every member fitted and assembled; no calibration or threshold yet (TrainBundle sets them
// on the data's calibration clips, RefitOnAllClips takes them from its first fit).
Result<v1::ModelBundle> TrainMembers(const TrainingData& data, const TrainOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  v1::ModelBundle bundle = BundleSkeleton(data, o);
  std::vector<int> ids = MemberIds(o);
  std::vector<v1::Member> members(ids.size());
  if (!o.checkpoint_dir.empty()) {
    std::error_code ec;  // a directory that cannot be made is a clear error before hours of training
    fs::create_directories(o.checkpoint_dir, ec);
    if (ec) return Unavailable("checkpoint directory " + o.checkpoint_dir + ": " + ec.message());
  }
  // Largest members first so the two threads finish together.
  std::vector<int> order(ids.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return MemberCost(o, ids[a]) > MemberCost(o, ids[b]); });
  double total_cost = 0;
  for (int id : ids) total_cost += MemberCost(o, id);
  std::atomic<int> finished{0};
  std::mutex mu;
  double done_cost = 0;
  NATMO_RETURN_IF_ERROR(ParallelFor(static_cast<int>(ids.size()), o.threads, [&](int j) -> Status {
    const int slot = order[j];
    const int id = ids[slot];
    bool reused = false;
    if (!o.checkpoint_dir.empty()) {
      auto cp = ReadBundleFile(CheckpointPath(o, id));
      if (cp.ok() && CheckpointMatches(*cp, bundle, o, id)) {
        members[slot] = cp->members(0);
        reused = true;
        spdlog::info("[{} {}] resumed from checkpoint", o.method, MemberName(id));
      }
    }
    if (!reused) {
      NATMO_ASSIGN_OR_RETURN(members[slot], TrainMember(data, id, o));
      if (!o.checkpoint_dir.empty()) {
        v1::ModelBundle cp = bundle;
        cp.set_threshold_source(fmt::format("size:{}", MemberSize(o, id)));
        *cp.add_members() = members[slot];
        NATMO_RETURN_IF_ERROR(WriteBundleFile(cp, CheckpointPath(o, id)));
      }
    }
    std::lock_guard<std::mutex> lock(mu);
    done_cost += MemberCost(o, id);
    const int f = ++finished;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    spdlog::info("members {}/{} done ({} {}: {} iterations, {:.1f}s); elapsed {}, ETA {}", f, ids.size(), o.method,
                 MemberName(id), members[slot].training().iterations(), members[slot].training().seconds(),
                 FormatDuration(el), FormatDuration(el / done_cost * (total_cost - done_cost)));
    return Status::Ok();
  }));
  for (auto& m : members) *bundle.add_members() = std::move(m);
  bundle.mutable_provenance()->set_wall_seconds(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return bundle;
}

}  // namespace

Result<v1::ModelBundle> TrainBundle(const TrainingData& data, const TrainOptions& o) {
  NATMO_ASSIGN_OR_RETURN(v1::ModelBundle bundle, TrainMembers(data, o));
  NATMO_RETURN_IF_ERROR(SetTrainingThreshold(data, 0.05, &bundle));
  return bundle;
}

void FixEigenBlockingForReproducibleModels() { Eigen::setCpuCacheSizes(48 << 10, 1280 << 10, 32 << 20); }

Result<v1::ModelBundle> RefitOnAllClips(TrainingData data, const TrainOptions& o, const v1::ModelBundle& calibrated) {
  if (data.calibration.empty()) return FailedPrecondition("refit on all clips: no calibration clips were held out");
  const int held_files = static_cast<int>(data.calibration.size());
  const int64_t held_frames = data.calibration_frames;
  const int held_performers = data.calibration_performers;
  const bool by_performer = data.calibration_by_performer;
  std::set<std::string> performers;
  for (auto& c : data.calibration) {
    data.frames += c.features.num_frames;
    data.pieces += static_cast<int>(c.features.pieces.size());
    data.clips.push_back(std::move(c));
  }
  for (const auto& c : data.clips) performers.insert(c.performer);
  data.performers = static_cast<int>(performers.size());
  data.calibration.clear();
  data.calibration_frames = 0;
  data.calibration_performers = 0;
  data.calibration_by_performer = false;
  TrainOptions all = o;
  all.normalize_members_on_training = true;
  if (!o.checkpoint_dir.empty()) all.checkpoint_dir = (fs::path(o.checkpoint_dir) / "refit").string();
  spdlog::info("refitting the members on all {} clips ({:.1f} min); threshold and calibration from the first fit",
               data.clips.size(), data.frames / kFeatureRate / 60.0);
  NATMO_ASSIGN_OR_RETURN(v1::ModelBundle refit, TrainMembers(data, all));
  *refit.mutable_calibration() = calibrated.calibration();
  refit.set_threshold(calibrated.threshold());
  refit.set_threshold_source(fmt::format("{}, refit:{}", calibrated.threshold_source(), data.clips.size()));
  auto* p = refit.mutable_provenance();
  p->set_calibration_files(held_files);
  p->set_calibration_frames(held_frames);
  p->set_calibration_performers(held_performers);
  p->set_calibration_by_performer(by_performer);
  p->set_wall_seconds(p->wall_seconds() + calibrated.provenance().wall_seconds());
  return refit;
}

namespace {
// The dynamics test reads the members whose model has a dynamics gain and whose group
// spans joints: a limb or the whole body (or the single full-feature model). On
// natmo-testset's Bandai-Namco set and the CMU test set (development: testset2 is held
// out), those seven did better than all 26 members or five of them, and one frame better
// than three (windows of 5-20 frames were weaker still alone; docs/RESULTS.md, session 26).
bool ReadsDynamics(const Member& m) {
  return m.active && m.model && m.model->has_dynamics_gain() &&
         (m.group_id < 0 || FeatureGroups()[m.group_id].kind == GroupKind::kLimb ||
          FeatureGroups()[m.group_id].kind == GroupKind::kFullBody);
}

// The dip and dynamics tests' two-level scale, from each calibration clip's value per member
// (`per_clip[k][i]`; not finite: the member off or without one): for each member in
// `which`, the trimmed mean and spread (floored at 0.1) of its finite values, none with
// fewer than `min_values`; then the clip statistic's, each clip's lowest member z over the
// members with a scale (the lowest of 26 z-scores sits near -2 on a natural clip, not 0),
// clips with none left out. A spread under a tenth, from a handful of calibration clips
// that agree, would make any clip's dip a verdict.
struct MemberScale {
  size_t member;
  double mean, stddev;
};
struct TwoLevelScale {
  std::vector<MemberScale> members;
  double clip_mean = 0.0, clip_stddev = 1.0;
};
TwoLevelScale ScaleMemberStatistic(const std::vector<std::vector<double>>& per_clip, const std::vector<size_t>& which,
                                   size_t min_values) {
  constexpr double kMinSpread = 0.1;
  TwoLevelScale out;
  for (const size_t i : which) {
    std::vector<double> values;
    for (const auto& clip : per_clip)
      if (i < clip.size() && std::isfinite(clip[i])) values.push_back(clip[i]);
    if (values.empty() || values.size() < min_values) continue;
    double sd = 1.0;
    const double mean = TrimmedMeanStd(values, 0.05, &sd);
    out.members.push_back({i, mean, std::max(sd, kMinSpread)});
  }
  std::vector<double> lowest;
  for (const auto& clip : per_clip) {
    double low = std::numeric_limits<double>::infinity();
    for (const MemberScale& m : out.members)
      if (m.member < clip.size() && std::isfinite(clip[m.member])) low = std::min(low, (clip[m.member] - m.mean) / m.stddev);
    if (std::isfinite(low)) lowest.push_back(low);
  }
  double sd = 1.0;
  if (!lowest.empty()) {
    out.clip_mean = TrimmedMeanStd(lowest, 0.05, &sd);
    out.clip_stddev = std::max(sd, kMinSpread);
  }
  return out;
}

void CalibrateDynamicsTest(const Ensemble& plain, const std::vector<std::vector<double>>& member_gains,
                           v1::Calibration* cal) {
  std::vector<size_t> which;
  for (size_t i = 0; i < plain.members().size(); ++i)
    if (ReadsDynamics(plain.members()[i])) which.push_back(i);
  const TwoLevelScale scale = ScaleMemberStatistic(member_gains, which, 2);
  if (scale.members.empty()) return;
  for (const MemberScale& m : scale.members) {
    cal->add_dynamics_member(static_cast<int>(m.member));
    cal->add_dynamics_mean(m.mean);
    cal->add_dynamics_stddev(m.stddev);
  }
  cal->set_dynamics_clip_mean(scale.clip_mean);
  cal->set_dynamics_clip_stddev(scale.clip_stddev);
}
}  // namespace

Status SetTrainingThreshold(const TrainingData& data, double quantile, v1::ModelBundle* bundle) {
  // First fit the tempo model and calibrate natmo's extra scores on the training clips,
  // then set the threshold on the combined score they produce.
  bundle->clear_calibration();
  std::vector<const FeatureSequence*> clips;
  for (const auto& clip : data.clips) clips.push_back(&clip.features);
  NATMO_ASSIGN_OR_RETURN(const TempoModel tempo_model,
                         FitTempoModel(clips, kTempoClusters, bundle->provenance().seed() * 7919 + 17));
  std::vector<int> joints;
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (data.present[c]) joints.push_back(c);
  CoordinationModel coordination;
  if (auto fitted = FitCoordinationModel(clips, tempo_model, joints, kCoordinationWindowFrames); fitted.ok()) {
    coordination = std::move(fitted).value();
  } else if (fitted.status().code() == StatusCode::kInvalidArgument) {
    spdlog::warn("no coordination test in this model: {}", fitted.status().message());
    joints.clear();
  } else {
    return fitted.status();
  }
  NATMO_ASSIGN_OR_RETURN(auto plain, BuildEnsemble(*bundle, bundle->name()));
  // Each calibration clip is scored once; only the summary depends on the calibration.
  std::vector<SequenceScore> sequences;
  std::vector<double> windows, tempos, smoothness;
  std::vector<Burst> bursts;
  std::vector<Pop> pops;
  std::vector<std::vector<double>> member_dips;  // per clip, per member (+inf: member off)
  std::vector<std::vector<double>> member_gains;  // per clip, per member: lowest dynamics gain (+inf: none)
  // Per calibration clip, each joint's worst window: the joints' spreads come from all
  // clips, then each clip's statistic from its own windows (no second pass).
  std::vector<CoordinationAccumulator::Worst> worst_windows;
  const auto& calibration = data.CalibrationClips();
  for (const auto& clip : calibration) {
    NATMO_ASSIGN_OR_RETURN(SequenceScore s, ScoreFeatures(*plain, clip.features));
    ClipStatisticsAccumulator accumulated(&tempo_model, &coordination);  // one pose-cluster search serves both
    accumulated.Add(clip.features);
    worst_windows.push_back(accumulated.coordination().WorstWindows());
    sequences.push_back(s);
    const ClipScore summary = Summarize(*plain, std::move(s), clip.features.splits, {});
    windows.push_back(summary.window_score);
    member_dips.push_back(summary.member_dip);
    member_gains.push_back(summary.member_gain);
    tempos.push_back(accumulated.tempo().Statistic());
    smoothness.push_back(accumulated.tempo().Smoothness());
    bursts.push_back(accumulated.burst().Get());
    Pop pop = accumulated.pop().Get();
    pop.KeepLarger(clip.source_pop);
    pops.push_back(pop);
  }
  for (size_t j = 0; j < joints.size(); ++j) {
    std::vector<double> offsets, energies;
    for (const auto& w : worst_windows)
      if (j < w.offset.size()) offsets.push_back(w.offset[j]), energies.push_back(w.energy[j]);  // none without frames
    double sd = 0;
    coordination.joints[j].max_mean = TrimmedMeanStd(offsets, 0.05, &sd);
    coordination.joints[j].max_stddev = std::max(sd, 1e-6);
    coordination.joints[j].energy_mean = TrimmedMeanStd(energies, 0.05, &sd);
    coordination.joints[j].energy_stddev = std::max(sd, 1e-6);
  }
  // The clip statistics are measured as this natmo scores them: with the perceptual floor.
  coordination.visible_residual_deg = CoordinationModel::kVisibleResidualDeg;
  std::vector<ClipStatistics> stats(calibration.size());
  std::vector<double> coordinations;
  for (size_t i = 0; i < calibration.size(); ++i) {
    stats[i].tempo = tempos[i];
    stats[i].smoothness = smoothness[i];
    stats[i].burst = bursts[i];
    stats[i].pop = pops[i];
    if (coordination.empty() || worst_windows[i].offset.empty()) continue;
    int slot = -1;
    stats[i].coordination = coordination.ClipStatistic(worst_windows[i], &slot, &stats[i].coordination_frame);
    if (slot >= 0) stats[i].coordination_joint = coordination.joints[slot].canonical;
    coordinations.push_back(stats[i].coordination);
  }
  double wsd = 0, tsd = 0, csd = 0, ssd = 0;
  auto* cal = bundle->mutable_calibration();
  cal->set_window_mean(TrimmedMeanStd(windows, 0.05, &wsd));
  cal->set_window_stddev(std::max(wsd, 1e-6));
  cal->set_tempo_mean(TrimmedMeanStd(tempos, 0.05, &tsd));
  cal->set_tempo_stddev(std::max(tsd, 1e-6));
  cal->set_smoothness_mean(TrimmedMeanStd(smoothness, 0.05, &ssd));
  cal->set_smoothness_stddev(std::max(ssd, 1e-6));
  // Dips are in units of a member's window spread. A member no calibration clip scored
  // (inactive) keeps a neutral entry; it never dips.
  std::vector<size_t> every_member(plain->members().size());
  std::iota(every_member.begin(), every_member.end(), size_t{0});
  const TwoLevelScale dip = ScaleMemberStatistic(member_dips, every_member, 1);
  std::vector<double> dip_mean(every_member.size(), 0.0), dip_stddev(every_member.size(), 1.0);
  for (const MemberScale& m : dip.members) dip_mean[m.member] = m.mean, dip_stddev[m.member] = m.stddev;
  for (size_t i = 0; i < every_member.size(); ++i) cal->add_dip_mean(dip_mean[i]), cal->add_dip_stddev(dip_stddev[i]);
  cal->set_dip_clip_mean(dip.clip_mean);
  cal->set_dip_clip_stddev(dip.clip_stddev);
  CalibrateDynamicsTest(*plain, member_gains, cal);
  // A share of joints: a spread under 0.05 (one joint in 18 is 0.056) would make one more
  // joint over its level a verdict.
  std::vector<double> burst_statistics;
  for (const Burst& b : bursts) burst_statistics.push_back(b.statistic);
  double bsd = 0;
  cal->set_burst_mean(TrimmedMeanStd(burst_statistics, 0.05, &bsd));
  cal->set_burst_stddev(std::max(bsd, 0.05));
  // Each joint's pops on the calibration clips, then the clip statistic from them.
  PopModel pop_model;
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    std::vector<double> excess;
    for (const Pop& p : pops) excess.push_back(PopModel::Scale(p.joints[j].excess_deg));
    double sd = 0;
    pop_model.joint_mean.push_back(TrimmedMeanStd(excess, 0.05, &sd));
    pop_model.joint_stddev.push_back(std::max(sd, PopModel::kMinJointSpread));
  }
  std::vector<double> pop_statistics;
  for (const Pop& p : pops) {
    int joint = -1;
    pop_statistics.push_back(pop_model.JointStatistic(p, &joint));
  }
  double psd = 0;
  for (int j = 0; j < kNumCanonicalJoints; ++j) {
    cal->add_pop_joint_mean(pop_model.joint_mean[j]);
    cal->add_pop_joint_stddev(pop_model.joint_stddev[j]);
  }
  cal->set_pop_clip_mean(TrimmedMeanStd(pop_statistics, 0.05, &psd));
  cal->set_pop_clip_stddev(std::max(psd, PopModel::kMinClipSpread));
  cal->set_pop_source_rate(true);
  TempoModelToProto(tempo_model, cal->mutable_tempo_model());
  if (!coordination.empty()) {
    cal->set_coordination_mean(TrimmedMeanStd(coordinations, 0.05, &csd));
    // The statistic is itself a joint window's z (unit spread per joint): floored at half
    // of one, so calibration clips that the perceptual floor leaves all at 0 (a clean
    // database) do not make any visible window a z of millions. Real data: 0.91-1.16.
    cal->set_coordination_stddev(std::max(csd, 0.5));
    CoordinationModelToProto(coordination, cal->mutable_coordination_model());
  }
  NATMO_ASSIGN_OR_RETURN(auto ensemble, BuildEnsemble(*bundle, bundle->name()));
  std::vector<double> scores;
  for (size_t i = 0; i < calibration.size(); ++i)
    scores.push_back(Summarize(*ensemble, std::move(sequences[i]), calibration[i].features.splits, stats[i]).score);
  std::sort(scores.begin(), scores.end());
  const size_t at = std::min(scores.size() - 1, static_cast<size_t>(quantile * static_cast<double>(scores.size())));
  bundle->set_threshold(scores[at]);
  bundle->set_threshold_source(fmt::format("training-quantile:{}", quantile));
  return Status::Ok();
}

Status CheckTrainedOn(const std::vector<v1::ModelBundle>& bundles, const TrainingData& data, const std::string& what) {
  for (size_t i = 0; i < bundles.size(); ++i) {
    const auto& b = bundles[i];
    const std::string which = what + " " + std::to_string(i) + " (" + b.name() + ")";
    if (b.provenance().data_digest() != data.digest)
      return FailedPrecondition(which + " was trained on other data than --data (digest): its members' "
                                "normalizations are not comparable");
    if (b.profile_name() != data.profile.name)
      return FailedPrecondition(which + " uses profile '" + b.profile_name() + "', --data '" + data.profile.name + "'");
    if (b.provenance().calibration_files() != static_cast<int>(data.calibration.size()))
      return FailedPrecondition(which + " held out " + std::to_string(b.provenance().calibration_files()) +
                                " calibration clips, this run holds out " + std::to_string(data.calibration.size()) +
                                " (give the same --calibration-fraction)");
  }
  return Status::Ok();
}

Result<v1::ModelBundle> RecalibrationBase(const v1::ModelBundle& model, const TrainingData& data) {
  NATMO_RETURN_IF_ERROR(CheckTrainedOn({model}, data, "model file"));
  if (model.threshold_source().find("refit:") != std::string::npos)
    return FailedPrecondition("model file (" + model.name() +
                              ") was refit on every clip, its calibration clips included: none is left unseen to "
                              "recalibrate on; retrain it");
  v1::ModelBundle out = model;
  out.clear_calibration();
  out.clear_threshold();
  out.clear_threshold_source();
  return out;
}

Result<v1::ModelBundle> CombineBundles(const std::vector<v1::ModelBundle>& bundles, const TrainingData& data) {
  if (bundles.size() < 2) return InvalidArgument("combine needs at least two model files");
  NATMO_RETURN_IF_ERROR(CheckTrainedOn(bundles, data, "model file"));
  v1::ModelBundle out = bundles[0];
  out.clear_members();
  out.clear_calibration();
  out.clear_threshold();
  out.clear_threshold_source();
  std::vector<std::string> methods, names;
  std::set<std::string> member_names;
  std::set<std::pair<std::string, int>> family_groups;
  double wall = 0;
  for (size_t i = 0; i < bundles.size(); ++i) {
    const auto& b = bundles[i];
    const auto& p = b.provenance();
    if (std::find(methods.begin(), methods.end(), b.method()) == methods.end()) methods.push_back(b.method());
    names.push_back(b.name());
    for (v1::Member m : b.members()) {
      // The same family's model of the same group twice adds nothing but a duplicate vote.
      if (!family_groups.emplace(b.method(), m.group_id()).second)
        return InvalidArgument("member " + m.group_name() + " of family " + b.method() +
                               " is in two of the model files: combine different families or shapes");
      if (member_names.count(m.group_name())) m.set_group_name(b.method() + ":" + m.group_name());
      member_names.insert(m.group_name());
      *out.add_members() = std::move(m);
    }
    wall += p.wall_seconds();
  }
  std::string method, name;
  for (const auto& m : methods) method += (method.empty() ? "" : "+") + m;
  for (const auto& n : names) name += (name.empty() ? "" : "+") + n;
  out.set_method(method);
  out.set_name(name);
  out.set_ensemble(true);
  out.mutable_provenance()->set_wall_seconds(wall);
  return out;
}

Result<v1::ModelBundle> MergeMemberBundles(const std::vector<v1::ModelBundle>& parts, const TrainingData& data) {
  if (parts.empty()) return InvalidArgument("merge needs member files");
  NATMO_RETURN_IF_ERROR(CheckTrainedOn(parts, data, "member file"));
  v1::ModelBundle out = parts[0];
  out.clear_members();
  std::map<int, v1::Member> by_id;
  double wall = 0;
  for (size_t i = 0; i < parts.size(); ++i) {
    const auto& p = parts[i];
    if (p.method() != out.method() || p.provenance().seed() != out.provenance().seed() || p.ensemble() != out.ensemble())
      return FailedPrecondition("member file " + std::to_string(i) + " was trained with another method, seed or "
                                "ensemble shape than member file 0");
    for (const auto& m : p.members()) {
      if (!by_id.emplace(m.group_id(), m).second)
        return InvalidArgument("member " + m.group_name() + " appears in two member files");
    }
    wall = std::max(wall, p.provenance().wall_seconds());
  }
  TrainOptions o;
  o.ensemble = out.ensemble();
  for (int id : MemberIds(o)) {
    auto it = by_id.find(id);
    if (it == by_id.end()) return NotFound("member " + MemberName(id) + " is missing from the member files");
    *out.add_members() = it->second;
  }
  out.mutable_provenance()->set_wall_seconds(wall);
  out.clear_threshold();
  out.clear_threshold_source();
  return out;
}

}  // namespace natmo
