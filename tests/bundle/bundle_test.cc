// Model files: round trips with bit-identical scores, and every kind of bad file
// (foreign, newer format, truncated, corrupt, inconsistent) is a clear error. The golden
// file of each supported format version is loaded and must still score as recorded.
#include "core/bundle/bundle_io.h"
#include "core/ensemble/clip_scoring.h"

#include <gtest/gtest.h>

#include <fmt/format.h>

#include <fstream>

#include "core/common/file_util.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/tiny_models.h"

namespace natmo {
namespace {

using natmo::testing::TempDir;

class BundleTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(*dir_, "n", 4, 80, 7)}, LoadOptions{});
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    data_ = new TrainingData(std::move(d).value());
    TrainOptions o;
    o.method = "hmm";
    o.states = 3;
    o.fit.max_iterations = 3;
    o.version = 3;
    auto b = TrainBundle(*data_, o);
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    bundle_ = new v1::ModelBundle(std::move(b).value());
  }
  static void TearDownTestSuite() {
    delete bundle_;
    delete data_;
    delete dir_;
  }
  static TempDir* dir_;
  static TrainingData* data_;
  static v1::ModelBundle* bundle_;
};
TempDir* BundleTest::dir_ = nullptr;
TrainingData* BundleTest::data_ = nullptr;
v1::ModelBundle* BundleTest::bundle_ = nullptr;

TEST_F(BundleTest, SaveLoadGivesBitIdenticalScores) {
  auto before = BuildEnsemble(*bundle_, "memory");
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  const std::string path = dir_->File("m.natmo");
  ASSERT_TRUE(WriteBundleFile(*bundle_, path).ok());
  auto after = LoadEnsembleFile(path);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  for (const auto& clip : data_->clips) {
    auto a = ScoreFeatures(**before, clip.features);
    auto b = ScoreFeatures(**after, clip.features);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->score, b->score);
    EXPECT_EQ(a->frame_log_likelihood, b->frame_log_likelihood);
  }
  EXPECT_EQ((*after)->info().version, 3);
  EXPECT_EQ((*after)->profile().name, "cmu-asf");  // the training rigs' naming convention
  // No temporary files are left beside it.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir_->path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

std::string Bytes(const v1::ModelBundle& b) { return SerializeBundle(b); }

TEST_F(BundleTest, ForeignNewerTruncatedAndCorruptFilesAreClearErrors) {
  const std::string good = Bytes(*bundle_);
  auto expect = [](std::string_view bytes, StatusCode code, const std::string& text) {
    auto r = ParseBundle(bytes, "x.natmo");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), code) << r.status().ToString();
    EXPECT_NE(r.status().message().find(text), std::string::npos) << r.status().message();
  };
  expect("GIF89a....", StatusCode::kInvalidArgument, "x.natmo: not a natmo model file");
  expect("", StatusCode::kInvalidArgument, "not a natmo model file");
  expect(good.substr(0, 20), StatusCode::kDataLoss, "shorter than the header");
  expect(good.substr(0, good.size() - 100), StatusCode::kDataLoss, "truncated or padded");
  std::string newer = good;
  newer[8] = 9;
  expect(newer, StatusCode::kUnimplemented, "format version 9 is newer");
  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x20;
  expect(flipped, StatusCode::kDataLoss, "checksum mismatch");
  // A well-formed file whose parameters do not fit together.
  v1::ModelBundle bad = *bundle_;
  bad.mutable_members(25)->mutable_hmm()->mutable_means()->set_rows(2);
  auto e = BuildEnsemble(*ParseBundle(Bytes(bad), "bad.natmo"), "bad.natmo");
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("member 25 (full_body)"), std::string::npos) << e.status().message();
  v1::ModelBundle nan = *bundle_;
  nan.mutable_members(0)->mutable_hmm()->mutable_variances()->set_data(0, std::nan(""));
  EXPECT_EQ(BuildEnsemble(nan, "nan.natmo").status().code(), StatusCode::kDataLoss);
  v1::ModelBundle wrong_cols = *bundle_;
  wrong_cols.mutable_members(0)->set_columns(0, 5);
  EXPECT_EQ(BuildEnsemble(wrong_cols, "c.natmo").status().code(), StatusCode::kFailedPrecondition);
  // Missing file.
  EXPECT_EQ(LoadEnsembleFile(dir_->File("absent.natmo")).status().code(), StatusCode::kNotFound);
}

