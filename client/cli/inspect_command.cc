// natmo inspect FILE...: what natmo sees in a motion file (skeleton, the joint mapping onto
// the canonical body and why, what was ignored, rest pose and units, frames, rate,
// duration, hemisphere pieces, feature sizes per group).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <optional>
#include <nlohmann/json.hpp>

#include "client/cli/commands.h"
#include "client/cli/remote.h"
#include "core/features/features.h"
#include "core/features/groups.h"
#include "core/motion/motion_file.h"
#include "core/motion/profile.h"
#include "core/motion/reader.h"
#include "core/motion/resample.h"
#include "core/retarget/retarget.h"

namespace natmo::cli {
namespace {

struct InspectOptions {
  std::vector<std::string> files;
  MotionFileOptions motion;
  std::string profile;
  bool json = false;
  bool tree = false;
};

Result<nlohmann::json> Inspect(const std::string& path, const InspectOptions& o) {
  NATMO_ASSIGN_OR_RETURN(Motion motion, LoadMotionFile(path, o.motion));
  NATMO_ASSIGN_OR_RETURN(std::vector<AnimationInfo> animations, ListAnimations(path, o.motion));
  std::optional<SkeletonProfile> profile;
  if (!o.profile.empty()) {
    NATMO_ASSIGN_OR_RETURN(profile, FindProfile(o.profile));
  }
  RetargetOptions ro;
  ro.profile = profile ? &*profile : nullptr;
  auto rig = Retargeter::Create(motion.skeleton, ro, &motion);
  if (!rig.ok()) return rig.status().WithContext(path);
  std::vector<std::string> warnings = motion.warnings;
  NATMO_ASSIGN_OR_RETURN(FeatureSequence fs, ExtractFeaturesAtModelRate(motion, *rig, &warnings));
  const Skeleton& sk = motion.skeleton;
  const JointMapping& map = rig->mapping();
  const auto joint_name = [&](int j) { return j >= 0 ? nlohmann::json(sk.joints[j].name) : nlohmann::json(nullptr); };
  nlohmann::json j;
  j["file"] = path;
  j["format"] = std::string(ReaderForPath(path)->format());
  nlohmann::json anims = nlohmann::json::array();
  for (size_t i = 0; i < animations.size(); ++i)
    anims.push_back({{"index", i},
                     {"name", animations[i].name},
                     {"duration_s", animations[i].duration_seconds},
                     {"keys", animations[i].keys},
                     {"frame_rate", animations[i].frame_rate}});
  j["animations"] = anims;
  j["animation"] = o.motion.animation.empty() ? nlohmann::json(0) : nlohmann::json(o.motion.animation);
  j["skeleton"] = {{"name", sk.name}, {"joints", sk.num_joints()}};
  nlohmann::json hierarchy = nlohmann::json::array();
  for (const auto& joint : sk.joints)
    hierarchy.push_back({{"name", joint.name}, {"parent", joint.parent >= 0 ? nlohmann::json(sk.joints[joint.parent].name) : nlohmann::json(nullptr)}});
  j["hierarchy"] = hierarchy;
  j["convention"] = map.convention;
  j["profile"] = map.profile;
  j["root"] = {{"joint", joint_name(map.root.joint)}, {"rule", MappingRuleName(map.root.rule)}, {"why", map.root.why}};
  nlohmann::json mapping = nlohmann::json::array();
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    const JointAssignment& a = map.joints[c];
    mapping.push_back({{"canonical", CanonicalJointName(c)},
                       {"joint", joint_name(a.joint)},
                       {"rule", MappingRuleName(a.rule)},
                       {"why", a.why}});
  }
  j["mapping"] = mapping;
  nlohmann::json ignored = nlohmann::json::array();
  for (int k : map.ignored) ignored.push_back(sk.joints[k].name);
  j["ignored_joints"] = ignored;
  nlohmann::json absent = nlohmann::json::array();
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (!rig->present()[c]) absent.push_back(CanonicalJointName(c));
  j["absent_canonical_joints"] = absent;
  j["rest_pose"] = {{"source", RestSourceName(rig->rest_source())}, {"detail", rig->rest_detail()}};
  j["meters_per_unit"] = rig->meters_per_unit();
  j["units"] = rig->units_source();
  j["frames"] = motion.num_frames;
  j["frame_rate"] = motion.frame_rate;
  j["duration_s"] = motion.duration_seconds();
  j["feature_rate"] = fs.frame_rate;
  j["feature_frames"] = fs.num_frames;
  nlohmann::json pieces = nlohmann::json::array();
  for (const auto& p : fs.pieces) pieces.push_back({{"start", p.start_frame}, {"frames", p.data.rows()}});
  j["pieces"] = pieces;
  j["warnings"] = warnings;
  j["feature_dims"] = kFeatureDims;
  nlohmann::json groups = nlohmann::json::array();
  for (const auto& g : FeatureGroups())
    groups.push_back({{"id", g.id},
                      {"name", g.name},
                      {"kind", GroupKindName(g.kind)},
                      {"dims", g.columns.size()},
                      {"active", GroupIsActive(g, rig->present())}});
  j["groups"] = groups;
  return j;
}

void PrintTree(const nlohmann::json& hierarchy, const nlohmann::json& parent, int depth) {
  for (const auto& joint : hierarchy)
    if (joint["parent"] == parent) {
      fmt::print("    {}{}\n", std::string(2 * depth, ' '), joint["name"].get<std::string>());
      PrintTree(hierarchy, joint["name"], depth + 1);
    }
}

void PrintText(const nlohmann::json& j, bool tree) {
  const auto str = [](const nlohmann::json& v) { return v.is_null() ? std::string("-") : v.get<std::string>(); };
  fmt::print("{}\n", j["file"].get<std::string>());
  fmt::print("  format      {}\n  skeleton    '{}' ({} joints){}{}\n", j["format"].get<std::string>(),
             j["skeleton"]["name"].get<std::string>(), j["skeleton"]["joints"].get<int>(),
             j["convention"].get<std::string>().empty() ? "" : ", names like " + j["convention"].get<std::string>(),
             j["profile"].get<std::string>().empty() ? "" : ", profile " + j["profile"].get<std::string>());
  const std::string format = j["format"].get<std::string>();
  if (j["animations"].size() > 1 || (format != "bvh" && format != "amc" && format != "npz")) {
    fmt::print("  animations  {} (reading {}; choose with --animation NAME|INDEX)\n", j["animations"].size(),
               j["animation"].dump());
    for (const auto& a : j["animations"])
      fmt::print("    [{}] {:<28} {:.2f} s, {} keys, sampled at {:.4g} Hz\n", a["index"].get<int>(),
                 a["name"].get<std::string>().empty() ? "(unnamed)" : a["name"].get<std::string>(),
                 a["duration_s"].get<double>(), a["keys"].get<int>(), a["frame_rate"].get<double>());
  }
  if (tree) {
    fmt::print("  hierarchy\n");
    PrintTree(j["hierarchy"], nullptr, 0);
  }
  fmt::print("  root        {:<22} {:<9} {}\n", str(j["root"]["joint"]), j["root"]["rule"].get<std::string>(),
             j["root"]["why"].get<std::string>());
  for (const auto& m : j["mapping"])
    fmt::print("  {:<11} {:<22} {:<9} {}\n", m["canonical"].get<std::string>(), str(m["joint"]), m["rule"].get<std::string>(),
               m["why"].get<std::string>());
  if (!j["ignored_joints"].empty()) {
    std::string list;
    for (const auto& n : j["ignored_joints"]) list += (list.empty() ? "" : ", ") + n.get<std::string>();
    fmt::print("  ignored     {} joint(s): {}\n", j["ignored_joints"].size(), list);
  }
  if (!j["absent_canonical_joints"].empty()) fmt::print("  absent      {}\n", j["absent_canonical_joints"].dump());
  fmt::print("  rest pose   {}: {}\n", j["rest_pose"]["source"].get<std::string>(), j["rest_pose"]["detail"].get<std::string>());
  fmt::print("  units       {:.6g} m per unit ({})\n", j["meters_per_unit"].get<double>(), j["units"].get<std::string>());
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
  CLI::App* cmd = app.add_subcommand("inspect", "Show the skeleton, its mapping onto the canonical body (joint, rule, why), ignored joints, rest pose, units, frames, pieces and feature groups");
  cmd->add_option("files", opts->files, "Motion files (" + ReaderExtensions() + ")")->required();
  AddMotionFileOptions(cmd, &opts->motion);
  cmd->add_option("--profile", opts->profile, "Skeleton profile name or file: overrides automatic joint mapping");
  cmd->add_flag("--json", opts->json, "Print JSON (one array of objects)");
  cmd->add_flag("--tree", opts->tree, "Show the skeleton's hierarchy too");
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
      else PrintText(*r, opts->tree);
    }
    // Joint names are file bytes (Latin-1 in old files): JSON output stays valid UTF-8.
    if (opts->json) std::cout << all.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  });
}

}  // namespace natmo::cli
