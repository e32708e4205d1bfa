// StreamBatch (core/ensemble/clip_scoring.h): frames of many streams scored member by
// member give what each stream's own StreamScorer gives frame by frame (to rounding: the
// batch computes HMM emissions as one product, as offline scoring does), whatever the
// input rates, the number of frames per stream in a batch, or a hemisphere crossing that
// restarts every member's filter; misuse is refused, not miscounted; run again, or with
// its members on a pool's threads, a batch gives the same bits. The clip's window score
// leaves out each piece's start-up windows, streamed or offline.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/bundle/bundle_io.h"
#include "core/common/fork_join.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/resample.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"

namespace natmo {
namespace {

std::shared_ptr<const Ensemble> SmallEnsemble(const std::string& name, const std::string& method = "hmm") {
  natmo::testing::TempDir dir;
  auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(dir, "t", 4, 120, 11)}, LoadOptions{});
  EXPECT_TRUE(d.ok());
  TrainOptions o;
  o.method = method;
  o.states = 4;
  o.components = 4;
  o.fit.max_iterations = 3;
  auto b = TrainBundle(*d, o);
  EXPECT_TRUE(b.ok()) << b.status().ToString();
  return *BuildEnsemble(*b, name);
}

struct Stream {
  double rate;
  std::vector<CanonicalFrame> frames;
};

std::vector<Stream> Streams() {
  std::vector<Stream> out;
  const double rates[] = {30.0, 120.0, 60.0};
  for (int s = 0; s < 3; ++s) {
    const Motion m = natmo::testing::SyntheticWalk(40 + s, 90 + 25 * s, rates[s]);
    out.push_back({rates[s], natmo::testing::CanonicalFramesOf(m)});
  }
  // Stream 0 turns a joint through 180 degrees: its features cross the hemisphere, and
  // every member's filter restarts there.
  auto& f = out[0].frames;
  for (size_t t = 40; t < 50; ++t)
    f[t].local[5] = Eigen::Quaterniond(Eigen::AngleAxisd((170.0 + 2.0 * (t - 40)) * M_PI / 180, Eigen::Vector3d::UnitX()));
  return out;
}

// Equal to float rounding, 1e-6 of the value: a batch's HMM products (streams as rows,
// the transitions' sparse part added column by column) sum in another order than one
// stream's matrix-vector product, and the forward recursion runs in float. A batching
// mistake (a frame of another stream, a wave out of order, a missed restart) moves a
// score by far more.
void ExpectNear(double a, double b) { EXPECT_NEAR(a, b, 1e-6 * std::max(1.0, std::abs(b))); }

// `a` may leave out the member scores (a scorer told not to keep them).
void ExpectSameResult(const StreamScorer::FrameResult& a, const StreamScorer::FrameResult& b, bool with_members = true) {
  EXPECT_EQ(a.frame, b.frame);
  ExpectNear(a.score, b.score);
  EXPECT_EQ(a.worst_member, b.worst_member);
  ExpectNear(a.running_score, b.running_score);
  if (!with_members) {
    EXPECT_TRUE(a.member_scores.empty());
    return;
  }
  ASSERT_EQ(a.member_scores.size(), b.member_scores.size());
  for (size_t i = 0; i < a.member_scores.size(); ++i) ExpectNear(a.member_scores[i], b.member_scores[i]);
}

class StreamBatchFamilyTest : public ::testing::TestWithParam<std::string> {};

