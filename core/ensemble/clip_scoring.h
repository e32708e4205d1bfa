// Scoring a whole clip or a stream of frames against one ensemble: what the daemon,
// the offline CLI and the evaluator all call. The stream keeps its state in a
// caller-owned StreamScorer and reuses the offline functions for its summary, so a
// streamed clip and the same clip scored at once agree.
#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "core/common/fork_join.h"
#include "core/common/status.h"
#include "core/ensemble/ensemble.h"
#include "core/features/features.h"
#include "core/features/burst.h"
#include "core/features/pop.h"
#include "core/features/tempo.h"
#include "core/motion/motion.h"

namespace natmo {

struct ClipScore {
  // The verdict's score: min(sequence, window_z, tempo_z, coordination_z, smoothness_z,
  // dip_z, splice_z, pop_z) when the ensemble is calibrated, else the paper's sequence score.
  double score = 0.0;
  double window_z = 0.0;              // window_score as a z-score of training clips (calibrated only)
  double tempo = 0.0;                 // TempoAccumulator statistic (0 without a tempo model)
  double tempo_z = 0.0;               // -|tempo - mean| / stddev (with a tempo model only; the fast
                                      // side only with visible jitter, as smoothness's rough side)
  double coordination = 0.0;          // CoordinationAccumulator statistic (0 without the model)
  double coordination_z = 0.0;        // -(coordination - mean) / stddev (with the model only)
  int coordination_joint = -1;        // canonical joint of the worst coordination window
  int coordination_frame = -1;        // its first frame (30 Hz)
  double smoothness = 0.0;            // TempoAccumulator::Smoothness
  double smoothness_z = 0.0;          // -|smoothness - mean| / stddev (calibrated models only)
  // The dip test. A member's dip is how far its worst window falls below the clip's own
  // level (the member's mean log-likelihood per frame over the whole clip), in units of its
  // window spread: a glitch, a pop or a bad splice lowers a few windows of a clip that is
  // otherwise likely; a performer or activity the model knows less lowers the whole clip,
  // and the level with it. dip_z is the lowest z over members against the calibration
  // clips' dips (models with the test only). dip_member names the place: the joint or
  // limb member that dips deepest (a full-body member reads every joint), flagged when
  // dip_z is under the threshold; dip_frame is where its worst window ends.
  std::vector<double> member_dip;     // per member (+inf: member off)
  double dip_z = 0.0;
  int dip_member = -1;
  int dip_frame = -1;
  // The splice test. burst is BurstAccumulator's statistic (how much of the body
  // accelerates at once, against the clip's own levels), burst_z its z-score against the
  // calibration clips; splice_z = (burst_z + dip_z) / sqrt(2) joins the verdict: a burst the
  // models also find unlikely. Alone, a kick's or a landing's burst would read as a splice
  // (the CMU test set's natural martial arts), and a dip as one too often on a performer
  // the models know less. burst_frame and burst_joint say where (models with the test only).
  double burst = 0.0;
  double burst_z = 0.0;
  double splice_z = 0.0;
  int burst_frame = -1;
  int burst_joint = -1;
  // The pop test (core/features/pop.h): each joint's largest pop (one segment's path over
  // 1-5 frames beyond the chord its neighbours allow) as a z-score of the same joint's on
  // the calibration clips, the largest of them z-scored against the calibration clips'
  // (pop_z; 0 or more when no pop reaches PopModel::kVisiblePopDeg). pop is that joint's
  // pop in degrees; pop_joint, pop_frame and pop_frames say where (the span's canonical
  // joint, first frame and length). Models with the test only.
  double pop = 0.0;
  double pop_z = 0.0;
  int pop_joint = -1;
  int pop_frame = -1;
  int pop_frames = 0;
  // The dynamics test: each tested member's lowest dynamics gain on one frame
  // (SequenceModel::LogLikelihoodAndGain: how much worse the frame is predicted from its
  // past than from the model's poses alone), as a z-score of the member's on the
  // calibration clips; the lowest of them z-scored against the calibration clips'
  // (dynamics_z). A splice, a glitch or a pop sends the filter to states the next frame is
  // not in; a new pose that follows from the last does not. dynamics_member names the
  // member (limbs before the whole body), dynamics_frame the frame. Models with the test only.
  std::vector<double> member_gain;  // per member: its lowest gain (+inf: off or no gain)
  double dynamics_z = 0.0;
  int dynamics_member = -1;
  int dynamics_frame = -1;
  // What looks wrong, in one place: the statistic whose z decided the verdict's score
  // ("sequence", "window", "tempo", "coordination", "smoothness", "dip", "splice", "pop",
  // "dynamics"), the
  // joint or limb it names (a member's name, or a canonical joint's) and the frame (30 Hz;
  // -1 for tempo and smoothness, whole-clip statistics). Members that read a joint or a
  // limb are named before full-body ones: "all" says nothing a user can act on. A model
  // without such members (a single full-feature model) names the joint that bursts at
  // the same moment, when one does. Calibrated models only.
  std::string decided_by;
  std::string place;
  int place_frame = -1;
  SequenceScore sequence;             // the paper's min rule (sequence.score), per member, per frame
  Eigen::MatrixXd windowed;           // T x members trailing-window normalized scores
  std::vector<double> frame_score;    // per frame: min over members of `windowed`
  std::vector<int> frame_worst;       // member index of that minimum
  std::vector<double> running_score;  // per frame: the sequence score of frames 0..t
  double window_score = 0.0;          // min of frame_score past the start-up windows (short glitches)
  // The frame_score below which a frame's window alone makes the clip unnatural (window_z
  // under the threshold); the threshold itself for an uncalibrated ensemble.
  double frame_threshold = 0.0;
  std::vector<int> flagged;           // members below the threshold, worst first
  std::vector<int> splits;
  std::vector<std::string> warnings;
  bool natural(const Ensemble& e) const { return score >= e.info().threshold; }
  // False for members that were off for this clip: inactive in the model, or reading a
  // joint the clip's rig lacks (their normalized score is +inf).
  bool member_scored(size_t i) const { return std::isfinite(sequence.members[i].normalized); }
};

// The clip's window score leaves out each piece's start-up windows: those ending before
// kStartupFrames + window - 1 frames past the clip's start or a hemisphere split (where
// every filter restarts). Every member scores a piece's first frames under start-up
// densities (an HMM's initial distribution, an SLDS's first-frame Gaussian and its second
// frame predicted at rest), so a natural clip cut out of moving motion had its worst
// window there: on the Bandai splits, EER 0.083 -> 0.074 and 0.043 -> 0.037 (docs/RESULTS.md).
// A clip with no other window keeps the minimum over all of them.
constexpr int kStartupFrames = 2;
// `piece_start`: the clip's start or the latest split at or before frame t; `window`: the
// ensemble's largest trailing window (LargestWindow).
inline bool CountsTowardWindowScore(int t, int piece_start, int window) {
  return t >= piece_start + kStartupFrames + window - 1;
}
int LargestWindow(const Ensemble& ensemble);
// Where frame t's piece starts: the latest of `splits` (ascending) at or before t, else 0.
// Later splits may follow (a stream's frames wait in a batch after a later one split).
int PieceStart(const std::vector<int>& splits, int t);

// The window score as frame scores arrive, offline and streamed alike: the minimum over
// the frames CountsTowardWindowScore admits, or over all of them when it admits none.
class WindowScoreMinimum {
 public:
  explicit WindowScoreMinimum(int window) : window_(window) {}
  void Add(int t, int piece_start, double frame_score) {
    Add(t, CountsTowardWindowScore(t, piece_start, window_), frame_score);
  }
  // `counts`: CountsTowardWindowScore for frame t (one test serves every member's minimum).
  void Add(int t, bool counts, double frame_score) {
    if (frame_score < any_) any_ = frame_score, any_frame_ = t;
    if (counts && frame_score < counted_) counted_ = frame_score, counted_frame_ = t;
  }
  // Infinite before any frame.
  double Get() const { return std::isfinite(counted_) ? counted_ : any_; }
  // The frame of that minimum (-1 before any frame).
  int frame() const { return std::isfinite(counted_) ? counted_frame_ : any_frame_; }

