// natmo report's page builder on fixtures the test writes: the page's embedded data
// decodes back to the clip's forward kinematics and the response's per-member scores, the
// flagged list and joint->member colouring follow the score, bad inputs are clear errors,
// and the index ranks clips worst first with escaped names. (The browser test,
// report_browser_test.py, opens real pages in Chromium.)
#include "client/report/clip_report.h"

#include <gtest/gtest.h>
#include <openssl/evp.h>
#include <zlib.h>

#include <nlohmann/json.hpp>

#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"
#include "core/motion/resample.h"
#include "core/train/trainer.h"
#include "server/conversions.h"
#include "server/model_registry.h"
#include "tests/fixtures.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

using nlohmann::json;

std::vector<int16_t> Inflate(const std::string& b64) {
  std::string packed(b64.size(), '\0');
  int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(packed.data()),
                          reinterpret_cast<const unsigned char*>(b64.data()), static_cast<int>(b64.size()));
  EXPECT_GE(n, 0);
  size_t pad = 0;
  for (size_t i = b64.size(); i > 0 && b64[i - 1] == '='; --i) ++pad;
  packed.resize(static_cast<size_t>(n) - pad);
  std::vector<int16_t> out(1 << 22);
  uLongf size = out.size() * sizeof(int16_t);
  EXPECT_EQ(uncompress(reinterpret_cast<Bytef*>(out.data()), &size, reinterpret_cast<const Bytef*>(packed.data()),
                       packed.size()),
            Z_OK);
  out.resize(size / sizeof(int16_t));
  return out;
}

json PageData(const std::string& html) {
  // Plain find, not std::regex: libstdc++'s regex recurses per character and overflows the
  // stack on a megabyte page.
  const std::string open = "<script id=\"natmo-data\" type=\"application/json\">";
  const size_t begin = html.find(open);
  EXPECT_NE(begin, std::string::npos);
  if (begin == std::string::npos) return json::object();
  const size_t end = html.find("</script>", begin);
  std::string text = html.substr(begin + open.size(), end - begin - open.size());
  for (size_t at = text.find("<\\/"); at != std::string::npos; at = text.find("<\\/", at)) text.replace(at, 3, "</");
  return json::parse(text);
}

class ClipReportTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir();
    auto data = LoadTrainingData({testing::WriteSyntheticClips(*dir_, "train", 6, 240, 5)}, LoadOptions{});
    ASSERT_TRUE(data.ok()) << data.status().ToString();
    TrainOptions o;
    o.method = "hmm";
    o.states = 3;
    o.fit.max_iterations = 5;
    o.threads = 2;
    o.version = 7;
    o.name = "report-fixture";
    auto bundle = TrainBundle(*data, o);
    ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
    auto e = BuildEnsemble(*bundle, "fixture");
    ASSERT_TRUE(e.ok());
    ensemble_ = new std::shared_ptr<const Ensemble>(*e);
    info_ = new v1::ModelInfo(server::DescribeModel(**e, *bundle, "fixture.natmo"));
  }
  static void TearDownTestSuite() {
    delete ensemble_;
    delete info_;
    delete dir_;
  }

  static v1::ScoreSequenceResponse Score(const Motion& m) {
    auto s = ScoreMotion(**ensemble_, m);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    v1::ScoreSequenceResponse r;
    v1::ScoreOptions so;
    so.set_member_frames(true);
    server::FillResponse(**ensemble_, *s, so, &r);
    return r;
  }

  static inline testing::TempDir* dir_ = nullptr;
  static inline std::shared_ptr<const Ensemble>* ensemble_ = nullptr;
  static inline v1::ModelInfo* info_ = nullptr;
};