TEST_F(BundleTest, TempoAndCoordinationModelsRoundTripAndInconsistentOnesAreDataLoss) {
  ASSERT_TRUE(bundle_->calibration().has_tempo_model());
  auto e = BuildEnsemble(*ParseBundle(Bytes(*bundle_), "m.natmo"), "m.natmo");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  const TempoModel& t = (*e)->info().calibration.tempo;
  ASSERT_FALSE(t.empty());
  EXPECT_EQ(t.centroids.cols(), TempoModel::kPoseDims);
  EXPECT_EQ(t.mean.size(), t.centroids.rows());
  EXPECT_EQ(t.mean[0], bundle_->calibration().tempo_model().mean(0));
  auto expect_data_loss = [](const v1::ModelBundle& b, const std::string& text) {
    auto r = BuildEnsemble(b, "t.natmo");
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status().ToString();
    EXPECT_NE(r.status().message().find(text), std::string::npos) << r.status().message();
  };
  v1::ModelBundle short_stats = *bundle_;
  short_stats.mutable_calibration()->mutable_tempo_model()->mutable_stddev()->RemoveLast();
  expect_data_loss(short_stats, "tempo model");
  v1::ModelBundle zero_spread = *bundle_;
  zero_spread.mutable_calibration()->mutable_tempo_model()->set_stddev(0, 0.0);
  expect_data_loss(zero_spread, "spread that is not positive");
  v1::ModelBundle wrong_dims = *bundle_;
  wrong_dims.mutable_calibration()->mutable_tempo_model()->mutable_centroids()->set_cols(71);
  expect_data_loss(wrong_dims, "tempo model centroids");
  // The coordination model rides on the tempo model's pose clusters.
  ASSERT_TRUE(bundle_->calibration().has_coordination_model());
  const CoordinationModel& c = (*e)->info().calibration.coordination;
  ASSERT_FALSE(c.empty());
  EXPECT_EQ(c.joints[0].weights.rows(), 4 * t.centroids.rows());
  EXPECT_EQ(c.joints[0].max_mean, bundle_->calibration().coordination_model().joints(0).max_mean());
  v1::ModelBundle orphan = *bundle_;
  orphan.mutable_calibration()->clear_tempo_model();
  expect_data_loss(orphan, "coordination model without the tempo model");
  v1::ModelBundle short_weights = *bundle_;
  short_weights.mutable_calibration()->mutable_coordination_model()->mutable_joints(3)->mutable_weights()->set_rows(4);
  expect_data_loss(short_weights, "coordination joint");
  v1::ModelBundle bad_spread = *bundle_;
  bad_spread.mutable_calibration()->set_coordination_stddev(-1);
  expect_data_loss(bad_spread, "coordination calibration");
  // A file calibrated for another coordination statistic (session 3's) is refused, with
  // the way out named: its calibration describes a different number.
  EXPECT_EQ(bundle_->calibration().coordination_model().statistic(), CoordinationModel::kStatistic);
  v1::ModelBundle old_statistic = *bundle_;
  old_statistic.mutable_calibration()->mutable_coordination_model()->set_statistic(0);
  auto old = BuildEnsemble(old_statistic, "old.natmo");
  ASSERT_FALSE(old.ok());
  EXPECT_EQ(old.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(old.status().message().find("old.natmo: its coordination test is calibrated for statistic 0"),
            std::string::npos)
      << old.status().message();
  EXPECT_NE(old.status().message().find("natmo-train --data DIR --out NEW recalibrate FILE"), std::string::npos);
  // The perceptual floor is written by the trainer and read back; files before it have none
  // (every window counts), and a floor that is not a number of degrees is refused.
  EXPECT_EQ(bundle_->calibration().coordination_model().visible_residual_deg(), CoordinationModel::kVisibleResidualDeg);
  EXPECT_EQ(c.visible_residual_deg, CoordinationModel::kVisibleResidualDeg);
  v1::ModelBundle no_floor = *bundle_;
  no_floor.mutable_calibration()->mutable_coordination_model()->clear_visible_residual_deg();
  auto unfloored = BuildEnsemble(no_floor, "unfloored.natmo");
  ASSERT_TRUE(unfloored.ok()) << unfloored.status().ToString();
  EXPECT_EQ((*unfloored)->info().calibration.coordination.visible_residual_deg, 0.0);
  v1::ModelBundle bad_floor = *bundle_;
  bad_floor.mutable_calibration()->mutable_coordination_model()->set_visible_residual_deg(-2);
  expect_data_loss(bad_floor, "visible residual");
  v1::ModelBundle twice = *bundle_;
  *twice.mutable_calibration()->mutable_coordination_model()->add_joints() =
      twice.calibration().coordination_model().joints(0);
  expect_data_loss(twice, "listed twice");
  // The smoothness test: calibrated in new files, off in files from before it.
  EXPECT_GT(bundle_->calibration().smoothness_stddev(), 0);
  EXPECT_TRUE((*e)->info().calibration.smoothness);
  v1::ModelBundle before = *bundle_;
  before.mutable_calibration()->clear_smoothness_mean();
  before.mutable_calibration()->clear_smoothness_stddev();
  auto older = BuildEnsemble(before, "older.natmo");
  ASSERT_TRUE(older.ok()) << older.status().ToString();
  EXPECT_FALSE((*older)->info().calibration.smoothness);
  v1::ModelBundle bad_smoothness = *bundle_;
  bad_smoothness.mutable_calibration()->set_smoothness_stddev(-2);
  expect_data_loss(bad_smoothness, "smoothness calibration");
  bad_smoothness.mutable_calibration()->set_smoothness_stddev(1);
  bad_smoothness.mutable_calibration()->set_smoothness_mean(std::nan(""));
  expect_data_loss(bad_smoothness, "smoothness calibration");
}

// tests/golden/bundle-v1.natmo was written by natmo 0.1 (format 1, feature layout 1: the
// cmu-bvh profile's joints); its score of a fixed synthetic clip is recorded beside it.
TEST(GoldenBundleTest, FormatV1StillLoadsAndScoresAsRecorded) {
  const std::string dir = std::string(NATMO_SOURCE_DIR) + "/tests/golden";
  const Motion clip = natmo::testing::SyntheticWalk(2024, 120);
  auto e = LoadEnsembleFile(dir + "/bundle-v1.natmo");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ((*e)->info().name, "golden-v1");
  EXPECT_FALSE((*e)->canonical_body());
  auto rig = BindRig(**e, clip);
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  EXPECT_EQ(rig->rest_source(), RestSource::kLegacy);
  auto s = ScoreFeatures(**e, *ExtractFeaturesAtModelRate(clip, *rig));
  ASSERT_TRUE(s.ok());
  std::ifstream in(dir + "/bundle-v1.score");
  double expected = 0;
  in >> expected;
  // 1e-6: the recorded score predates float scoring (hmm.h states its ~1e-6 precision);
  // a format or feature regression moves the score by far more.
  EXPECT_NEAR(s->score, expected, 1e-6 * std::max(1.0, std::abs(expected)));
}

// tests/golden/bundle-v1-canonical.natmo: format 1, feature layout 2 (the canonical body),
// written with NATMO_WRITE_GOLDEN=1 when the layout was introduced; it must keep loading
// and scoring the same clip as recorded, through the retargeting stage.
TEST(GoldenBundleTest, CanonicalBodyLayoutStillLoadsAndScoresAsRecorded) {
  const std::string dir = std::string(NATMO_SOURCE_DIR) + "/tests/golden";
  const Motion clip = natmo::testing::SyntheticWalk(2024, 120);
  if (std::getenv("NATMO_WRITE_GOLDEN")) {
    TempDir tmp;
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(tmp, "g", 3, 100, 11)}, LoadOptions{});
    ASSERT_TRUE(d.ok());
    TrainOptions o;
    o.method = "hmm";
    o.ensemble = false;
    o.states = 3;
    o.fit.max_iterations = 3;
    o.version = 1;
    o.name = "golden-v1-canonical";
    auto b = TrainBundle(*d, o);
    ASSERT_TRUE(b.ok());
    ASSERT_TRUE(WriteBundleFile(*b, dir + "/bundle-v1-canonical.natmo").ok());
    auto written = BuildEnsemble(*b, "golden");
    auto s = ScoreMotion(**written, clip);
    std::ofstream(dir + "/bundle-v1-canonical.score") << fmt::format("{:.17g}\n", s->score);
  }
  auto e = LoadEnsembleFile(dir + "/bundle-v1-canonical.natmo");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_TRUE((*e)->canonical_body());
  auto s = ScoreMotion(**e, clip);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  std::ifstream in(dir + "/bundle-v1-canonical.score");
  double expected = 0;
  in >> expected;
  EXPECT_NEAR(s->score, expected, 1e-6 * std::max(1.0, std::abs(expected)));
}


