// The offline trainer: loads natural motion, extracts features, fits every ensemble
// member (in parallel, checkpointed, resumable) and assembles a model bundle.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/features/features.h"
#include "core/features/pop.h"
#include "core/motion/motion_file.h"
#include "core/motion/profile.h"
#include "core/train/fit_common.h"
#include "natmo/v1/model_bundle.pb.h"

namespace natmo {

struct TrainingClip {
  std::string path;
  FeatureSequence features;
  // Who performed it, as far as the file tells: a digest of the skeleton's joint names and
  // bone geometry. A capture studio calibrates one skeleton per performer, so clips on the
  // same skeleton are one performer's (CMU: one subject's .asf, whatever its folder).
  std::string performer;
  // Which database it comes from, as far as its rig tells (the mapping's convention or
  // profile: "cmu-asf", "bandai-namco"): calibration clips are chosen within each.
  std::string database;
  // The pop test at the file's own rate when it is faster than 30 Hz (SourceRatePop): the
  // features keep only 30-Hz frames, and the calibration needs the pops of the rest.
  Pop source_pop;
};

struct TrainingData {
  // The --profile given (its name and text go into the bundle), else a record naming the
  // rigs' convention ("cmu-asf", "bandai-namco", ...): clips of any rig are retargeted onto
  // the canonical body either way.
  SkeletonProfile profile;
  // Canonical joints every clip's rig has: members reading another are not trained.
  std::array<bool, kNumCanonicalJoints> present{};
  std::vector<TrainingClip> clips;  // the models are fitted to these
  // Natural clips held out of fitting: the normalization, the calibration of natmo's
  // extra scores and the threshold come from them, so that a natural clip the models
  // have not seen scores near 0 (in-sample statistics flatter the overfitted members,
  // which then dominate the min rule). Empty: those come from `clips`, the paper's way.
  std::vector<TrainingClip> calibration;
  // Distinct performers among `clips` and among `calibration` (TrainingClip::performer);
  // calibration_by_performer: the hold-out took whole performers.
  int performers = 0;
  int calibration_performers = 0;
  bool calibration_by_performer = false;
  int64_t calibration_frames = 0;
  const std::vector<TrainingClip>& CalibrationClips() const { return calibration.empty() ? clips : calibration; }
  std::vector<std::string> roots;
  std::string digest;  // SHA-256 over (relative path, bytes) of every file, in order
  int64_t frames = 0;  // at the feature rate, of `clips`
  int pieces = 0;
  // Every piece of every clip, for fitting.
  std::vector<const FeaturePiece*> AllPieces() const;
};

struct LoadOptions {
  std::string profile;  // name or file: overrides automatic joint mapping; empty = automatic
  MotionFileOptions motion;
  int threads = 2;
  // Files that fail to parse are an error (default) or skipped with a warning.
  bool skip_bad_files = false;
  // Fraction held out as TrainingData::calibration: of the frames when whole performers are
  // held out, which happens when the data has at least kMinPerformersToHoldOut of them, of
  // the files otherwise. With whole performers the threshold then
  // comes from people the models never saw, as a user's capture will be (holding out single
  // takes of a performer whose other takes train sets it from scores that flatter the
  // model). Else single files. Chosen by a hash of the performer digest or the file name
  // (the same choice whatever the roots' location or thread count). Applies only from
  // kMinClipsToHoldOut clips; 0 = none. Chosen within each database (rig convention) of at
  // least kMinClipsToHoldOutOfDatabase clips, so that a model of several databases fits and
  // calibrates on each.
  double calibration_fraction = 0.2;
};
constexpr int kMinClipsToHoldOut = 100;  // so that at least 20 are held out
constexpr int kMinClipsToHoldOutOfDatabase = 20;  // one database of several (CMU's 62 takes)
constexpr int kMinPerformersToHoldOut = 5;

// Reads every motion file under `roots` (recursive, sorted), each retargeted onto the
// canonical body.
Result<TrainingData> LoadTrainingData(const std::vector<std::string>& roots, const LoadOptions& options);

struct TrainOptions {
  std::string method = "hmm";  // nb | mog | hmm | slds
  bool ensemble = true;
  int states = 0;      // override (0 = the paper's: HMM 180 full body / 60 others, SLDS 50 / 5)
  int components = 0;  // MoG override (0 = 500)
  int buckets = 300;   // naive Bayes
  int threads = 2;
  uint64_t seed = 1;
  FitOptions fit;
  // PCA on standardized features (natmo's default) or on raw ones (the paper's literal setup).
  bool standardize_pca = true;
  // Feature noise (standard deviation, feature units: ~0.3 degrees of rotation) every state
  // and component must allow; 0 disables.
  double feature_noise = 0.003;
  double trim_fraction = 0.05;  // of each tail, for the normalization statistics
  // Per-frame (time-localized) scores: the trailing mean over this many frames (0.1 s at
  // 30 Hz). Short, so that a 1-3 frame pop or a bad blend is not averaged away: on the
  // Bandai split, 30 -> 10 -> 5 -> 3 frames took the HMM ensemble's AUC 0.760 -> 0.792 ->
  // 0.839 -> 0.853 (bad transitions 0.34 -> 0.86, glitches 0.57 -> 0.91; docs/RESULTS.md).
  int window_frames = 3;
  std::string checkpoint_dir;   // finished members are saved here and reused on restart
  std::string name;             // bundle name (default "<profile>-<method>-<ensemble|single>")
  int64_t version = 0;          // bundle version (default: UTC seconds of training start)
  std::string command_line;
  std::string data_description;
  // Each member's normalization from the fitted clips' scores (the paper's way) even when
  // calibration clips are held out; those then set only the threshold and the extra scores.
  bool normalize_members_on_training = false;  // what the data is, for the provenance ("all shared CMU takes: ...")
};

// Member ids: 0..25 are FeatureGroups(); -1 is the single full-feature model.
std::vector<int> MemberIds(const TrainOptions& options);
// Number of states/components the member uses.
int MemberSize(const TrainOptions& options, int member_id);

// Fits one member: column selection, PCA (HMM, SLDS), the model, normalization.
Result<v1::Member> TrainMember(const TrainingData& data, int member_id, const TrainOptions& options);

// Trains every member (parallel over options.threads, checkpointed) and assembles the bundle.
Result<v1::ModelBundle> TrainBundle(const TrainingData& data, const TrainOptions& options);

// What merge and combine both need before recalibrating on `data`: every file was
// trained on `data` itself (its digest), with the same profile and calibration hold-out,
// so their members' normalizations are comparable and the calibration clips are unseen.
// FAILED_PRECONDITION naming the file (`what` and its index) and what differs.
Status CheckTrainedOn(const std::vector<v1::ModelBundle>& bundles, const TrainingData& data, const std::string& what);

// Assembles a bundle from members trained separately (e.g. one per cluster pod) on
// `data` (CheckTrainedOn), all with the same method and seed.
Result<v1::ModelBundle> MergeMemberBundles(const std::vector<v1::ModelBundle>& parts, const TrainingData& data);

// One ensemble from whole bundles of different families or shapes trained on `data`
// (CheckTrainedOn; e.g. the single SLDS model beside the 26 HMM members): the members
// side by side under the paper's min rule, each keeping its own normalization; a name
// two bundles share gets its family in front ("slds:all"). The caller recalibrates
// (SetTrainingThreshold): the windowed, tempo, coordination and smoothness scores and
// the threshold belong to the combination. method is the families joined by "+".
Result<v1::ModelBundle> CombineBundles(const std::vector<v1::ModelBundle>& bundles, const TrainingData& data);

// A model's members ready to be recalibrated on `data` (SetTrainingThreshold) by this
// natmo's clip statistics: it was trained on `data` (CheckTrainedOn), and its calibration
// clips were held out of its members (a model refit on all clips has none left unseen:
// FAILED_PRECONDITION). The calibration and threshold are cleared.
Result<v1::ModelBundle> RecalibrationBase(const v1::ModelBundle& model, const TrainingData& data);

// The members refit on every clip, the held-out calibration clips included, each
// normalized on its own fitted clips' scores, and `calibrated`'s threshold and extra-score
// calibration kept: `calibrated` was trained with normalize_members_on_training on
// `data`'s fitted clips, so its threshold says how far below its training distribution a
// performer it never saw falls, in the same units the refit members score in. What the
// default model does (scripts/train-default-model): no performer is left out of the
// models, and the threshold is still set on people the models had not seen.
Result<v1::ModelBundle> RefitOnAllClips(TrainingData data, const TrainOptions& o, const v1::ModelBundle& calibrated);

// Bundle header fields (everything but members and their provenance) for this run.
v1::ModelBundle BundleSkeleton(const TrainingData& data, const TrainOptions& options);

// Pose clusters of the tempo model (core/features/tempo.h). On the Bandai split, 64
// clusters separated half-speed clips from natural ones with AUC 0.98 (one global
// distribution of the same statistic: 0.91).
constexpr int kTempoClusters = 64;
// Window (30 Hz frames) of the coordination statistic. An edit lasts 0.8-2 s, and half a
// second fits inside its raised-cosine peak: against 30 frames, edited 0.71 -> 0.78 and
// 0.80 -> 0.88 at the EER threshold on the two Bandai splits (docs/RESULTS.md).
constexpr int kCoordinationWindowFrames = 15;

// Fits the tempo model, calibrates the windowed and tempo scores, and sets the decision
// threshold from a quantile of the training clips' ensemble scores (used until an
// evaluation sets the EER threshold).
Status SetTrainingThreshold(const TrainingData& data, double quantile, v1::ModelBundle* bundle);

// Eigen sizes its matrix products' blocks from the host's cache sizes, and the blocks
// decide the order of each product's sums: the same data and seed gave a default model
// with other last bits (PCA components 1e-14 apart) on a host with 32 KiB / 512 KiB
// caches than on one with 48 KiB / 1.25 MiB. A model file is compared bit for bit
// (default_model_reproducible), so the offline job fixes the sizes Eigen assumes, for
// every thread, before it starts any: 48 KiB / 1.25 MiB / 32 MiB, the hosts the committed
// default model came from. Scoring keeps the host's own (its bits are not compared
// across hosts).
void FixEigenBlockingForReproducibleModels();

}  // namespace natmo