 private:
  int window_;
  double counted_ = std::numeric_limits<double>::infinity(), any_ = std::numeric_limits<double>::infinity();
  int counted_frame_ = -1, any_frame_ = -1;
};

// The window score (over frame scores) and each member's deepest window, as frames arrive:
// what a clip's summary needs of its windows, offline and streamed alike.
class WindowMinima {
 public:
  WindowMinima(int window, size_t members)
      : window_(window),
        frame_(window),
        members_(members, WindowScoreMinimum(window)),
        lowest_gain_(members, std::numeric_limits<double>::infinity()),
        gain_frame_(members, -1) {}
  // Whether frame t counts (CountsTowardWindowScore): asked once a frame, for every member.
  bool Counts(int t, int piece_start) const { return CountsTowardWindowScore(t, piece_start, window_); }
  void AddFrame(int t, bool counts, double frame_score) { frame_.Add(t, counts, frame_score); }
  void AddMember(size_t i, int t, bool counts, double window) { members_[i].Add(t, counts, window); }
  double window_score() const { return frame_.Get(); }
  const WindowScoreMinimum& member(size_t i) const { return members_[i]; }
  size_t members() const { return members_.size(); }
  // The dynamics test's minima: member i's lowest gain over frames past its piece's
  // start-up (GainCounts: a filter that restarted has no past to predict from) and where.
  static bool GainCounts(int t, int piece_start) { return t >= piece_start + kStartupFrames; }
  void AddGain(size_t i, int t, bool counts, double gain) {
    if (counts && std::isfinite(gain) && gain < lowest_gain_[i]) lowest_gain_[i] = gain, gain_frame_[i] = t;
  }
  double lowest_gain(size_t i) const { return lowest_gain_[i]; }
  int gain_frame(size_t i) const { return gain_frame_[i]; }

