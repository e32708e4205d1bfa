#include "core/eval/foreign_rig.h"

#include <fmt/format.h>

#include <cmath>
#include <functional>
#include <map>

#include "core/retarget/canonical_body.h"

namespace natmo {

std::string_view ForeignRigName(ForeignRig rig) {
  switch (rig) {
    case ForeignRig::kMixamoCentimetres: return "mixamo-cm";
    case ForeignRig::kAPoseBentKneesMetres: return "apose-bentknees-m";
    case ForeignRig::kFewerJointsFingersTwists: return "fewer-joints-fingers-twists";
    case ForeignRig::kUnrealJointOriented: return "unreal-joint-oriented";
  }
  return "?";
}

std::vector<int> MergedCanonicalJoints(ForeignRig rig) {
  if (rig == ForeignRig::kFewerJointsFingersTwists)
    return {kLowerBack, kUpperBack, kThorax, kLowerNeck, kUpperNeck, kHead};
  return {};
}

namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;

// One joint of a rig: which CMU joint it follows (world rotation) and where it sits
// (a CMU joint's origin, or a point `fraction` of the way to another's).
struct RigJoint {
  std::string name;
  std::string parent;  // "" for the rig's root
  std::string follow;  // CMU joint whose world rotation it has; "" = static (identity)
  std::string at;      // CMU joint whose origin it sits at; "" = the origin
  std::string toward = "";
  double fraction = 0.0;
  bool end = false;  // a leaf: its end site is `follow`'s bone end (CMU end_offset)
};

Quat Rx(double deg) { return Quat(Eigen::AngleAxisd(deg * M_PI / 180, Vec3::UnitX())); }
Quat Rz(double deg) { return Quat(Eigen::AngleAxisd(deg * M_PI / 180, Vec3::UnitZ())); }

std::vector<RigJoint> Limbs(const std::function<std::string(const std::string& role, bool left)>& name,
                            const std::string& pelvis, const std::string& chest, bool fingers) {
  std::vector<RigJoint> j;
  for (bool left : {true, false}) {
    const std::string s = left ? "l" : "r";
    j.push_back({name("thigh", left), pelvis, s + "femur", s + "femur"});
    j.push_back({name("shin", left), name("thigh", left), s + "tibia", s + "tibia"});
    j.push_back({name("foot", left), name("shin", left), s + "foot", s + "foot"});
    j.push_back({name("toe", left), name("foot", left), s + "toes", s + "toes", "", 0, true});
  }
  for (bool left : {true, false}) {
    const std::string s = left ? "l" : "r";
    j.push_back({name("clavicle", left), chest, s + "clavicle", s + "clavicle"});
    j.push_back({name("upperarm", left), name("clavicle", left), s + "humerus", s + "humerus"});
    j.push_back({name("forearm", left), name("upperarm", left), s + "radius", s + "radius"});
    j.push_back({name("hand", left), name("forearm", left), s + "hand", s + "hand", "", 0, !fingers});
    if (fingers) j.push_back({name("finger", left), name("hand", left), s + "fingers", s + "fingers", "", 0, true});
  }
  return j;
}

struct RigSpec {
  std::vector<RigJoint> joints;
  double meters_per_unit = 1.0;
  std::vector<Axis> order;
  // The rig's rest orientation of each joint relative to CMU's rest (by rig joint name);
  // identity where absent.
  std::function<Quat(const std::string& name, const Vec3& bone)> rest = [](const std::string&, const Vec3&) {
    return Quat::Identity();
  };
};

RigSpec Spec(ForeignRig rig) {
  RigSpec spec;
  switch (rig) {
    case ForeignRig::kMixamoCentimetres: {
      const auto n = [](const std::string& role, bool left) {
        static const std::map<std::string, std::string> names = {
            {"thigh", "UpLeg"},   {"shin", "Leg"},  {"foot", "Foot"},       {"toe", "ToeBase"},
            {"clavicle", "Shoulder"}, {"upperarm", "Arm"}, {"forearm", "ForeArm"}, {"hand", "Hand"},
            {"finger", "HandIndex1"}};
        return std::string("mixamorig:") + (left ? "Left" : "Right") + names.at(role);
      };
      spec.joints = {{"mixamorig:Hips", "", "root", "root"},
                     {"mixamorig:Spine", "mixamorig:Hips", "lowerback", "lowerback"},
                     {"mixamorig:Spine1", "mixamorig:Spine", "upperback", "upperback"},
                     {"mixamorig:Spine2", "mixamorig:Spine1", "thorax", "thorax"},
                     {"mixamorig:Neck", "mixamorig:Spine2", "lowerneck", "lowerneck"},
                     {"mixamorig:Neck1", "mixamorig:Neck", "upperneck", "upperneck"},
                     {"mixamorig:Head", "mixamorig:Neck1", "head", "head", "", 0, true}};
      for (auto& j : Limbs(n, "mixamorig:Hips", "mixamorig:Spine2", true)) spec.joints.push_back(j);
      spec.meters_per_unit = 0.01;
      spec.order = {Axis::kX, Axis::kY, Axis::kZ};
      break;
    }
    case ForeignRig::kAPoseBentKneesMetres: {
      const auto n = [](const std::string& role, bool left) {
        static const std::map<std::string, std::string> names = {
            {"thigh", "Thigh"},       {"shin", "Calf"},         {"foot", "Foot"},        {"toe", "Toe0"},
            {"clavicle", "Clavicle"}, {"upperarm", "UpperArm"}, {"forearm", "Forearm"}, {"hand", "Hand"},
            {"finger", "Finger0"}};
        return std::string("Bip01_") + (left ? "L_" : "R_") + names.at(role);
      };
      spec.joints = {{"Bip01_Pelvis", "", "root", "root"},
                     {"Bip01_Spine", "Bip01_Pelvis", "lowerback", "lowerback"},
                     {"Bip01_Spine1", "Bip01_Spine", "upperback", "upperback"},
                     {"Bip01_Spine2", "Bip01_Spine1", "thorax", "thorax"},
                     {"Bip01_Neck", "Bip01_Spine2", "lowerneck", "lowerneck"},
                     {"Bip01_Neck1", "Bip01_Neck", "upperneck", "upperneck"},
                     {"Bip01_Head", "Bip01_Neck1", "head", "head", "", 0, true}};
      for (auto& j : Limbs(n, "Bip01_Pelvis", "Bip01_Spine2", true)) spec.joints.push_back(j);
      spec.meters_per_unit = 1.0;
      spec.order = {Axis::kY, Axis::kX, Axis::kZ};
      // Arms 40 degrees down about the forward axis; thighs 15 degrees forward and shins
      // 15 back about the lateral axis (knees bent 30 degrees); feet flat.
      spec.rest = [](const std::string& name, const Vec3&) {
        const bool left = name.find("_L_") != std::string::npos;
        for (const char* arm : {"UpperArm", "Forearm", "Hand", "Finger0"})
          if (name.find(arm) != std::string::npos) return Rz(left ? -40 : 40);
        if (name.find("Thigh") != std::string::npos) return Rx(-15);
        if (name.find("Calf") != std::string::npos) return Rx(15);
        return Quat::Identity();
      };
      break;
    }
    case ForeignRig::kFewerJointsFingersTwists: {
      const auto n = [](const std::string& role, bool left) {
        static const std::map<std::string, std::string> names = {
            {"thigh", "UpperLeg"},    {"shin", "LowerLeg"},     {"foot", "Foot"},          {"toe", "Toes"},
            {"clavicle", "Shoulder"}, {"upperarm", "UpperArm"}, {"forearm", "LowerArm"}, {"hand", "Hand"},
            {"finger", "IndexProximal"}};
        return std::string(left ? "Left" : "Right") + names.at(role);
      };
      // One spine joint, at the chest (CMU's thorax: the lower back is rigid with the hips),
      // and one neck joint, at the neck's base, turning as its top does.
      spec.joints = {{"Hips", "", "root", "root"},
                     {"Spine", "Hips", "thorax", "thorax"},
                     {"Neck", "Spine", "upperneck", "lowerneck"},
                     {"Head", "Neck", "head", "head", "", 0, true}};
      for (auto& j : Limbs(n, "Hips", "Spine", true)) spec.joints.push_back(j);
      for (bool left : {true, false}) {
        const std::string s = left ? "l" : "r", side = left ? "Left" : "Right";
        spec.joints.push_back({side + "IndexIntermediate", side + "IndexProximal", s + "fingers", s + "fingers", s + "fingers_end", 0.5, true});
        spec.joints.push_back({side + "ThumbProximal", side + "Hand", s + "thumb", s + "thumb", "", 0, true});
        spec.joints.push_back({side + "UpperArmTwist", side + "UpperArm", s + "humerus", s + "humerus", s + "radius", 0.4});
        spec.joints.push_back({side + "LowerArmTwist", side + "LowerArm", s + "radius", s + "radius", s + "wrist", 0.5});
      }
      spec.meters_per_unit = 0.001;
      spec.order = {Axis::kY, Axis::kZ, Axis::kX};
      break;
    }
    case ForeignRig::kUnrealJointOriented: {
      const auto n = [](const std::string& role, bool left) {
        static const std::map<std::string, std::string> names = {
            {"thigh", "thigh"},       {"shin", "calf"},         {"foot", "foot"},          {"toe", "ball"},
            {"clavicle", "clavicle"}, {"upperarm", "upperarm"}, {"forearm", "lowerarm"}, {"hand", "hand"},
            {"finger", "index_01"}};
        return names.at(role) + (left ? "_l" : "_r");
      };
      spec.joints = {{"root", "", "", ""},
                     {"pelvis", "root", "root", "root"},
                     {"spine_01", "pelvis", "lowerback", "lowerback"},
                     {"spine_02", "spine_01", "upperback", "upperback"},
                     {"spine_03", "spine_02", "thorax", "thorax"},
                     {"neck_01", "spine_03", "lowerneck", "lowerneck"},
                     {"neck_02", "neck_01", "upperneck", "upperneck"},
                     {"head", "neck_02", "head", "head", "", 0, true}};
      for (auto& j : Limbs(n, "pelvis", "spine_03", true)) spec.joints.push_back(j);
      for (bool left : {true, false}) {
        const std::string s = left ? "l" : "r", side = left ? "_l" : "_r";
        spec.joints.push_back({"upperarm_twist_01" + side, "upperarm" + side, s + "humerus", s + "humerus", s + "radius", 0.4});
        spec.joints.push_back({"lowerarm_twist_01" + side, "lowerarm" + side, s + "radius", s + "radius", s + "wrist", 0.5});
      }
      spec.joints.push_back({"ik_foot_root", "root", "", ""});
      spec.joints.push_back({"ik_foot_l", "ik_foot_root", "lfoot", "lfoot"});
      spec.joints.push_back({"ik_foot_r", "ik_foot_root", "rfoot", "rfoot"});
      spec.meters_per_unit = 0.01;
      spec.order = {Axis::kZ, Axis::kY, Axis::kX};
      // Joint-oriented: each bone along its joint's +X in the zero pose, rolled by an
      // amount that differs from joint to joint; the pelvis turned arbitrarily.
      spec.rest = [](const std::string& name, const Vec3& bone) {
        if (name == "root" || name.rfind("ik_", 0) == 0) return Quat::Identity();
        if (name == "pelvis") return (Rz(90) * Rx(-90) * Rz(25)).normalized();
        const double roll = static_cast<double>(std::hash<std::string>{}(name) % 360);
        return (Rx(roll) * Quat::FromTwoVectors(bone, Vec3::UnitX())).normalized();
      };
      break;
    }
  }
  return spec;
}

}  // namespace

