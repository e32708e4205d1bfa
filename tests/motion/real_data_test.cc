// Real motion capture from ../shared/data: every file parses, frame counts match their
// headers, features are finite, and forward kinematics reproduces the independent
// golden positions. Skipped (with a message) when the data is absent.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/common/file_util.h"
#include "core/features/features.h"
#include "core/motion/motion_file.h"
#include "core/motion/profile.h"
#include "tests/test_util.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;
using natmo::testing::SharedData;

int BvhHeaderFrames(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("Frames:", 0) == 0) return std::stoi(line.substr(7));
  return -1;
}

void ExpectFiniteFeatures(const Motion& m, const std::string& path) {
  auto rig = Retargeter::Create(m.skeleton, {}, &m);
  ASSERT_TRUE(rig.ok()) << path << ": " << rig.status().ToString();
  EXPECT_TRUE(rig->all_present()) << path;
  auto fs = ExtractFeaturesAtModelRate(m, *rig);
  ASSERT_TRUE(fs.ok()) << path << ": " << fs.status().ToString();
  int rows = 0;
  for (const auto& p : fs->pieces) {
    EXPECT_TRUE(p.data.allFinite()) << path;
    rows += static_cast<int>(p.data.rows());
  }
  EXPECT_EQ(rows, fs->num_frames) << path;
}

TEST(RealDataTest, EveryBandaiDataset1BvhParsesWithItsHeaderFrameCount) {
  NATMO_REQUIRE_SHARED_DATA("bandai-namco/dataset-1/data");
  auto files = FindMotionFiles({SharedData("bandai-namco/dataset-1/data")});
  ASSERT_TRUE(files.ok());
  ASSERT_EQ(files->size(), 174u);
  for (const auto& f : *files) {
    auto m = LoadMotionFile(f);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    EXPECT_EQ(m->num_frames, BvhHeaderFrames(f)) << f;
    EXPECT_DOUBLE_EQ(m->frame_rate, 30.0) << f;
    auto match = MatchAnyProfile(m->skeleton);
    ASSERT_TRUE(match.ok());
    EXPECT_EQ(match->profile_name, "bandai-namco");
    ExpectFiniteFeatures(*m, f);
  }
}

TEST(RealDataTest, EveryCmuAmcParsesWithItsProvenanceFrameCount) {
  NATMO_REQUIRE_SHARED_DATA("cmu/PROVENANCE.tsv");
  // PROVENANCE.tsv: file, source_repository, source_path, cmu_trial, frames_120hz, sha1.
  std::map<std::string, int> expected;
  std::ifstream in(SharedData("cmu/PROVENANCE.tsv"));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> cols;
    std::stringstream ss(line);
    std::string col;
    while (std::getline(ss, col, '\t')) cols.push_back(col);
    if (cols.size() >= 5 && cols[0].size() > 4 && cols[0].substr(cols[0].size() - 4) == ".amc")
      expected[cols[0]] = std::stoi(cols[4]);
  }
  ASSERT_EQ(expected.size(), 62u);
  int total = 0;
  for (const auto& [rel, frames] : expected) {
    const std::string path = SharedData("cmu/" + rel);
    auto m = LoadMotionFile(path);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    EXPECT_EQ(m->num_frames, frames) << rel;
    total += m->num_frames;
    ExpectFiniteFeatures(*m, path);
  }
  EXPECT_EQ(total, 93469);
}

struct GoldenRow {
  int frame;
  std::string joint;
  Eigen::Vector3d p;
};

std::map<std::string, std::vector<GoldenRow>> ReadGolden() {
  std::map<std::string, std::vector<GoldenRow>> out;
  std::ifstream in(SharedData("golden/positions.csv"));
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> c;
    std::stringstream ss(line);
    std::string col;
    while (std::getline(ss, col, ',')) c.push_back(col);
    if (c.size() != 6) continue;
    out[c[0]].push_back({std::stoi(c[1]), c[2], Eigen::Vector3d(std::stod(c[3]), std::stod(c[4]), std::stod(c[5]))});
  }
  return out;
}

TEST(RealDataTest, ForwardKinematicsReproducesGoldenPositions) {
  NATMO_REQUIRE_SHARED_DATA("golden/positions.csv");
  const auto golden = ReadGolden();
  ASSERT_EQ(golden.size(), 4u);
  int checked = 0;
  for (const auto& [clip, rows] : golden) {
    auto m = LoadMotionFile(SharedData(clip));
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    const bool asf = m->skeleton.source_format == SourceFormat::kAsfAmc;
    std::map<int, std::vector<Eigen::Vector3d>> cache;
    for (const auto& r : rows) {
      ASSERT_LT(r.frame, m->num_frames) << clip;
      if (!cache.count(r.frame)) {
        if (asf) {
          cache[r.frame] = SegmentEnds(*m, r.frame);  // CMU lists each bone's end
        } else {
          std::vector<Eigen::Quaterniond> rot;
          ForwardKinematics(*m, r.frame, &cache[r.frame], &rot);  // BVH lists joint origins
        }
      }
      const int j = m->skeleton.FindJoint(r.joint);
      ASSERT_GE(j, 0) << clip << ": no joint " << r.joint;
      const Eigen::Vector3d got = cache[r.frame][j];
      EXPECT_LT((got - r.p).cwiseAbs().maxCoeff(), 1e-4)
          << clip << " frame " << r.frame << " " << r.joint << ": got " << got.transpose() << " want "
          << r.p.transpose();
      ++checked;
    }
  }
  EXPECT_EQ(checked, 636);
}

}  // namespace
}  // namespace natmo