 private:
  int window_;
  WindowScoreMinimum frame_;
  std::vector<WindowScoreMinimum> members_;
  std::vector<double> lowest_gain_;
  std::vector<int> gain_frame_;
};

// How a clip's rig reaches `ensemble`'s features: retargeted onto the canonical body
// (layout-2 models: any humanoid rig, mapped automatically or by `profile`), or bound by
// the profile a layout-1 model file carries (FAILED_PRECONDITION naming what the skeleton
// lacks). `motion` is the clip itself, for rigs whose rolls are estimated from it.
Result<Retargeter> BindRig(const Ensemble& ensemble, const Motion& motion, const SkeletonProfile* profile = nullptr);
// The same from a model's description (a ModelInfo's name, feature_layout and, for layout
// 1, its profile looked up by name): what clients and report pages use.
Result<Retargeter> BindRigForModel(std::string_view model_name, int feature_layout, const std::string& model_profile,
                                   const Motion& motion, const SkeletonProfile* profile = nullptr);

// A clip on the canonical body, ready to score: 30 Hz frames and which joints its rig has.
struct RiggedClip {
  std::vector<CanonicalFrame> frames;
  // The pop test at the clip's own rate (SourceRatePop; for models calibrated with it, and
  // clips faster than 30 Hz): what the 30-Hz frames no longer have.
  Pop source_pop;
  std::array<bool, kNumCanonicalJoints> present;
  std::vector<std::string> warnings;
  RiggedClip() { present.fill(true); }
};
// Binds, checks non-finite values (Retargeter::Frames), resamples to 30 Hz (and reads the
// pops of the frames in between, for a model that wants them).
Result<RiggedClip> PrepareMotion(const Ensemble& ensemble, const Motion& motion, const SkeletonProfile* profile = nullptr);

// `ensemble` as a rig that lacks some canonical joints is scored by: the members reading an
// absent joint off, and the clip statistics that read every joint (tempo, smoothness,
// coordination) off, each named in `warnings`. Null when every joint is present. The copy
// shares the members' models; its cost is their PCA matrices.
std::unique_ptr<Ensemble> ForAbsentJoints(const Ensemble& ensemble, const std::array<bool, kNumCanonicalJoints>& present,
                                          std::vector<std::string>* warnings);

// PrepareMotion, then ScoreRiggedClip.
Result<ClipScore> ScoreMotion(const Ensemble& ensemble, const Motion& motion, const CancelFn& cancel = {},
                              const SkeletonProfile* profile = nullptr);
// Scores a rigged clip (ForAbsentJoints where joints are absent); its warnings come along.
Result<ClipScore> ScoreRiggedClip(const Ensemble& ensemble, const RiggedClip& clip, const CancelFn& cancel = {});
// The same from canonical frames at 30 Hz with every joint present (`source_pop`: the
// pops of the clip at its own rate, RiggedClip::source_pop).
Result<ClipScore> ScoreCanonicalFrames(const Ensemble& ensemble, const std::vector<CanonicalFrame>& frames,
                                       const CancelFn& cancel = {}, const Pop& source_pop = Pop());
// The same from already extracted features (training, evaluation).
Result<ClipScore> ScoreCanonicalFramesFromFeatures(const Ensemble& ensemble, const FeatureSequence& features,
                                                   const CancelFn& cancel = {}, const Pop& source_pop = Pop());
// Whether `ensemble`'s pop test reads a clip at `rate` at its own rate too
// (PopModel::source_rate, and a clip faster than 30 Hz).
bool ReadsSourceRatePops(const Ensemble& ensemble, double rate);
// SourceRatePop of `frames` at `rate` when ReadsSourceRatePops, else no spans.
Pop SourceRatePopFor(const Ensemble& ensemble, const std::vector<CanonicalFrame>& frames, double rate);
// The clip-level statistics that are not ensemble members, gathered frame by frame.
struct ClipStatistics {
  double tempo = 0.0;
  double coordination = 0.0;
  int coordination_joint = -1;
  int coordination_frame = -1;
  double smoothness = 0.0;
  Burst burst;
  Pop pop;
};
class ClipStatisticsAccumulator {
 public:
  explicit ClipStatisticsAccumulator(const Ensemble& ensemble)
      : ClipStatisticsAccumulator(&ensemble.info().calibration.tempo, &ensemble.info().calibration.coordination) {}
  // With models not (yet) in an ensemble: the trainer calibrating them.
  ClipStatisticsAccumulator(const TempoModel* clusters, const CoordinationModel* coordination)
      : clusters_(clusters), tempo_(clusters_), coordination_(coordination, clusters_) {}
  void Add(const FeatureRow& row) {
    // Both statistics condition on the pose cluster: found once per frame.
    const int k = clusters_->empty() ? 0 : clusters_->Nearest(row);
    tempo_.Add(row, k);
    coordination_.Add(row, k);
    burst_.Add(row);
    pop_.Add(row);
  }
  void Add(const FeatureSequence& seq);
  ClipStatistics Get() const;
  const TempoAccumulator& tempo() const { return tempo_; }
  const CoordinationAccumulator& coordination() const { return coordination_; }
  const BurstAccumulator& burst() const { return burst_; }
  const PopAccumulator& pop() const { return pop_; }
  // What the clip statistics keep for every frame (the medians need them), in bytes, and
  // what the next frame adds.
  size_t history_bytes() const { return coordination_.history_bytes() + burst_.history_bytes(); }
  size_t history_next_frame_bytes() const {
    return coordination_.history_next_frame_bytes() + burst_.history_next_frame_bytes();
  }