Result<ForeignClip> ReexpressOnRig(const Motion& source, ForeignRig rig) {
  const Skeleton& src = source.skeleton;
  const RigSpec spec = Spec(rig);
  if (!(src.meters_per_unit > 0)) return InvalidArgument("the source clip has no units (an ASF skeleton has)");
  const double k = src.meters_per_unit / spec.meters_per_unit;  // source units -> rig units
  // CMU joints by name; "lfingers_end" is lfingers' bone end.
  const auto find = [&](const std::string& name, int* out) -> Status {
    if (name.empty()) return (*out = -1, Status::Ok());
    const std::string base = name.size() > 4 && name.compare(name.size() - 4, 4, "_end") == 0 ? name.substr(0, name.size() - 4) : name;
    *out = src.FindJoint(base);
    if (*out < 0) return InvalidArgument("the source clip is not a CMU ASF clip: it has no joint '" + base + "'");
    return Status::Ok();
  };
  const int nj = static_cast<int>(spec.joints.size());
  std::vector<int> follow(nj), at(nj), toward(nj), parent(nj, -1);
  for (int j = 0; j < nj; ++j) {
    const RigJoint& r = spec.joints[j];
    NATMO_RETURN_IF_ERROR(find(r.follow, &follow[j]));
    NATMO_RETURN_IF_ERROR(find(r.at, &at[j]));
    NATMO_RETURN_IF_ERROR(find(r.toward, &toward[j]));
    for (int p = 0; p < j; ++p)
      if (spec.joints[p].name == r.parent) parent[j] = p;
    if (!r.parent.empty() && parent[j] < 0) return Internal("rig table: '" + r.parent + "' must come before '" + r.name + "'");
  }
  // The source's rest pose (every rotation identity) and frames (world positions, rotations).
  std::vector<Vec3> rest_pos;
  std::vector<Quat> rest_rot;
  const Motion rest = MakeRestMotion(src, source.frame_rate, 1);
  ForwardKinematics(rest, 0, &rest_pos, &rest_rot);
  const auto bone_end = [&](int s) { return s >= 0 && src.joints[s].end_offset ? *src.joints[s].end_offset : Vec3::Zero(); };
  const auto place = [&](int j, const std::vector<Vec3>& pos, const std::vector<Quat>& rot) -> Vec3 {
    if (at[j] < 0) return Vec3::Zero();
    const Vec3 a = pos[at[j]];
    if (spec.joints[j].toward.empty()) return a;
    const bool end = spec.joints[j].toward.size() > 4 && spec.joints[j].toward.substr(spec.joints[j].toward.size() - 4) == "_end";
    const Vec3 b = end ? Vec3(pos[toward[j]] + rot[toward[j]] * bone_end(toward[j])) : pos[toward[j]];
    return a + spec.joints[j].fraction * (b - a);
  };
  // Each rig joint's rest orientation relative to CMU's rest, from the bone it drives.
  std::vector<Quat> rest_frame(nj);
  for (int j = 0; j < nj; ++j) {
    Vec3 bone = Vec3::Zero();
    for (int c = j + 1; c < nj && bone.norm() == 0; ++c)
      if (parent[c] == j && spec.joints[c].toward.empty() && at[c] >= 0) bone = place(c, rest_pos, rest_rot) - place(j, rest_pos, rest_rot);
    if (bone.norm() == 0 && spec.joints[j].end) bone = bone_end(follow[j]);
    if (bone.norm() == 0) bone = Vec3::UnitY();
    rest_frame[j] = spec.rest(spec.joints[j].name, bone.normalized());
  }

  ForeignClip out;
  out.meters_per_unit = spec.meters_per_unit;
  out.source_joint = at;
  for (int j = 0; j < nj; ++j)
    if (!spec.joints[j].toward.empty()) out.source_joint[j] = -1;  // between two joints
  Motion& m = out.motion;
  m.frame_rate = source.frame_rate;
  m.num_frames = source.num_frames;
  m.skeleton.source_format = SourceFormat::kBvh;
  m.skeleton.name = std::string(ForeignRigName(rig));
  // Rest offsets: the zero pose is CMU's rest with each segment turned by its rest frame.
  for (int j = 0; j < nj; ++j) {
    Joint jt;
    jt.name = spec.joints[j].name;
    jt.parent = parent[j];
    const Vec3 here = place(j, rest_pos, rest_rot);
    jt.offset = parent[j] < 0 ? Vec3(here * k)
                              : Vec3(rest_frame[parent[j]] * (here - place(parent[j], rest_pos, rest_rot)) * k);
    if (spec.joints[j].end) jt.end_offset = rest_frame[j] * bone_end(follow[j]) * k;
    m.skeleton.joints.push_back(jt);
  }
  // Frames: world rotation W_follow * rest^-1, world position of `at`; the local rotation
  // and translation follow. A joint whose translation changes gets position channels.
  m.rotations.resize(static_cast<size_t>(m.num_frames) * nj);
  m.translations.resize(static_cast<size_t>(m.num_frames) * nj);
  std::vector<Vec3> pos;
  std::vector<Quat> rot;
  std::vector<Quat> world(nj);
  std::vector<Vec3> where(nj);
  std::vector<bool> moves(nj, false);
  moves[0] = true;
  for (int f = 0; f < m.num_frames; ++f) {
    ForwardKinematics(source, f, &pos, &rot);
    for (int j = 0; j < nj; ++j) {
      world[j] = follow[j] < 0 ? Quat::Identity() : Quat(rot[follow[j]] * rest_frame[j].conjugate()).normalized();
      where[j] = place(j, pos, rot) * k;
      const int p = parent[j];
      m.rotation(f, j) = p < 0 ? world[j] : Quat(world[p].conjugate() * world[j]).normalized();
      m.translation(f, j) = p < 0 ? where[j] : Vec3(world[p].conjugate() * (where[j] - where[p]));
      if ((m.translation(f, j) - m.skeleton.joints[j].offset).norm() > 1e-9 * (1.0 + m.skeleton.joints[j].offset.norm()))
        moves[j] = true;
    }
  }
  for (int j = 0; j < nj; ++j) {
    Joint& jt = m.skeleton.joints[j];
    if (moves[j])
      for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) jt.channels.push_back({Channel::Kind::kTranslation, a});
    for (Axis a : spec.order) jt.channels.push_back({Channel::Kind::kRotation, a});
    // A joint without position channels keeps its offset exactly (no drift of 1e-12).
    if (!moves[j])
      for (int f = 0; f < m.num_frames; ++f) m.translation(f, j) = jt.offset;
  }
  NATMO_RETURN_IF_ERROR(m.Validate());
  return out;
}

}  // namespace natmo
