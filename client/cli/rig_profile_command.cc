// natmo rig-profile FILE...: a profile for one rig, estimated from many of its clips, for
// rigs whose zero pose is no T-pose (joint-oriented rigs: Bandai-Namco's, Unreal's, most
// game rigs exported to BVH). Without a profile natmo estimates such a rig's segment rolls
// from each clip alone, so its scores depend a little on the clip; the profile fixes the
// rig's T-pose once, from all of them (rest_rotations), with its joint names, root and
// units. profiles/bandai-namco.json is this command's output on Bandai-Namco dataset-1.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "client/cli/commands.h"
#include "client/cli/remote.h"
#include "core/common/file_util.h"
#include "core/motion/motion_file.h"
#include "core/retarget/retarget.h"

namespace natmo::cli {
namespace {

struct RigProfileOptions {
  std::vector<std::string> files;
  MotionFileOptions motion;
  std::string name = "my-rig";
  std::string base;  // a profile whose names override mapping and whose other fields carry over
  std::string out;
  int sample_frames = 20000;
};

// Same joint names and parents: clips of one rig.
Status CheckSameRig(const Skeleton& a, const Skeleton& b, const std::string& file) {
  if (a.num_joints() != b.num_joints())
    return FailedPrecondition(fmt::format("{}: {} joints, the first file's rig has {}: give clips of one rig", file,
                                          b.num_joints(), a.num_joints()));
  for (int j = 0; j < a.num_joints(); ++j)
    if (a.joints[j].name != b.joints[j].name || a.joints[j].parent != b.joints[j].parent)
      return FailedPrecondition(fmt::format("{}: joint {} is '{}', the first file's is '{}': give clips of one rig",
                                            file, j, b.joints[j].name, a.joints[j].name));
  return Status::Ok();
}

Result<nlohmann::json> Estimate(const RigProfileOptions& o) {
  std::vector<Motion> clips;
  clips.reserve(o.files.size());
  for (size_t i = 0; i < o.files.size(); ++i) {
    NATMO_ASSIGN_OR_RETURN(Motion m, LoadMotionFile(o.files[i], o.motion));
    if (!clips.empty()) NATMO_RETURN_IF_ERROR(CheckSameRig(clips[0].skeleton, m.skeleton, o.files[i]));
    clips.push_back(std::move(m));
    if ((i + 1) % 50 == 0 || i + 1 == o.files.size()) spdlog::info("read {}/{} clips", i + 1, o.files.size());
  }
  if (clips.empty()) return InvalidArgument("no clips");
  std::optional<SkeletonProfile> base;
  nlohmann::json out = nlohmann::json::object();
  if (!o.base.empty()) {
    NATMO_ASSIGN_OR_RETURN(base, FindProfile(o.base));
    out = nlohmann::json::parse(base->json);  // its description, reference rotations, ...
  }
  std::vector<const Motion*> pointers;
  int64_t frames = 0;
  for (const auto& m : clips) pointers.push_back(&m), frames += m.num_frames;
  // The profile is for the rig's own zero pose: a base's rest rotations are not reused.
  SkeletonProfile names_only;
  if (base) {
    names_only = *base;
    names_only.rest_rotations.clear();
  }
  RetargetOptions ro;
  ro.profile = base ? &names_only : nullptr;
  ro.sample_frames = o.sample_frames;
  NATMO_ASSIGN_OR_RETURN(Retargeter rig, Retargeter::CreateFromClips(clips[0].skeleton, ro, pointers));
  spdlog::info("rest pose: {}: {}", RestSourceName(rig.rest_source()), rig.rest_detail());
  const Skeleton& sk = clips[0].skeleton;
  const JointMapping& map = rig.mapping();
  out["name"] = o.name;
  if (!base)
    out["description"] = fmt::format("estimated by `natmo rig-profile` from {} clips ({} frames)", clips.size(), frames);
  out["meters_per_unit"] = rig.meters_per_unit();
  out["root"] = {sk.joints[map.root.joint].name};
  nlohmann::json joints = nlohmann::json::object();
  for (int c = 0; c < kNumCanonicalJoints; ++c) {
    const JointAssignment& a = map.joints[c];
    // A joint the rig lacks (shared or absent) is null: natmo shares or drops it as usual.
    joints[std::string(CanonicalJointName(c))] =
        a.joint >= 0 && a.rule != MappingRule::kShared ? nlohmann::json::array({sk.joints[a.joint].name}) : nlohmann::json(nullptr);
  }
  out["joints"] = joints;
  nlohmann::json rest = nlohmann::json::object();
  if (rig.rest_source() == RestSource::kEstimated) {
    const auto tpose = rig.TPose(sk, pointers);
    for (int j = 0; j < sk.num_joints(); ++j) {
      const auto& q = tpose[j];
      rest[sk.joints[j].name] = {std::round(q.w() * 1e9) / 1e9, std::round(q.x() * 1e9) / 1e9,
                                 std::round(q.y() * 1e9) / 1e9, std::round(q.z() * 1e9) / 1e9};
    }
    out["rest_rotations"] = rest;
  } else {
    spdlog::info("the rig's zero pose is already a T- or A-pose: the profile needs no rest_rotations");
    out.erase("rest_rotations");
  }
  return out;
}

}  // namespace

void AddRigProfileCommand(CLI::App& app, int* exit_code) {
  auto opts = std::make_shared<RigProfileOptions>();
  CLI::App* cmd = app.add_subcommand(
      "rig-profile",
      "Estimate one rig's profile (joint names, units, and the T-pose of a rig whose zero pose is none) from many of its clips");
  cmd->add_option("files", opts->files, "Clips of one rig (any format natmo reads)")->required();
  AddMotionFileOptions(cmd, &opts->motion);
  cmd->add_option("--name", opts->name, "The profile's name")->capture_default_str();
  cmd->add_option("--profile", opts->base, "A profile (name or file) whose joint names to keep and fields to carry over");
  cmd->add_option("--sample-frames", opts->sample_frames, "Frames read from the clips, evenly spaced")->capture_default_str();
  cmd->add_option("-o,--out", opts->out, "Write the profile here (default: standard output)");
  cmd->callback([opts, exit_code] {
    auto r = Estimate(*opts);
    if (!r.ok()) {
      std::cerr << "natmo rig-profile: " << r.status().ToString() << "\n";
      *exit_code = kExitError;
      return;
    }
    const std::string text = r->dump(2) + "\n";
    if (opts->out.empty()) {
      std::cout << text;
      return;
    }
    const Status s = WriteFileAtomic(opts->out, text);
    if (!s.ok()) {
      std::cerr << "natmo rig-profile: " << s.ToString() << "\n";
      *exit_code = kExitError;
    }
  });
}

}  // namespace natmo::cli