 private:
  const TempoModel* clusters_;
  TempoAccumulator tempo_;
  CoordinationAccumulator coordination_;
  BurstAccumulator burst_;
  PopAccumulator pop_;
};

// Derives the per-frame, running, flagged and combined parts from a SequenceScore (with
// its frames x members log-likelihoods) and the clip's other statistics.
ClipScore Summarize(const Ensemble& ensemble, SequenceScore sequence, std::vector<int> splits,
                    const ClipStatistics& stats);
// The same without per-frame parts (windowed, frame_score, frame_worst, running_score
// stay empty), from the clip's window minima, which a stream keeps as it goes instead of
// every frame's log-likelihoods.
ClipScore SummarizeTotals(const Ensemble& ensemble, SequenceScore sequence, std::vector<int> splits,
                          const ClipStatistics& stats, const WindowMinima& windows);

class StreamBatch;

// Incremental scoring, one CanonicalFrame at a time at `input_rate` (resampled to 30 Hz
// on the fly). Not thread-safe; one per stream. Holds the ensemble alive.
class StreamScorer {
 public:
  struct FrameResult {
    int frame = 0;  // at 30 Hz
    double score = 0.0;
    int worst_member = -1;
    double running_score = 0.0;
    std::vector<double> member_scores;  // trailing-window normalized, per member (when kept)
  };

  // `member_scores`: fill FrameResult::member_scores (a vector per frame: a daemon keeps
  // them only for clients that asked for every member's per-frame scores).
  StreamScorer(std::shared_ptr<const Ensemble> ensemble, double input_rate, bool member_scores = true);
  // Adds one input frame; appends the results that became ready (usually one per 30 Hz frame).
  // With a `batch`, the members' work waits for batch->Run(), which appends the results.
  Status Push(const CanonicalFrame& frame, std::vector<FrameResult>* ready, StreamBatch* batch = nullptr);
  // No more frames: scores the last one.
  Status Finish(std::vector<FrameResult>* ready);
  // The whole-clip score of everything pushed (after Finish, and after the Run() of any
  // batch the frames went into), without per-frame parts: those were the stream's answers.
  Result<ClipScore> Summary() const;
  int frames_scored() const { return scored_; }
  const Ensemble& ensemble() const { return *ensemble_; }
  // What the stream keeps for every frame until its summary (the coordination residuals
  // and joint accelerations, which the clip's medians need), in bytes, and what its next
  // 30 Hz frame adds.
  size_t history_bytes() const { return stats_.history_bytes(); }
  size_t history_next_frame_bytes() const { return stats_.history_next_frame_bytes(); }