TEST_F(ClipReportTest, PageDataDecodesToTheClipAndItsScores) {
  const Motion clip = testing::SyntheticWalk(99, 200, 60.0);  // 60 Hz: the page plays at 30
  const v1::ScoreSequenceResponse r = Score(clip);
  auto html = report::RenderClipPage({"walk <99>.bvh", &clip, &r, info_, "../index.html"});
  ASSERT_TRUE(html.ok()) << html.status().ToString();
  EXPECT_NE(html->find("<title>walk &lt;99&gt;.bvh"), std::string::npos);
  EXPECT_NE(html->find("REVISION=\"111\""), std::string::npos) << "three.js is not inlined";
  EXPECT_NE(html->find("Chart.js v3"), std::string::npos) << "Chart.js is not inlined";
  EXPECT_EQ(html->find("@@"), std::string::npos) << "an unfilled template slot";
  const json d = PageData(*html);

  auto at30 = Resample(clip, 30.0);
  ASSERT_TRUE(at30.ok());
  const int frames = d["frames"];
  ASSERT_EQ(frames, r.frames_size());
  ASSERT_EQ(frames, at30->num_frames);
  // Positions: frame deltas of int16 around the centre; undo and compare with FK (meters).
  const int points = d["points"];
  std::vector<int16_t> q = Inflate(d["positions"]);
  ASSERT_EQ(q.size(), static_cast<size_t>(frames) * points * 3);
  for (size_t i = points * 3; i < q.size(); ++i) q[i] = static_cast<int16_t>(q[i] + q[i - points * 3]);
  const double step = d["pos_scale"];
  const double mpu = MatchProfile(*FindProfile("cmu-bvh"), clip.skeleton)->meters_per_unit;
  std::vector<Eigen::Vector3d> origins;
  std::vector<Eigen::Quaterniond> rotations;
  double worst = 0;
  for (int f = 0; f < frames; f += 17) {
    ForwardKinematics(*at30, f, &origins, &rotations);
    for (int j = 0; j < clip.skeleton.num_joints(); ++j)
      for (int a = 0; a < 3; ++a) {
        const double decoded = d["pos_offset"][a].get<double>() + step * q[(static_cast<size_t>(f) * points + j) * 3 + a];
        worst = std::max(worst, std::abs(decoded - origins[j][a] * mpu));
      }
  }
  EXPECT_LT(worst, 2 * step + 1e-6);
  // Member scores: hundredths of the response's per-frame member scores.
  const std::vector<int16_t> mf = Inflate(d["member_frames"]);
  const int nm = info_->members_size();
  ASSERT_EQ(mf.size(), static_cast<size_t>(frames) * nm);
  for (int t = 0; t < frames; t += 13)
    for (int m = 0; m < nm; ++m)
      if (info_->members(m).active() && std::isfinite(r.frames(t).member_scores(m))) {
        EXPECT_NEAR(mf[static_cast<size_t>(t) * nm + m] * 0.01, r.frames(t).member_scores(m), 0.0051);
      }
  // Each canonical joint is painted by its own member; the root by "root".
  for (const auto& j : d["joints"]) {
    const int m = j["member"];
    if (j["name"] == "hip") {
      EXPECT_EQ(info_->members(m).name(), "root");
    }
    if (j["name"] == "rhumerus") {
      EXPECT_EQ(info_->members(m).name(), "rhumerus");
    }
  }
  EXPECT_EQ(d["result"]["natural"], r.natural());
  EXPECT_DOUBLE_EQ(d["result"]["score"].get<double>(), r.score());
  EXPECT_EQ(d["model"]["name"], "report-fixture");
  EXPECT_EQ(d["model"]["version"], 7);
}

TEST_F(ClipReportTest, CorruptedLimbIsFlaggedOnThePage) {
  Motion clip = testing::SyntheticWalk(99, 200);
  const int arm = clip.skeleton.FindJoint("rhumerus");
  for (int f = 0; f < clip.num_frames; ++f)
    clip.rotation(f, arm) = Eigen::Quaterniond(Eigen::AngleAxisd(1.2 + 0.8 * std::sin(0.5 * f), Eigen::Vector3d::UnitX()));
  const v1::ScoreSequenceResponse r = Score(clip);
  auto html = report::RenderClipPage({"broken.bvh", &clip, &r, info_, ""});
  ASSERT_TRUE(html.ok());
  const json d = PageData(*html);
  EXPECT_FALSE(d["result"]["natural"].get<bool>());
  std::vector<std::string> flagged;
  for (const auto& f : d["result"]["flagged"]) flagged.push_back(f["name"]);
  EXPECT_TRUE(std::find(flagged.begin(), flagged.end(), "rhumerus") != flagged.end() ||
              std::find(flagged.begin(), flagged.end(), "right_arm") != flagged.end())
      << ::testing::PrintToString(flagged);
  ASSERT_EQ(flagged.size(), static_cast<size_t>(r.flagged_size()));
}