TEST_P(StreamBatchFamilyTest, BatchedStreamsScoreAsAlone) {
  const auto ensemble = SmallEnsemble("small", GetParam());
  const auto streams = Streams();
  std::vector<std::vector<StreamScorer::FrameResult>> alone(streams.size());
  std::vector<ClipScore> alone_summary;
  for (size_t s = 0; s < streams.size(); ++s) {
    StreamScorer scorer(ensemble, streams[s].rate);
    for (const auto& f : streams[s].frames) ASSERT_TRUE(scorer.Push(f, &alone[s]).ok());
    ASSERT_TRUE(scorer.Finish(&alone[s]).ok());
    alone_summary.push_back(*scorer.Summary());
  }
  EXPECT_FALSE(alone_summary[0].sequence.frames == 0);
  ASSERT_FALSE(alone_summary[0].splits.empty());  // the crossing happened

  // The last stream keeps no member scores (as the daemon's streams that did not ask for
  // them); one batch serves every round: Run leaves it empty and ready for the next.
  const size_t lean = streams.size() - 1;
  std::vector<std::unique_ptr<StreamScorer>> scorers;
  for (size_t s = 0; s < streams.size(); ++s)
    scorers.push_back(std::make_unique<StreamScorer>(ensemble, streams[s].rate, s != lean));
  std::vector<std::vector<StreamScorer::FrameResult>> batched(streams.size());
  std::vector<size_t> next(streams.size(), 0);
  bool more = true;
  StreamBatch batch(ensemble);
  for (int round = 0; more; ++round) {
    more = false;
    for (size_t s = 0; s < streams.size(); ++s) {
      const size_t take = 1 + (round + s) % 3;  // 1 to 3 frames of each stream per batch
      for (size_t k = 0; k < take && next[s] < streams[s].frames.size(); ++k)
        ASSERT_TRUE(scorers[s]->Push(streams[s].frames[next[s]++], &batched[s], &batch).ok());
      more = more || next[s] < streams[s].frames.size();
    }
    if (round == 5) {
      ASSERT_GT(batch.size(), 0u);
      // Before Run: the stream cannot summarize, nor score alone past its queued frames.
      EXPECT_EQ(scorers[0]->Summary().status().code(), StatusCode::kFailedPrecondition);
      std::vector<StreamScorer::FrameResult> ignored;
      EXPECT_EQ(scorers[0]->Push(streams[0].frames[0], &ignored).code(), StatusCode::kFailedPrecondition);
      EXPECT_EQ(scorers[0]->Finish(&ignored).code(), StatusCode::kFailedPrecondition);
    }
    batch.Run();
    EXPECT_EQ(batch.size(), 0u);
  }
  for (size_t s = 0; s < streams.size(); ++s) {
    ASSERT_TRUE(scorers[s]->Finish(&batched[s]).ok());
    ASSERT_EQ(batched[s].size(), alone[s].size()) << s;
    for (size_t i = 0; i < alone[s].size(); ++i) ExpectSameResult(batched[s][i], alone[s][i], s != lean);
    auto summary = scorers[s]->Summary();
    ASSERT_TRUE(summary.ok()) << summary.status().ToString();
    ExpectNear(summary->score, alone_summary[s].score);
    EXPECT_EQ(summary->splits, alone_summary[s].splits);
  }
}

INSTANTIATE_TEST_SUITE_P(EveryFamily, StreamBatchFamilyTest, ::testing::Values("hmm", "slds", "mog", "nb"));

// With a pool, a batch's members step on several threads; each member's work is the
// same, so every result has the same bits as the batch run on one thread. Twelve streams
// (the three above, four times) put 12 to 36 frames in each batch, above the size at
// which Run hands members out, with several waves and the restart among them.
TEST(StreamBatchTest, MembersOnAPoolGiveTheSameBits) {
  const auto ensemble = SmallEnsemble("small");
  ASSERT_GE(ensemble->active_by_cost().size(), 20u);
  const auto streams = Streams();
  ForkJoinPool pool(1);
  auto run = [&](ForkJoinPool* p) {
    std::vector<std::unique_ptr<StreamScorer>> scorers;
    std::vector<std::vector<StreamScorer::FrameResult>> out(4 * streams.size());
    for (size_t s = 0; s < out.size(); ++s)
      scorers.push_back(std::make_unique<StreamScorer>(ensemble, streams[s % streams.size()].rate));
    std::vector<size_t> next(out.size(), 0);
    StreamBatch batch(ensemble);
    for (bool more = true; more;) {
      more = false;
      for (size_t s = 0; s < out.size(); ++s) {
        const auto& frames = streams[s % streams.size()].frames;
        for (size_t k = 0; k < 1 + s % 3 && next[s] < frames.size(); ++k)
          EXPECT_TRUE(scorers[s]->Push(frames[next[s]++], &out[s], &batch).ok());
        more = more || next[s] < frames.size();
      }
      batch.Run(p);
    }
    for (size_t s = 0; s < out.size(); ++s) EXPECT_TRUE(scorers[s]->Finish(&out[s]).ok());
    return out;
  };
  // Twice alone as well: a thread's scratch buffers, reused, must not move a bit either.
  const auto alone = run(nullptr), again = run(nullptr), pooled = run(&pool);
  for (const auto* other : {&again, &pooled}) {
    const char* which = other == &again ? "again" : "pooled";
    ASSERT_EQ(other->size(), alone.size());
    for (size_t s = 0; s < alone.size(); ++s) {
      const auto& a = alone[s];
      const auto& b = (*other)[s];
      ASSERT_EQ(b.size(), a.size());
      ASSERT_FALSE(a.empty());
      for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_EQ(b[i].score, a[i].score) << which << ": stream " << s << " frame " << i;
        EXPECT_EQ(b[i].worst_member, a[i].worst_member) << which;
        EXPECT_EQ(b[i].running_score, a[i].running_score) << which;
        EXPECT_EQ(b[i].member_scores, a[i].member_scores) << which;
      }
    }
  }
}