 private:
  friend class StreamBatch;
  // A 30 Hz frame whose features are known and whose members have yet to step.
  struct Pending {
    FeatureRow row;
    bool restart = false;  // a hemisphere crossing: every member's filter restarts first
    std::vector<FrameResult>* ready = nullptr;
  };
  // With a batch, the frame's members wait for batch->Run(); without, they step now.
  Status Resampled(const CanonicalFrame& f, std::vector<FrameResult>* ready, StreamBatch* batch);
  Status ScoreFrame(const CanonicalFrame* prev, const CanonicalFrame& cur, const CanonicalFrame* next,
                    std::vector<FrameResult>* ready, StreamBatch* batch);
  // Member i's log-likelihood of a pending frame (its filter advances) and its dynamics gain.
  double StepMember(size_t i, const Pending& p, double* gain);
  // Appends the frame's result from its members' log-likelihoods and dynamics gains.
  void Finalize(const Pending& p, const double* member_ll, const double* member_gain);

  std::shared_ptr<const Ensemble> ensemble_;
  double input_rate_;
  double step_;              // input frames per output frame
  double next_out_ = 0.0;    // next output time, in input-frame units
  long long in_count_ = 0;
  bool keep_member_scores_;
  CanonicalFrame last_in_;
  std::vector<CanonicalFrame> window_;  // up to 3 model-rate frames: t-1, t, t+1
  std::vector<std::unique_ptr<StreamState>> states_;
  std::vector<double> cumulative_;
  int scored_ = 0;
  int prepared_ = 0;  // frames whose features are known; > scored_ while a batch waits
  long long wave_ = 0;  // StreamBatch::Run's mark: the last wave this scorer's frame joined
  bool finished_ = false;
  std::vector<int> splits_;
  ClipStatisticsAccumulator stats_;
  // The input frames' pops, for a model whose pop test reads the source rate.
  std::optional<SourceRatePopAccumulator> source_pop_;
  // The last ll_rows_ frames' log-likelihoods (members per row, frame t in row t % ll_rows_):
  // the trailing windows read them, and the summary needs only their running minimum.
  int ll_rows_ = 1;
  std::vector<double> recent_ll_;
  WindowMinima windows_{1, 0};  // set to the ensemble's largest window and its members
  // Scratch, sized once.
  std::vector<Eigen::VectorXd> selected_, projected_;
  std::vector<double> member_ll_, member_gain_;
};

// Frames of many streams over one ensemble, scored together member by member: each
// member's parameters are read once per batch instead of once per frame, which is what a
// daemon answering hundreds of streams per message needs (StreamScoreMany). Results equal
// those of unbatched Push to rounding (HMM emissions are one product here, as offline):
// every member steps each stream's frames in their order. A StreamScorer with frames in a
// batch must outlive the batch's Run().
class StreamBatch {
 public:
  // `expected_frames`: room reserved for that many queued frames (a daemon knows a
  // message's size before it reads the frames).
  explicit StreamBatch(std::shared_ptr<const Ensemble> ensemble, size_t expected_frames = 0)
      : ensemble_(std::move(ensemble)) {
    entries_.reserve(expected_frames);
  }
  const Ensemble* ensemble() const { return ensemble_.get(); }
  size_t size() const { return entries_.size(); }
  // Steps every member over the queued frames and appends their results; empties the batch.
  // With a `pool`, a batch of kParallelEntries frames or more has its members stepped on
  // the pool's threads too (the same results, sooner).
  void Run(ForkJoinPool* pool = nullptr);
  // Below this many frames a batch runs on the caller alone: handing members to another
  // thread costs a wake-up (on this VM ~0.1 core at a thousand messages a second, some
  // 100 us each), more than a few frames' members.
  static constexpr size_t kParallelEntries = 8;

 private:
  friend class StreamScorer;
  struct Entry {
    StreamScorer* scorer;
    StreamScorer::Pending pending;
  };
  // Member i's steps over every wave (wave_end: each wave's end in entries_), into its
  // column of entry_ll and entry_gain (entries x members).
  void StepMember(size_t i, double* entry_ll, double* entry_gain, const std::vector<size_t>& wave_end);

  std::shared_ptr<const Ensemble> ensemble_;
  std::vector<Entry> entries_;
};

}  // namespace natmo
