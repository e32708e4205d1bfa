// The test-set builder's categories do what they claim.
#include "core/eval/testset.h"

#include <gtest/gtest.h>

#include <map>

#include "tests/fixtures.h"

namespace natmo {
namespace {

std::vector<SourceClip> Sources() {
  std::vector<SourceClip> out;
  auto profile = FindProfile("cmu-bvh");
  for (int i = 0; i < 3; ++i) {
    Motion m = natmo::testing::SyntheticWalk(70 + i, 150);
    auto match = MatchProfile(*profile, m.skeleton);
    out.push_back({"src" + std::to_string(i), m, *match});
  }
  return out;
}

double Diff(const Motion& a, const Motion& b, int f, int j) { return a.rotation(f, j).angularDistance(b.rotation(f, j)); }

const TestClip& Find(const std::vector<TestClip>& set, const std::string& cat, const std::string& src = "src0") {
  for (const auto& t : set)
    if (t.category == cat && t.source.rfind(src, 0) == 0) return t;
  ADD_FAILURE() << "no " << cat;
  return set.front();
}

TEST(TestSetTest, EveryCategoryLabelledAndDeterministic) {
  const auto sources = Sources();
  auto a = BuildTestSet(sources, {});
  auto b = BuildTestSet(sources, {});
  ASSERT_TRUE(a.ok());
  std::set<std::string> cats;
  for (const auto& t : *a) {
    cats.insert(t.category);
    EXPECT_EQ(t.natural, CategoryIsNatural(t.category)) << t.name;
    EXPECT_TRUE(t.motion.Validate().ok()) << t.name;
  }
  EXPECT_EQ(cats.size(), TestCategories().size());
  ASSERT_EQ(a->size(), b->size());
  for (size_t i = 0; i < a->size(); ++i) {
    EXPECT_EQ((*a)[i].parameters, (*b)[i].parameters);
    EXPECT_EQ((*a)[i].motion.rotations.size(), (*b)[i].motion.rotations.size());
    for (size_t k = 0; k < (*a)[i].motion.rotations.size(); ++k)
      ASSERT_TRUE((*a)[i].motion.rotations[k].isApprox((*b)[i].motion.rotations[k], 0)) << (*a)[i].name;
  }
  TestSetOptions other;
  other.seed = 2;
  auto c = BuildTestSet(sources, other);
  EXPECT_NE(Find(*c, "edited").parameters, Find(*a, "edited").parameters);
}

TEST(TestSetTest, BadTransitionsBlendOverTheFramesAsked) {
  const auto sources = Sources();
  TestSetOptions o;
  o.categories = {"bad_transition"};
  o.bad_blend_min = o.bad_blend_max = 12;
  auto set = BuildTestSet(sources, o);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_FALSE(set->empty());
  TestSetOptions paper_options;
  paper_options.categories = o.categories;
  auto paper = BuildTestSet(sources, paper_options);
  ASSERT_TRUE(paper.ok());
  ASSERT_EQ(paper->size(), set->size());
  for (size_t i = 0; i < set->size(); ++i) {
    EXPECT_NE((*set)[i].parameters.find(";blend=12;"), std::string::npos) << (*set)[i].parameters;
    // The paper's 1-3 frames by default.
    const std::string& p = (*paper)[i].parameters;
    const size_t at = p.find(";blend=") + 7;
    const int blend = std::stoi(p.substr(at));
    EXPECT_GE(blend, 1);
    EXPECT_LE(blend, 3);
  }
}

TEST(TestSetTest, KeyframedIsPiecewiseInterpolatedBetweenItsKeys) {
  const Motion src = natmo::testing::SyntheticWalk(5, 61);
  const Motion k = Keyframe(src, 10);
  for (int j = 0; j < src.skeleton.num_joints(); ++j)
    for (int f = 0; f < 61; ++f) {
      const int k0 = (f / 10) * 10, k1 = std::min(k0 + 10, 60);
      if (f == k0) {
        EXPECT_LT(Diff(k, src, f, j), 1e-12);  // keys are the capture
        continue;
      }
      const Eigen::Quaterniond expect = src.rotation(k0, j).slerp((f - k0) / double(k1 - k0), src.rotation(k1, j));
      EXPECT_LT(k.rotation(f, j).angularDistance(expect), 1e-9);
    }
}

TEST(TestSetTest, CorruptionsTouchWhatTheySayAndNothingElse) {
  const auto sources = Sources();
  auto set = BuildTestSet(sources, {});
  ASSERT_TRUE(set.ok());
  const Motion& src = sources[0].motion;
  const ProfileMatch& match = sources[0].match;
  // Natural: identical.
  const auto& nat = Find(*set, "natural");
  for (int f = 0; f < src.num_frames; ++f) EXPECT_LT(Diff(nat.motion, src, f, 3), 1e-15);
  // Light noise: every joint moves, by less than a degree.
  const auto& light = Find(*set, "natural_noise");
  double max_light = 0;
  for (int f = 0; f < src.num_frames; ++f)
    for (int c = 0; c < kNumCanonicalJoints; ++c) max_light = std::max(max_light, Diff(light.motion, src, f, match.joints[c]));
  EXPECT_GT(max_light, 0.001);
  EXPECT_LT(max_light, 1.0 * M_PI / 180);
  // Glitches: changes confined to runs of at most 3 frames (per joint), at least 25 degrees.
  const auto& glitch = Find(*set, "glitch");
  double biggest = 0;
  for (int j = 0; j < src.skeleton.num_joints(); ++j) {
    int run = 0;
    for (int f = 0; f < src.num_frames; ++f) {
      const double d = Diff(glitch.motion, src, f, j);
      biggest = std::max(biggest, d);
      run = d > 1e-9 ? run + 1 : 0;
      EXPECT_LE(run, 3 * 3) << "joint " << j;  // up to three pops may abut
    }
  }
  EXPECT_GT(biggest, 24.9 * M_PI / 180);
  // Edited: only the named joints change, inside the stated window.
  const auto& edited = Find(*set, "edited");
  int start = -1, frames = -1;
  ASSERT_EQ(std::sscanf(edited.parameters.substr(edited.parameters.find("start=")).c_str(), "start=%d;frames=%d", &start, &frames), 2)
      << edited.parameters;
  for (int f = 0; f < src.num_frames; ++f)
    for (int j = 0; j < src.skeleton.num_joints(); ++j) {
      const bool named = edited.parameters.find(std::string("joints=")) != std::string::npos &&
                         [&] {
                           for (int c = 0; c < kNumCanonicalJoints; ++c)
                             if (match.joints[c] == j && edited.parameters.find(std::string(CanonicalJointName(c))) != std::string::npos)
                               return true;
                           return false;
                         }();
      if (!named || f < start || f >= start + frames) {
        EXPECT_LT(Diff(edited.motion, src, f, j), 1e-12) << f << " " << j;
      }
    }
  // Slow: half speed, twice the frames.
  EXPECT_EQ(Find(*set, "slow").motion.num_frames, 2 * src.num_frames - 1);
  // Transitions: the good one joins closer poses with a longer blend than the bad one.
  auto param = [](const std::string& p, const std::string& key) {
    return std::stod(p.substr(p.find(key + "=") + key.size() + 1));
  };
  const auto& good = Find(*set, "good_transition");
  const auto& bad = Find(*set, "bad_transition");
  EXPECT_LT(param(good.parameters, "pose_distance"), param(bad.parameters, "pose_distance"));
  EXPECT_GT(param(good.parameters, "blend"), param(bad.parameters, "blend"));
}


// A bad-cleaning clip is labelled unnatural, so its artifact must be there: the knee kinds fall
// back to the other kind (or a joint flip) when the clip's knees cannot show the drawn one.
TEST(TestSetTest, BadCleaningArtifactsAreMaterial) {
  auto profile = FindProfile("cmu-bvh");
  std::vector<SourceClip> sources;
  for (const double knee_deg : {0.0, 60.0}) {  // knees straight throughout; knees bent throughout
    Motion m = natmo::testing::SyntheticWalk(80, 120);
    auto match = MatchProfile(*profile, m.skeleton);
    ASSERT_TRUE(match.ok());
    for (int f = 0; f < m.num_frames; ++f)
      for (int c : {kLTibia, kRTibia})
        m.rotation(f, match->joints[c]) =
            match->reference[c] * Eigen::Quaterniond(Eigen::AngleAxisd(knee_deg * M_PI / 180, Eigen::Vector3d::UnitX()));
    sources.push_back({knee_deg == 0 ? "straight" : "bent", m, *match});
  }
  std::map<std::string, int> kinds;
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    TestSetOptions o;
    o.seed = seed;
    o.categories = {"bad_cleaning"};
    auto set = BuildTestSet(sources, o);
    ASSERT_TRUE(set.ok());
    ASSERT_EQ(set->size(), 2u);
    for (const auto& t : *set) {
      const Motion& src = t.source == "straight" ? sources[0].motion : sources[1].motion;
      double change = 0;
      for (int f = 0; f < src.num_frames; ++f)
        for (int j = 0; j < src.skeleton.num_joints(); ++j) change = std::max(change, Diff(t.motion, src, f, j));
      const std::string kind = t.parameters.substr(0, t.parameters.find(';'));
      ++kinds[t.source + ":" + kind];
      if (kind == "kind=marker_jitter") {
        EXPECT_GT(change, 1.0 * M_PI / 180) << t.parameters;
      } else {
        EXPECT_GE(change, 15.0 * M_PI / 180) << t.source << " " << t.parameters;
      }
      const std::string impossible = t.source == "straight" ? "swing_out" : "no_extend";
      EXPECT_EQ(kind.find(impossible), std::string::npos) << t.source << " " << t.parameters;
    }
  }
  // Both knee kinds still occur where the clip allows them.
  EXPECT_GT(kinds["straight:kind=knee_no_extend"], 0);
  EXPECT_GT(kinds["bent:kind=knee_swing_out"], 0);
}

}  // namespace
}  // namespace natmo