TEST(StreamBatchTest, AStreamJoinsOnlyABatchOfItsOwnModel) {
  const auto a = SmallEnsemble("a");
  const auto b = SmallEnsemble("b");
  const auto streams = Streams();
  StreamScorer scorer(a, streams[0].rate);
  StreamBatch other(b);
  std::vector<StreamScorer::FrameResult> ready;
  EXPECT_EQ(scorer.Push(streams[0].frames[0], &ready, &other).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(other.size(), 0u);
}


// A stream keeps only its trailing windows' log-likelihoods, not every frame's: its
// summary (window score and all) is still the offline score of the same frames, and
// carries no per-frame arrays (those were the stream's answers). The clip is 4 windows
// long and crosses a hemisphere, so the window minimum comes from a window the ring
// buffer has long overwritten.
TEST(StreamSummaryTest, EqualsOfflineScoreWithoutPerFrameHistory) {
  const auto ensemble = SmallEnsemble("small");
  const auto stream = Streams()[0];
  ASSERT_EQ(stream.rate, 30.0);
  ASSERT_GT(stream.frames.size(), 3u * static_cast<size_t>(ensemble->members()[0].norm.window_frames));
  StreamScorer scorer(ensemble, stream.rate);
  std::vector<StreamScorer::FrameResult> answers;
  for (const auto& f : stream.frames) ASSERT_TRUE(scorer.Push(f, &answers).ok());
  ASSERT_TRUE(scorer.Finish(&answers).ok());
  auto streamed = scorer.Summary();
  ASSERT_TRUE(streamed.ok()) << streamed.status().ToString();
  auto offline = ScoreCanonicalFrames(*ensemble, stream.frames);
  ASSERT_TRUE(offline.ok()) << offline.status().ToString();
  ASSERT_EQ(offline->frame_score.size(), answers.size());
  ExpectNear(streamed->window_score, offline->window_score);
  ExpectNear(streamed->window_z, offline->window_z);
  ASSERT_TRUE(ensemble->info().calibration.dip());
  ExpectNear(streamed->dip_z, offline->dip_z);
  EXPECT_EQ(streamed->dip_member, offline->dip_member);
  EXPECT_EQ(streamed->dip_frame, offline->dip_frame);
  ASSERT_TRUE(ensemble->info().calibration.burst);
  ExpectNear(streamed->burst, offline->burst);
  ExpectNear(streamed->splice_z, offline->splice_z);
  EXPECT_EQ(streamed->burst_frame, offline->burst_frame);
  EXPECT_EQ(streamed->burst_joint, offline->burst_joint);
  ASSERT_EQ(streamed->member_dip.size(), offline->member_dip.size());
  for (size_t i = 0; i < offline->member_dip.size(); ++i) ExpectNear(streamed->member_dip[i], offline->member_dip[i]);
  ExpectNear(streamed->score, offline->score);
  EXPECT_EQ(streamed->flagged, offline->flagged);
  EXPECT_EQ(streamed->splits, offline->splits);
  for (size_t i = 0; i < answers.size(); ++i) ExpectNear(answers[i].score, offline->frame_score[i]);
  // The minimum is not at the end of the clip: the streamed one remembered it.
  const auto worst = std::min_element(offline->frame_score.begin(), offline->frame_score.end());
  EXPECT_LT(worst - offline->frame_score.begin(),
            static_cast<long>(answers.size()) - ensemble->members()[0].norm.window_frames);
  EXPECT_TRUE(streamed->frame_score.empty());
  EXPECT_EQ(streamed->windowed.size(), 0);
}

// A cancelled clip stops between members (a server call its client cancelled costs at
// most one member's work, not the ensemble's), and a cancel that never fires changes no
// bit of the score.
TEST(CancelledScoringTest, StopsBetweenMembersAndOtherwiseChangesNothing) {
  const auto ensemble = SmallEnsemble("small");
  const auto frames = Streams()[1].frames;
  auto fs = ExtractFeaturesFromFrames(frames, 30.0);
  ASSERT_TRUE(fs.ok()) << fs.status().ToString();
  ASSERT_GT(ensemble->members().size(), 4u);
  int polls = 0;
  auto cancelled = ScoreFeatures(*ensemble, *fs, [&] { return ++polls > 3; });
  ASSERT_FALSE(cancelled.ok());
  EXPECT_EQ(cancelled.status().code(), StatusCode::kCancelled);
  EXPECT_EQ(polls, 4);  // three members scored, then the fourth poll stopped it
  int never = 0;
  auto plain = ScoreFeatures(*ensemble, *fs);
  auto polled = ScoreFeatures(*ensemble, *fs, [&] { return ++never < 0; });
  ASSERT_TRUE(plain.ok() && polled.ok());
  const auto active = std::count_if(ensemble->members().begin(), ensemble->members().end(),
                                    [](const auto& m) { return m.active && m.model; });
  EXPECT_EQ(never, active);  // once before each member that scores
  EXPECT_EQ(plain->score, polled->score);
  EXPECT_EQ(plain->worst_member, polled->worst_member);
  EXPECT_TRUE(plain->frame_log_likelihood == polled->frame_log_likelihood);
  // The same through the clip entry point the server calls.
  auto clip = ScoreCanonicalFrames(*ensemble, frames, [] { return true; });
  ASSERT_FALSE(clip.ok());
  EXPECT_EQ(clip.status().code(), StatusCode::kCancelled);
}

// The clip's window score leaves out each piece's start-up windows (CountsTowardWindowScore):
// a pop in a clip's first frame, scored under the members' start-up densities, moves it
// far less than the same pop mid-clip; and with a hemisphere split, the minimum is that
// of the frames outside both pieces' start-up windows, streamed or offline.
TEST(WindowScoreTest, StartUpWindowsOfEachPieceAreLeftOut) {
  const auto ensemble = SmallEnsemble("small");
  const int window = LargestWindow(*ensemble);
  const auto clean = Streams()[1].frames;
  auto popped_at = [&](size_t t) {
    auto f = clean;
    f[t].local[5] = (f[t].local[5] * Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()))).normalized();
    return f;
  };
  auto window_score = [&](const std::vector<CanonicalFrame>& f) {
    auto s = ScoreCanonicalFrames(*ensemble, f);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? s->window_score : 0.0;
  };
  const double base = window_score(clean), at_start = window_score(popped_at(0)), mid = window_score(popped_at(45));
  EXPECT_LT(mid, base - 1.0);  // the pop is a glitch the window score is there to catch
  EXPECT_LT(std::abs(at_start - base), 0.2 * (base - mid));

  const auto split = Streams()[0].frames;
  auto offline = ScoreCanonicalFrames(*ensemble, split);
  ASSERT_TRUE(offline.ok()) << offline.status().ToString();
  ASSERT_EQ(offline->splits.size(), 1u);
  const int s = offline->splits[0];
  double expected = std::numeric_limits<double>::infinity();
  for (int t = 0; t < static_cast<int>(offline->frame_score.size()); ++t)
    if (t >= kStartupFrames + window - 1 && (t < s || t >= s + kStartupFrames + window - 1))
      expected = std::min(expected, offline->frame_score[t]);
  EXPECT_EQ(offline->window_score, expected);
  StreamScorer scorer(ensemble, 30.0);
  std::vector<StreamScorer::FrameResult> answers;
  for (const auto& f : split) ASSERT_TRUE(scorer.Push(f, &answers).ok());
  ASSERT_TRUE(scorer.Finish(&answers).ok());
  auto streamed = scorer.Summary();
  ASSERT_TRUE(streamed.ok()) << streamed.status().ToString();
  ExpectNear(streamed->window_score, offline->window_score);
}

}  // namespace
}  // namespace natmo
