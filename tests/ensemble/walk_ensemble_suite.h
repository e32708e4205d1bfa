// The suite fixture of the clip-statistic tests (splice, pop): TrainSmallHmmEnsemble on six
// synthetic walks the suite writes (seeds 5-10, from 150 frames), trained once a suite;
// Build and Score; Walk(), the first training walk.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "core/ensemble/clip_scoring.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/tiny_models.h"

namespace natmo::testing {

class WalkEnsembleSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    auto d = LoadTrainingData({WriteSyntheticClips(*dir_, "t", 6, 150, 5)}, LoadOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    auto b = TrainSmallHmmEnsemble(*d);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    bundle_ = new v1::ModelBundle(std::move(b).value());
  }
  static void TearDownTestSuite() {
    delete bundle_;
    delete dir_;
  }
  static std::shared_ptr<const Ensemble> Build(const v1::ModelBundle& b, const std::string& name = "walks") {
    auto e = BuildEnsemble(b, name);
    EXPECT_TRUE(e.ok()) << e.status().ToString();
    return e.ok() ? *e : nullptr;
  }
  static ClipScore Score(const Ensemble& e, const std::vector<CanonicalFrame>& frames) {
    auto s = ScoreCanonicalFrames(e, frames);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? *s : ClipScore{};
  }
  // The summary of `frames` streamed one at a time at `rate` (no per-member frames).
  static ClipScore StreamSummary(const std::shared_ptr<const Ensemble>& e, const std::vector<CanonicalFrame>& frames,
                                 double rate) {
    StreamScorer stream(e, rate, /*member_scores=*/false);
    std::vector<StreamScorer::FrameResult> ready;
    for (const auto& f : frames) EXPECT_TRUE(stream.Push(f, &ready).ok());
    EXPECT_TRUE(stream.Finish(&ready).ok());
    auto s = stream.Summary();
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? *s : ClipScore{};
  }
  // Training walk seed 5, as WriteSyntheticClips wrote it: motion the model knows.
  static std::vector<CanonicalFrame> Walk() { return CanonicalFramesOf(SyntheticWalk(5, 150)); }
  // Two of the training walks (seeds 5 and 6), the first cut into the second at frame `at`:
  // motion the model knows on both sides of the cut (the splice and dynamics tests).
  static std::vector<CanonicalFrame> Spliced(int at) {
    auto a = Walk();
    const auto b = CanonicalFramesOf(SyntheticWalk(6, 157));
    std::copy(b.begin() + at, b.begin() + static_cast<std::ptrdiff_t>(a.size()), a.begin() + at);
    return a;
  }
  static inline TempDir* dir_ = nullptr;
  static inline v1::ModelBundle* bundle_ = nullptr;
};

}  // namespace natmo::testing
