// natmo-testset: builds a labeled natural/unnatural test set from held-out natural clips.
//   natmo-testset --data HELDOUT_DIR --out testset/ --seed 1
// Writes testset/clips/<category>__<source>.bvh and testset/manifest.csv
// (path,label,category,source,parameters), deterministic for a seed.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <map>

#include "core/common/file_util.h"
#include "core/eval/testset.h"
#include "core/motion/bvh.h"
#include "core/motion/motion_file.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  CLI::App app{"natmo-testset - labeled natural/unnatural test clips from held-out natural motion"};
  std::vector<std::string> data;
  std::string out, profile_name, asf;
  double amc_rate = 120.0;
  uint64_t seed = 1;
  int max_clips = 0;
  std::vector<std::string> categories;
  std::vector<int> bad_blend = {1, 3};
  app.add_option("--data", data, "Held-out natural clips (directories or files)")->required();
  app.add_option("--out", out, "Output directory")->required();
  app.add_option("--seed", seed, "Random seed")->capture_default_str();
  app.add_option("--profile", profile_name, "Skeleton profile (default: detect)");
  app.add_option("--asf", asf, "Skeleton for .amc files");
  app.add_option("--amc-rate", amc_rate, "Capture rate of .amc files")->capture_default_str();
  app.add_option("--max-clips", max_clips, "Use at most this many source clips (0: all)");
  app.add_option("--categories", categories, "Only these categories (default: all)");
  app.add_option("--bad-blend-frames", bad_blend,
                 "Shortest and longest blend of a bad transition, in the clips' frames (the paper's: 1 3)")
      ->expected(2)
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  spdlog::set_default_logger(spdlog::stderr_color_mt("natmo-testset"));
  if (bad_blend[0] > bad_blend[1])
    return spdlog::error("--bad-blend-frames {} {}: the shortest is longer than the longest", bad_blend[0], bad_blend[1]),
           2;
  for (const auto& c : categories)
    if (std::find(natmo::TestCategories().begin(), natmo::TestCategories().end(), c) == natmo::TestCategories().end()) {
      spdlog::error("unknown category '{}'", c);
      return 2;
    }
  auto files = natmo::FindMotionFiles(data);
  if (!files.ok()) return spdlog::error("{}", files.status().ToString()), 2;
  if (max_clips > 0 && static_cast<int>(files->size()) > max_clips) {
    // An even spread over the sorted list keeps every kind of content.
    std::vector<std::string> picked;
    for (int i = 0; i < max_clips; ++i) picked.push_back((*files)[i * files->size() / max_clips]);
    *files = picked;
  }
  std::vector<natmo::SourceClip> sources;
  natmo::MotionFileOptions mo;
  mo.asf_path = asf;
  mo.amc_frame_rate = amc_rate;
  for (const auto& f : *files) {
    auto m = natmo::LoadMotionFile(f, mo);
    if (!m.ok()) return spdlog::error("{}", m.status().ToString()), 2;
    natmo::Result<natmo::ProfileMatch> match = natmo::MatchAnyProfile(m->skeleton);
    if (!profile_name.empty()) {
      auto p = natmo::FindProfile(profile_name);
      if (!p.ok()) return spdlog::error("{}", p.status().ToString()), 2;
      match = natmo::MatchProfile(*p, m->skeleton);
    }
    if (!match.ok()) return spdlog::error("{}: {}", f, match.status().ToString()), 2;
    sources.push_back({fs::path(f).stem().string(), std::move(m).value(), *match});
  }
  natmo::TestSetOptions o;
  o.seed = seed;
  o.categories = categories;
  o.bad_blend_min = bad_blend[0];
  o.bad_blend_max = bad_blend[1];
  auto set = natmo::BuildTestSet(sources, o);
  if (!set.ok()) return spdlog::error("{}", set.status().ToString()), 2;
  fs::create_directories(fs::path(out) / "clips");
  std::string manifest = "path,label,category,source,parameters\n";
  std::map<std::string, int> counts;
  for (const auto& t : *set) {
    const std::string rel = "clips/" + t.name + ".bvh";
    if (auto s = natmo::WriteFileAtomic((fs::path(out) / rel).string(), natmo::WriteBvh(t.motion)); !s.ok())
      return spdlog::error("{}", s.ToString()), 2;
    manifest += rel + "," + (t.natural ? "natural" : "unnatural") + "," + t.category + "," + t.source + "," + t.parameters + "\n";
    ++counts[t.category];
  }
  if (auto s = natmo::WriteFileAtomic((fs::path(out) / "manifest.csv").string(), manifest); !s.ok())
    return spdlog::error("{}", s.ToString()), 2;
  for (const auto& [c, n] : counts) spdlog::info("{:<16} {} clips", c, n);
  spdlog::info("wrote {} clips and {}/manifest.csv from {} sources (seed {})", set->size(), out, sources.size(), seed);
  return 0;
}