// A static joint above the body's root (Bandai-Namco's joint_Root on the floor) is hidden:
// no bone runs from the floor to the hips, and the camera follows the hips.
TEST_F(ClipReportTest, JointsAboveTheBodyRootAreHidden) {
  const Motion walk = testing::SyntheticWalk(5, 60);
  Motion m = walk;
  Joint floor;
  floor.name = "joint_Root";
  m.skeleton.joints.insert(m.skeleton.joints.begin(), floor);
  for (size_t j = 1; j < m.skeleton.joints.size(); ++j) m.skeleton.joints[j].parent += 1;
  const int nj = m.skeleton.num_joints();
  m.rotations.clear();
  m.translations.clear();
  for (int f = 0; f < walk.num_frames; ++f) {
    m.rotations.push_back(Eigen::Quaterniond::Identity());
    m.translations.push_back(Eigen::Vector3d::Zero());
    for (int j = 0; j + 1 < nj; ++j) {
      m.rotations.push_back(walk.rotation(f, j));
      m.translations.push_back(walk.translation(f, j));
    }
  }
  ASSERT_TRUE(m.Validate().ok()) << m.Validate().ToString();
  const v1::ScoreSequenceResponse r = Score(m);
  auto html = report::RenderClipPage({"floor.bvh", &m, &r, info_, ""});
  ASSERT_TRUE(html.ok()) << html.status().ToString();
  const json d = PageData(*html);
  EXPECT_TRUE(d["joints"][0]["hidden"].get<bool>());
  EXPECT_FALSE(d["joints"][1]["hidden"].get<bool>());
  EXPECT_EQ(d["root_point"], 1);
  for (const auto& seg : d["segments"]) {
    EXPECT_NE(seg[0], 0);
    EXPECT_NE(seg[1], 0);
  }
}

TEST_F(ClipReportTest, BadInputsAreClearErrors) {
  const Motion clip = testing::SyntheticWalk(3, 90);
  v1::ScoreSequenceResponse r = Score(clip);
  v1::ScoreSequenceResponse no_frames = r;
  no_frames.clear_frames();
  auto a = report::RenderClipPage({"x.bvh", &clip, &no_frames, info_, ""});
  EXPECT_EQ(a.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(a.status().message().find("x.bvh"), std::string::npos);
  v1::ScoreSequenceResponse no_members = r;
  for (auto& f : *no_members.mutable_frames()) f.clear_member_scores();
  EXPECT_EQ(report::RenderClipPage({"x.bvh", &clip, &no_members, info_, ""}).status().code(),
            StatusCode::kInvalidArgument);
  v1::ModelInfo other = *info_;
  other.mutable_members()->RemoveLast();
  EXPECT_EQ(report::RenderClipPage({"x.bvh", &clip, &r, &other, ""}).status().code(), StatusCode::kInvalidArgument);
  // A skeleton the model's profile cannot bind.
  Skeleton pelvis_only;
  pelvis_only.joints.resize(1);
  pelvis_only.joints[0].name = "pelvis";
  Motion wrong = MakeRestMotion(pelvis_only, 30, 10);
  auto w = report::RenderClipPage({"wrong.bvh", &wrong, &r, info_, ""});
  EXPECT_EQ(w.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(w.status().message().find("wrong.bvh"), std::string::npos);
}

TEST(ReportIndexTest, RanksWorstFirstEscapesAndListsFailuresLast) {
  v1::ModelInfo model;
  model.set_name("m");
  std::vector<report::IndexEntry> entries(3);
  entries[0] = {"good.bvh", "clips/good.html", "natural", "", 1.5, true, "head", {}};
  entries[1] = {"<bad>.bvh", "clips/bad.html", "noise", "", -9.0, false, "rwrist", {"rwrist", "right_arm"}};
  entries[2] = {"broken.bvh", "", "", "INVALID_ARGUMENT: broken.bvh line 3", 0, true, "", {}};
  const std::string html = report::RenderIndexPage("t", model, entries);
  const size_t bad = html.find("&lt;bad&gt;.bvh"), good = html.find("good.bvh"), broken = html.find("broken.bvh");
  ASSERT_NE(bad, std::string::npos);
  EXPECT_LT(bad, good);
  EXPECT_LT(good, broken);
  EXPECT_NE(html.find("rwrist, right_arm"), std::string::npos);
  EXPECT_NE(html.find("broken.bvh line 3"), std::string::npos);
  EXPECT_EQ(html.find("<bad>"), std::string::npos);
}

TEST(ReportIndexTest, PageNamesAreSafeAndUnique) {
  std::vector<std::string> taken;
  EXPECT_EQ(report::PageFileName("/data/a b/walk 1.bvh", &taken), "walk_1.html");
  EXPECT_EQ(report::PageFileName("/other/walk 1.bvh", &taken), "walk_1-2.html");
  EXPECT_EQ(report::PageFileName("../x/../evil.amc", &taken), "evil.html");
  EXPECT_EQ(report::PageFileName("", &taken), "clip.html");
}

}  // namespace
}  // namespace natmo