// Numbers that are finite but no trained model holds (a variance whose inverse
// overflows, a mean whose square does, a log density near DBL_MAX) are refused at load,
// naming where they are. Before they were checked, such files loaded and scored clips
// near -1e298 (or, one state's emissions -inf, as if the state were absent).
TEST(BundleNumbersTest, FiniteButOverflowingParametersAreRefused) {
  TempDir dir;
  auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(dir, "x", 4, 60, 5)}, LoadOptions{});
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  auto train = [&](const std::string& method) {
    auto b = natmo::testing::TrainTinyBundle(*d, method, /*ensemble=*/false);
    EXPECT_TRUE(b.ok()) << b.status().ToString();
    return b.ok() ? *b : v1::ModelBundle();  // a failed fit fails the checks below, not the process
  };
  const v1::ModelBundle hmm = train("hmm"), mog = train("mog"), nb = train("nb"), slds = train("slds");
  ASSERT_TRUE(hmm.calibration().has_tempo_model() && hmm.calibration().has_coordination_model());
  for (const auto* b : {&hmm, &mog, &nb, &slds}) ASSERT_TRUE(BuildEnsemble(*b, "trained.natmo").ok());
  struct Case {
    std::string what, expected;
    v1::ModelBundle bundle;
  };
  std::vector<Case> cases;
  auto member = [&](const std::string& what, const std::string& expected, const v1::ModelBundle& base, auto edit) {
    v1::ModelBundle b = base;
    edit(b.mutable_members(0));
    cases.push_back({what, "member 0 (all): " + expected, std::move(b)});
  };
  member("hmm variance 1e-310", "HMM variance 1e-310 (row 0, column 0) is outside [1e-30, 1e+30]", hmm,
         [](v1::Member* m) { m->mutable_hmm()->mutable_variances()->set_data(0, 1e-310); });
  member("hmm variance 1e300", "HMM variance 1e+300", hmm,
         [](v1::Member* m) { m->mutable_hmm()->mutable_variances()->set_data(3, 1e300); });
  member("hmm mean 1e300", "HMM mean 1e+300", hmm,
         [](v1::Member* m) { m->mutable_hmm()->mutable_means()->set_data(0, 1e300); });
  member("pca scale 1e300", "PCA scale 1e+300", hmm, [](v1::Member* m) {
    auto* p = m->mutable_pca();
    if (p->scale_size() == 0)
      for (int i = 0; i < p->mean_size(); ++i) p->add_scale(1.0);
    p->set_scale(0, 1e300);
  });
  member("pca component -1e300", "PCA component -1e+300", hmm,
         [](v1::Member* m) { m->mutable_pca()->mutable_components()->set_data(0, -1e300); });
  member("mog variance 1e-310", "mixture variance 1e-310", mog,
         [](v1::Member* m) { m->mutable_mixture()->set_variances(0, 1e-310); });
  member("mog mean 1e300", "mixture mean 1e+300", mog,
         [](v1::Member* m) { m->mutable_mixture()->mutable_means()->set_data(0, 1e300); });
  member("nb log density 1e308", "naive Bayes log density", nb, [](v1::Member* m) {
    auto* t = m->mutable_naive_bayes()->mutable_log_density();
    for (int i = 0; i < t->data_size(); ++i) t->set_data(i, i % 2 ? 1e308 : -1e308);
  });
  member("nb log floor -1e308", "naive Bayes log floor -1e+308", nb, [](v1::Member* m) {
    for (int i = 0; i < m->naive_bayes().log_floor_size(); ++i) m->mutable_naive_bayes()->set_log_floor(i, -1e308);
  });
  member("nb range 1e308", "naive Bayes range start -1e+308", nb, [](v1::Member* m) {
    m->mutable_naive_bayes()->set_lo(0, -1e308);
    m->mutable_naive_bayes()->set_hi(0, 1e308);
  });
  member("slds noise variance 1e-310", "SLDS noise variance 1e-310", slds,
         [](v1::Member* m) { m->mutable_slds()->mutable_noise_variances()->set_data(0, 1e-310); });
  member("slds initial variance 1e-310", "SLDS initial variance 1e-310", slds,
         [](v1::Member* m) { m->mutable_slds()->mutable_init_variances()->set_data(0, 1e-310); });
  member("slds dynamics 1e300", "SLDS dynamics of state 1: 1e+300", slds,
         [](v1::Member* m) { m->mutable_slds()->mutable_dynamics(1)->set_data(0, 1e300); });
  member("slds initial mean 1e300", "SLDS initial mean 1e+300", slds,
         [](v1::Member* m) { m->mutable_slds()->mutable_init_means()->set_data(0, 1e300); });
  v1::ModelBundle tempo = hmm;
  tempo.mutable_calibration()->mutable_tempo_model()->mutable_centroids()->set_data(5, 1e300);
  cases.push_back({"tempo centroid 1e300", "tempo model: centroid 1e+300", tempo});
  v1::ModelBundle coordination = hmm;
  coordination.mutable_calibration()->mutable_coordination_model()->mutable_joints(2)->mutable_weights()->set_data(7, -1e300);
  cases.push_back({"coordination weight -1e300", ": regression weight -1e+300", coordination});
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    auto e = BuildEnsemble(c.bundle, "extreme.natmo");
    ASSERT_FALSE(e.ok()) << "accepted";
    EXPECT_EQ(e.status().code(), StatusCode::kDataLoss) << e.status().ToString();
    EXPECT_NE(e.status().message().find(c.expected), std::string::npos) << e.status().message();
    EXPECT_NE(e.status().message().find("extreme.natmo"), std::string::npos) << e.status().message();
  }
}

}  // namespace
}  // namespace natmo
