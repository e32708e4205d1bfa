// natmo inspect FILE...: what natmo sees in a motion file (skeleton, profile, frames,
// rate, duration, hemisphere pieces, feature sizes per group).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "client/cli/commands.h"
#include "client/cli/remote.h"
#include "core/features/features.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "core/motion/profile.h"
#include "core/motion/resample.h"

namespace natmo::cli {
namespace {

struct InspectOptions {
  std::vector<std::string> files;
  MotionFileOptions motion;
  std::string profile;
  bool json = false;
};

Result<nlohmann::json> Inspect(const std::string& path, const InspectOptions& o) {
  NATMO_ASSIGN_OR_RETURN(Motion motion, LoadMotionFile(path, o.motion));
  ProfileMatch match;
  if (o.profile.empty()) {
    NATMO_ASSIGN_OR_RETURN(match, MatchAnyProfile(motion.skeleton));
  } else {
    NATMO_ASSIGN_OR_RETURN(SkeletonProfile p, FindProfile(o.profile));
    NATMO_ASSIGN_OR_RETURN(match, MatchProfile(p, motion.skeleton));
  }
  NATMO_ASSIGN_OR_RETURN(FeatureSequence fs, ExtractFeaturesAtModelRate(motion, match));
  nlohmann::json j;
  j["file"] = path;
  j["format"] = motion.skeleton.source_format == SourceFormat::kBvh ? "bvh" : "asf/amc";
  j["skeleton"] = {{"name", motion.skeleton.name}, {"joints", motion.skeleton.num_joints()}};
  j["profile"] = match.profile_name;
  j["meters_per_unit"] = match.meters_per_unit;
  nlohmann::json absent = nlohmann::json::array();
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (!match.present(c)) absent.push_back(CanonicalJointName(c));
  j["absent_canonical_joints"] = absent;
  j["frames"] = motion.num_frames;
  j["frame_rate"] = motion.frame_rate;
  j["duration_s"] = motion.duration_seconds();
  j["feature_rate"] = fs.frame_rate;
  j["feature_frames"] = fs.num_frames;
  nlohmann::json pieces = nlohmann::json::array();
  for (const auto& p : fs.pieces) pieces.push_back({{"start", p.start_frame}, {"frames", p.data.rows()}});
  j["pieces"] = pieces;
  j["warnings"] = motion.warnings;
  j["feature_dims"] = kFeatureDims;
  nlohmann::json groups = nlohmann::json::array();
  for (const auto& g : FeatureGroups())
    groups.push_back({{"id", g.id},
                      {"name", g.name},
                      {"kind", GroupKindName(g.kind)},
                      {"dims", g.columns.size()},
                      {"active", GroupIsActive(g, match)}});
  j["groups"] = groups;
  return j;
}

void PrintText(const nlohmann::json& j) {
  fmt::print("{}\n", j["file"].get<std::string>());
  fmt::print("  format      {}\n  skeleton    '{}' ({} joints), profile {}\n", j["format"].get<std::string>(),
             j["skeleton"]["name"].get<std::string>(), j["skeleton"]["joints"].get<int>(),
             j["profile"].get<std::string>());
  if (!j["absent_canonical_joints"].empty())
    fmt::print("  absent      {}\n", j["absent_canonical_joints"].dump());
  fmt::print("  frames      {} at {:.4g} Hz ({:.2f} s); {} feature frames at {:.4g} Hz\n", j["frames"].get<int>(),
             j["frame_rate"].get<double>(), j["duration_s"].get<double>(), j["feature_frames"].get<int>(),
             j["feature_rate"].get<double>());
  for (const auto& w : j["warnings"]) fmt::print("  warning     {}\n", w.get<std::string>());
  fmt::print("  pieces      {}", j["pieces"].size());
  for (const auto& p : j["pieces"]) fmt::print(" [{}+{}]", p["start"].get<int>(), p["frames"].get<int>());
  fmt::print("\n  features    {} dims; groups:", j["feature_dims"].get<int>());
  int k = 0;
  for (const auto& g : j["groups"]) {
    fmt::print("{}{}={}{}", k++ % 6 == 0 ? "\n    " : "  ", g["name"].get<std::string>(), g["dims"].get<int>(),
               g["active"].get<bool>() ? "" : "(off)");
  }
  fmt::print("\n");
}

}  // namespace

void AddInspectCommand(CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<InspectOptions>();
  CLI::App* cmd = app.add_subcommand("inspect", "Show skeleton, profile, frames, rate, pieces and feature groups");
  cmd->add_option("files", opts->files, "Motion files (.bvh, .amc)")->required();
  AddMotionFileOptions(cmd, &opts->motion);
  cmd->add_option("--profile", opts->profile, "Skeleton profile name or file (default: detect)");
  cmd->add_flag("--json", opts->json, "Print JSON (one array of objects)");
  cmd->callback([opts, exit_code] {
    nlohmann::json all = nlohmann::json::array();
    for (const auto& f : opts->files) {
      auto r = Inspect(f, *opts);
      if (!r.ok()) {
        *exit_code = kExitError;
        if (opts->json) all.push_back({{"file", f}, {"error", r.status().ToString()}});
        else std::cerr << "natmo inspect: " << r.status().ToString() << "\n";
        continue;
      }
      if (opts->json) all.push_back(*r);
      else PrintText(*r);
    }
    if (opts->json) std::cout << all.dump(2) << "\n";
  });
}

}  // namespace natmo::cli
