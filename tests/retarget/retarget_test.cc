// The retargeting stage on fixtures the tests write: a CMU-style ASF walk re-expressed on
// the four foreign rigs, the joint mapping of each naming convention people use, topology
// for unknown names, clear errors for skeletons that are no humanoid, rig profiles.
#include "core/retarget/retarget.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/eval/foreign_rig.h"
#include "core/features/features.h"
#include "core/motion/bvh.h"
#include "core/retarget/joint_mapping.h"
#include "tests/retarget/cmu_style.h"

namespace natmo {
namespace {

using natmo::testing::CmuStyleWalk;

Motion OnRig(const Motion& m, ForeignRig rig) {
  auto r = ReexpressOnRig(m, rig);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  auto read = ParseBvh(WriteBvh(r->motion), "rig.bvh");
  EXPECT_TRUE(read.ok()) << read.status().ToString();
  return std::move(read).value();
}

double MaxAngleDeg(const Motion& a, const Retargeter& ra, const Motion& b, const Retargeter& rb, int c) {
  double worst = 0;
  for (int f = 0; f < std::min(a.num_frames, b.num_frames); ++f)
    worst = std::max(worst, ra.Frame(a, f).local[c].angularDistance(rb.Frame(b, f).local[c]) * kRadToDeg);
  return worst;
}

TEST(RetargetTest, TheCmuStyleWalkReadsAndMapsByName) {
  const Motion walk = CmuStyleWalk(1, 240);
  ASSERT_EQ(walk.num_frames, 240);
  auto rig = Retargeter::Create(walk.skeleton, {}, &walk);
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  EXPECT_EQ(rig->mapping().convention, "cmu-asf");
  EXPECT_EQ(rig->rest_source(), RestSource::kZeroPose);
  EXPECT_EQ(walk.skeleton.joints[rig->mapping().source(kLWrist)].name, "lhand");  // the hand, not the twist joint
  EXPECT_EQ(walk.skeleton.joints[rig->mapping().source(kLMetatarsal)].name, "lfoot");
  EXPECT_NEAR(rig->meters_per_unit(), 0.0254 / 0.45, 1e-12);
  // Its hinges are the canonical ones: no roll correction.
  EXPECT_EQ(rig->rest_detail().find("rolled"), std::string::npos) << rig->rest_detail();
  // Knees and elbows only flex, about the canonical hinge.
  for (int f = 0; f < walk.num_frames; f += 10) {
    const CanonicalFrame cf = rig->Frame(walk, f);
    for (int c : {kLTibia, kRTibia, kLRadius, kRRadius}) {
      const Eigen::AngleAxisd aa(ToUpperHemisphere(cf.local[c]));
      if (aa.angle() > 0.05) {
        EXPECT_GT(aa.axis().dot(HingeAxis(c)), 0.999) << CanonicalJointName(c);
      }
    }
  }
}

TEST(RetargetTest, TheSameWalkOnFourRigsGivesItsRotations) {
  const Motion walk = CmuStyleWalk(2, 360);
  const Retargeter original = *Retargeter::Create(walk.skeleton, {}, &walk);
  for (ForeignRig kind : kForeignRigs) {
    SCOPED_TRACE(std::string(ForeignRigName(kind)));
    const Motion rig_motion = OnRig(walk, kind);
    auto rig = Retargeter::Create(rig_motion.skeleton, {}, &rig_motion);
    ASSERT_TRUE(rig.ok()) << rig.status().ToString();
    EXPECT_TRUE(rig->all_present());
    const auto merged = MergedCanonicalJoints(kind);
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      if (std::find(merged.begin(), merged.end(), c) != merged.end()) continue;
      const double deg = MaxAngleDeg(rig_motion, *rig, walk, original, c);
      if (kind != ForeignRig::kUnrealJointOriented) {
        EXPECT_LT(deg, 1e-5) << CanonicalJointName(c);
      } else if (IsHinge(c)) {
        // A joint-oriented zero pose: the hinges' swing is exact (the upper limbs' rolls come
        // from them); the rest is estimated.
        EXPECT_LT(deg, 1e-4) << CanonicalJointName(c);
      }
    }
  }
}

TEST(RetargetTest, ARigProfileFixesAJointOrientedRigsTPoseOnce) {
  // Four clips of the joint-oriented rig: each estimated alone gives slightly different
  // rolls; the profile estimated from all four gives every clip the same rig.
  std::vector<Motion> clips;
  for (int s = 0; s < 4; ++s) clips.push_back(OnRig(CmuStyleWalk(10 + s, 240), ForeignRig::kUnrealJointOriented));
  std::vector<const Motion*> pointers;
  for (const auto& m : clips) pointers.push_back(&m);
  auto pooled = Retargeter::CreateFromClips(clips[0].skeleton, {}, pointers);
  ASSERT_TRUE(pooled.ok()) << pooled.status().ToString();
  ASSERT_EQ(pooled->rest_source(), RestSource::kEstimated);
  const auto tpose = pooled->TPose(clips[0].skeleton, pointers);
  SkeletonProfile profile;
  profile.name = "test-rig";
  for (int j = 0; j < clips[0].skeleton.num_joints(); ++j)
    profile.rest_rotations.emplace_back(clips[0].skeleton.joints[j].name, tpose[j]);
  RetargetOptions ro;
  ro.profile = &profile;
  for (const auto& m : clips) {
    auto rig = Retargeter::Create(m.skeleton, ro, &m);
    ASSERT_TRUE(rig.ok()) << rig.status().ToString();
    EXPECT_EQ(rig->rest_source(), RestSource::kProfile) << rig->rest_detail();
    // The profile's T-pose stands exactly in the canonical T-pose: the pooled estimate's frames come back.
    for (int c = 0; c < kNumCanonicalJoints; ++c) EXPECT_LT(MaxAngleDeg(m, *rig, m, *pooled, c), 1e-6) << CanonicalJointName(c);
  }
}

TEST(RetargetTest, ToRigPutsTheCanonicalMotionOnAnyRigAndFramesReadsItBack) {
  // The CMU-style walk's canonical frames put on the other rigs by the inverse, written as
  // BVH, read and mapped again: the same canonical motion, the root's place included. The
  // Unreal rig's root joint hangs under a static "root": its translation is relative to it.
  const Motion walk = CmuStyleWalk(3, 240);
  const Retargeter original = *Retargeter::Create(walk.skeleton, {}, &walk);
  auto canonical = original.Frames(walk);
  ASSERT_TRUE(canonical.ok());
  for (ForeignRig kind : kForeignRigs) {
    SCOPED_TRACE(std::string(ForeignRigName(kind)));
    const Motion template_clip = OnRig(walk, kind);
    // Rigs whose zero pose is a T-pose are bound from it; the joint-oriented one from its clip.
    auto target = Retargeter::Create(template_clip.skeleton, {}, &template_clip);
    ASSERT_TRUE(target.ok()) << target.status().ToString();
    auto moved = target->ToRig(*canonical, template_clip.skeleton, walk.frame_rate);
    ASSERT_TRUE(moved.ok()) << moved.status().ToString();
    auto read = ParseBvh(WriteBvh(*moved), "moved.bvh");
    ASSERT_TRUE(read.ok()) << read.status().ToString();
    const auto merged = MergedCanonicalJoints(kind);
    for (int f = 0; f < read->num_frames; f += 5) {
      // Read with the retargeter that wrote it: exact to the BVH text's digits.
      const CanonicalFrame x = (*canonical)[f], y = target->Frame(*read, f);
      for (int c = 0; c < kNumCanonicalJoints; ++c) {
        if (std::find(merged.begin(), merged.end(), c) != merged.end()) continue;
        EXPECT_LT(x.local[c].angularDistance(y.local[c]), 1e-7) << CanonicalJointName(c) << " frame " << f;
      }
      EXPECT_LT(x.root_rotation.angularDistance(y.root_rotation), 1e-7);
      EXPECT_LT((x.root_position - y.root_position).norm(), 1e-6) << "frame " << f;
    }
  }
  // Another skeleton than the retargeter's is refused.
  Skeleton other = walk.skeleton;
  other.joints.pop_back();
  EXPECT_EQ(original.ToRig(*canonical, other, 120).status().code(), StatusCode::kInvalidArgument);
}

TEST(RetargetTest, NonFiniteValuesAreAnErrorOnlyWhereTheyReachTheBody) {
  // Keyframe tools write NaN where they SLERP two identical keys: in a finger it is a
  // warning naming the joint and frame; in an arm it is an error naming them.
  const Motion walk = CmuStyleWalk(8, 60);
  std::string text = WriteBvh(OnRig(walk, ForeignRig::kMixamoCentimetres));
  const auto nan_in = [&](const std::string& joint, int frame) {
    auto m = ParseBvh(text, "rig.bvh");
    EXPECT_TRUE(m.ok());
    m->nonfinite.push_back({frame, m->skeleton.FindJoint(joint), 40 + frame});
    return std::move(m).value();
  };
  const Motion finger = nan_in("mixamorig:LeftHandIndex1", 7);
  auto rig = Retargeter::Create(finger.skeleton, {}, &finger);
  ASSERT_TRUE(rig.ok());
  std::vector<std::string> warnings;
  auto frames = rig->Frames(finger, &warnings);
  ASSERT_TRUE(frames.ok()) << frames.status().ToString();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("joint 'mixamorig:LeftHandIndex1': 1 non-finite value(s) (the first at frame 7, line 47)"),
            std::string::npos) << warnings[0];
  const Motion arm = nan_in("mixamorig:LeftForeArm", 9);
  auto refused = rig->Frames(arm);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("line 49: frame 9, joint 'mixamorig:LeftForeArm'"), std::string::npos)
      << refused.status().message();
}

// ---- the mapping ----------------------------------------------------------------------

// The Mixamo rig of the walk, its joints renamed: a convention's names on a real hierarchy.
Skeleton Renamed(const std::map<std::string, std::string>& names) {
  Skeleton sk = OnRig(CmuStyleWalk(3, 8), ForeignRig::kMixamoCentimetres).skeleton;
  for (auto& j : sk.joints) {
    std::string base = j.name.substr(j.name.find(':') + 1);
    auto it = names.find(base);
    j.name = it != names.end() ? it->second : "extra_" + base;
  }
  return sk;
}

struct Convention {
  std::string name;
  std::map<std::string, std::string> names;  // Mixamo base name -> the convention's
  std::map<int, std::string> expect;         // canonical joint -> the joint it must be
};

std::vector<Convention> Conventions() {
  const auto lr = [](std::map<std::string, std::string> both, const std::string& l, const std::string& r,
                     const std::function<std::string(const std::string&, const std::string&)>& make) {
    std::map<std::string, std::string> out;
    for (const auto& [mixamo, role] : both) {
      out["Left" + mixamo] = make(l, role);
      out["Right" + mixamo] = make(r, role);
    }
    return out;
  };
  const std::map<std::string, std::string> limbs = {{"UpLeg", "thigh"}, {"Leg", "shin"}, {"Foot", "foot"},
                                                    {"ToeBase", "toe"}, {"Shoulder", "clav"}, {"Arm", "upper"},
                                                    {"ForeArm", "fore"}, {"Hand", "hand"}, {"HandIndex1", "finger"}};
  std::vector<Convention> c;
  {  // Unreal (UE4): thigh_l calf_l foot_l ball_l clavicle_l upperarm_l lowerarm_l hand_l
    const std::map<std::string, std::string> ue = {{"thigh", "thigh"}, {"shin", "calf"}, {"foot", "foot"},
                                                   {"toe", "ball"}, {"clav", "clavicle"}, {"upper", "upperarm"},
                                                   {"fore", "lowerarm"}, {"hand", "hand"}, {"finger", "index_01"}};
    auto names = lr(limbs, "_l", "_r", [&](const std::string& s, const std::string& r) { return ue.at(r) + s; });
    names.insert({{"Hips", "pelvis"}, {"Spine", "spine_01"}, {"Spine1", "spine_02"}, {"Spine2", "spine_03"},
                  {"Neck", "neck_01"}, {"Neck1", "neck_02"}, {"Head", "head"}});
    c.push_back({"unreal", names, {{kLFemur, "thigh_l"}, {kRTibia, "calf_r"}, {kLWrist, "hand_l"}, {kLHumerus, "upperarm_l"},
                                   {kThorax, "spine_03"}, {kUpperNeck, "neck_02"}}});
  }
  {  // Unity / HumanIK: LeftUpperLeg LeftLowerLeg LeftUpperArm LeftLowerArm, Chest, UpperChest
    const std::map<std::string, std::string> u = {{"thigh", "UpperLeg"}, {"shin", "LowerLeg"}, {"foot", "Foot"},
                                                  {"toe", "Toes"}, {"clav", "Shoulder"}, {"upper", "UpperArm"},
                                                  {"fore", "LowerArm"}, {"hand", "Hand"}, {"finger", "IndexProximal"}};
    auto names = lr(limbs, "Left", "Right", [&](const std::string& s, const std::string& r) { return s + u.at(r); });
    names.insert({{"Hips", "Hips"}, {"Spine", "Spine"}, {"Spine1", "Chest"}, {"Spine2", "UpperChest"}, {"Neck", "Neck"},
                  {"Neck1", "extra_neck2"}, {"Head", "Head"}});
    c.push_back({"unity", names, {{kLFemur, "LeftUpperLeg"}, {kRRadius, "RightLowerArm"}, {kLHumerus, "LeftUpperArm"},
                                  {kThorax, "UpperChest"}, {kLMetatarsal, "LeftFoot"}}});
  }
  {  // SMPL: left_hip left_knee left_ankle left_foot left_collar left_shoulder left_elbow left_wrist
    const std::map<std::string, std::string> s = {{"thigh", "hip"}, {"shin", "knee"}, {"foot", "ankle"}, {"toe", "foot"},
                                                  {"clav", "collar"}, {"upper", "shoulder"}, {"fore", "elbow"},
                                                  {"hand", "wrist"}, {"finger", "hand"}};
    auto names = lr(limbs, "left_", "right_", [&](const std::string& side, const std::string& r) { return side + s.at(r); });
    names.insert({{"Hips", "pelvis"}, {"Spine", "spine1"}, {"Spine1", "spine2"}, {"Spine2", "spine3"}, {"Neck", "neck"},
                  {"Neck1", "extra_neck2"}, {"Head", "head"}});
    c.push_back({"smpl", names, {{kLFemur, "left_hip"}, {kLTibia, "left_knee"}, {kLMetatarsal, "left_ankle"},
                                 {kLHumerus, "left_shoulder"}, {kLRadius, "left_elbow"}, {kLWrist, "left_wrist"}}});
  }
  {  // Xsens MVN: Pelvis L5 L3 T12 T8 Neck Head RightShoulder RightUpperArm RightForeArm RightUpperLeg RightLowerLeg
    const std::map<std::string, std::string> x = {{"thigh", "UpperLeg"}, {"shin", "LowerLeg"}, {"foot", "Foot"},
                                                  {"toe", "Toe"}, {"clav", "Shoulder"}, {"upper", "UpperArm"},
                                                  {"fore", "ForeArm"}, {"hand", "Hand"}, {"finger", "Index1"}};
    auto names = lr(limbs, "Left", "Right", [&](const std::string& s, const std::string& r) { return s + x.at(r); });
    names.insert({{"Hips", "Pelvis"}, {"Spine", "L5"}, {"Spine1", "L3"}, {"Spine2", "T8"}, {"Neck", "Neck"},
                  {"Neck1", "extra_neck2"}, {"Head", "Head"}});
    c.push_back({"xsens", names, {{kLowerBack, "L5"}, {kThorax, "T8"}, {kRFemur, "RightUpperLeg"}, {kRTibia, "RightLowerLeg"},
                                  {kRHumerus, "RightUpperArm"}}});
  }
  {  // Rokoko: LeftThigh LeftShin LeftFoot LeftToe LeftShoulder LeftArm LeftForeArm LeftHand, Spine1..
    const std::map<std::string, std::string> r = {{"thigh", "Thigh"}, {"shin", "Shin"}, {"foot", "Foot"},
                                                  {"toe", "Toe"}, {"clav", "Shoulder"}, {"upper", "Arm"},
                                                  {"fore", "ForeArm"}, {"hand", "Hand"}, {"finger", "IndexProximal"}};
    auto names = lr(limbs, "Left", "Right", [&](const std::string& s, const std::string& role) { return s + r.at(role); });
    names.insert({{"Hips", "Hips"}, {"Spine", "Spine1"}, {"Spine1", "Spine2"}, {"Spine2", "Spine4"}, {"Neck", "Neck"},
                  {"Neck1", "extra_neck2"}, {"Head", "Head"}});
    c.push_back({"rokoko", names, {{kLFemur, "LeftThigh"}, {kLTibia, "LeftShin"}, {kLHumerus, "LeftArm"}, {kThorax, "Spine4"}}});
  }
  {  // Bandai-Namco: UpperLeg_L LowerLeg_L Foot_L Toes_L Shoulder_L UpperArm_L LowerArm_L Hand_L, Spine Chest Neck Head
    const std::map<std::string, std::string> b = {{"thigh", "UpperLeg"}, {"shin", "LowerLeg"}, {"foot", "Foot"},
                                                  {"toe", "Toes"}, {"clav", "Shoulder"}, {"upper", "UpperArm"},
                                                  {"fore", "LowerArm"}, {"hand", "Hand"}, {"finger", "extra_finger"}};
    auto names = lr(limbs, "_L", "_R", [&](const std::string& s, const std::string& r) { return b.at(r) + s; });
    names.insert({{"Hips", "Hips"}, {"Spine", "Spine"}, {"Spine1", "Chest"}, {"Spine2", "UpperChest"}, {"Neck", "Neck"},
                  {"Neck1", "extra_neck2"}, {"Head", "Head"}});
    c.push_back({"bandai", names, {{kLFemur, "UpperLeg_L"}, {kLWrist, "Hand_L"}, {kRHumerus, "UpperArm_R"}}});
  }
  {  // Blender (rigify deform bones): DEF-thigh.L DEF-shin.L DEF-upper_arm.L DEF-forearm.L DEF-hand.L
    const std::map<std::string, std::string> b = {{"thigh", "thigh"}, {"shin", "shin"}, {"foot", "foot"},
                                                  {"toe", "toe"}, {"clav", "shoulder"}, {"upper", "upper_arm"},
                                                  {"fore", "forearm"}, {"hand", "hand"}, {"finger", "f_index.01"}};
    auto names = lr(limbs, ".L", ".R", [&](const std::string& s, const std::string& r) { return "DEF-" + b.at(r) + s; });
    names.insert({{"Hips", "DEF-hips"}, {"Spine", "DEF-spine"}, {"Spine1", "DEF-spine.001"}, {"Spine2", "DEF-spine.002"},
                  {"Neck", "DEF-neck"}, {"Neck1", "DEF-neck.001"}, {"Head", "DEF-head"}});
    c.push_back({"blender", names, {{kLFemur, "DEF-thigh.L"}, {kLRadius, "DEF-forearm.L"}, {kRHumerus, "DEF-upper_arm.R"},
                                    {kUpperNeck, "DEF-neck.001"}}});
  }
  {  // CMU's BVH conversions: Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LowerBack Spine Spine1 Neck Neck1 Head
    std::map<std::string, std::string> names;
    for (const auto& [m, role] : limbs) names["Left" + m] = "Left" + m, names["Right" + m] = "Right" + m;
    names.insert({{"Hips", "Hips"}, {"Spine", "LowerBack"}, {"Spine1", "Spine"}, {"Spine2", "Spine1"}, {"Neck", "Neck"},
                  {"Neck1", "Neck1"}, {"Head", "Head"}});
    c.push_back({"cmu-bvh", names, {{kLowerBack, "LowerBack"}, {kThorax, "Spine1"}, {kLTibia, "LeftLeg"}, {kLHumerus, "LeftArm"}}});
  }
  return c;
}

TEST(JointMappingTest, EveryNamingConventionMapsByName) {
  for (const Convention& conv : Conventions()) {
    SCOPED_TRACE(conv.name);
    const Skeleton sk = Renamed(conv.names);
    auto m = MapJoints(sk);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    for (const auto& [c, name] : conv.expect) {
      ASSERT_TRUE(m->present(c)) << CanonicalJointName(c);
      EXPECT_EQ(sk.joints[m->source(c)].name, name) << CanonicalJointName(c) << ": " << m->joints[c].why;
    }
    // Limb joints are found by name, not topology.
    EXPECT_EQ(m->joints[kLFemur].rule, MappingRule::kName) << m->joints[kLFemur].why;
  }
}

TEST(JointMappingTest, NamesAreNormalized) {
  const auto p = [](std::string_view n) { return ParseJointName(n); };
  EXPECT_EQ(p("mixamorig:LeftUpLeg").side, JointNameParts::kLeft);
  EXPECT_EQ(p("mixamorig:LeftUpLeg").core, "upleg");
  EXPECT_EQ(p("mixamorig1:RightForeArm").core, "forearm");
  EXPECT_EQ(p("Character1|Hips").core, "hips");
  EXPECT_EQ(p("thigh_l").side, JointNameParts::kLeft);
  EXPECT_EQ(p("thigh_l").core, "thigh");
  EXPECT_EQ(p("UpperArm.R").side, JointNameParts::kRight);
  EXPECT_EQ(p("lfemur").core, "femur");
  EXPECT_EQ(p("lowerback").side, JointNameParts::kNone);  // not "l" + "owerback"
  EXPECT_EQ(p("lowerback").core, "lowerback");
  EXPECT_EQ(p("spine_01").core, "spine1");
  EXPECT_EQ(p("L5").core, "l5");  // a vertebra, not the left of "5"
  EXPECT_EQ(p("L5").side, JointNameParts::kNone);
  EXPECT_EQ(p("Bip01_L_Thigh").core, "thigh");
  EXPECT_EQ(p("Bip01_L_Thigh").side, JointNameParts::kLeft);
  EXPECT_EQ(p("jambe gauche").side, JointNameParts::kLeft);
  EXPECT_TRUE(p("upperarm_twist_01_l").helper);
  EXPECT_TRUE(p("ik_foot_l").helper);
  EXPECT_TRUE(p("HeadTop_End").helper);
  EXPECT_FALSE(p("LeftHand").helper);
}

TEST(JointMappingTest, UnknownNamesMapByTopologyAndPosition) {
  // Every joint renamed j0, j1, ...: chains from the root, segments by order, sides by position.
  Skeleton named = OnRig(CmuStyleWalk(4, 8), ForeignRig::kMixamoCentimetres).skeleton;
  const auto by_name = *MapJoints(named);
  Skeleton anonymous = named;
  for (size_t j = 0; j < anonymous.joints.size(); ++j) anonymous.joints[j].name = "j" + std::to_string(j);
  auto m = MapJoints(anonymous);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(m->root.joint, by_name.root.joint);
  for (int c : {kLFemur, kLTibia, kLMetatarsal, kRFemur, kRTibia, kLHumerus, kLRadius, kLWrist, kRHumerus, kRRadius, kHead}) {
    EXPECT_EQ(m->source(c), by_name.source(c)) << CanonicalJointName(c) << ": " << m->joints[c].why;
    EXPECT_EQ(m->joints[c].rule, MappingRule::kTopology);
  }
}

TEST(JointMappingTest, ANonHumanoidSkeletonIsAClearError) {
  Skeleton chain;
  for (int j = 0; j < 5; ++j) {
    Joint jt;
    jt.name = "bone" + std::to_string(j);
    jt.parent = j - 1;
    jt.offset = Eigen::Vector3d(0, 1, 0);
    chain.joints.push_back(jt);
  }
  auto m = MapJoints(chain);
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kNotFound);
  EXPECT_NE(m.status().message().find("not a humanoid skeleton"), std::string::npos) << m.status().message();
  // A humanoid without its left arm: the message names what is missing.
  Skeleton sk = OnRig(CmuStyleWalk(5, 8), ForeignRig::kMixamoCentimetres).skeleton;
  const int shoulder = sk.FindJoint("mixamorig:LeftShoulder");
  Skeleton armless;
  std::vector<int> new_index(sk.joints.size(), -1);
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    bool under = false;
    for (int a = static_cast<int>(j); a >= 0; a = sk.joints[a].parent) under |= a == shoulder;
    if (under) continue;
    Joint jt = sk.joints[j];
    jt.parent = jt.parent >= 0 ? new_index[jt.parent] : -1;
    new_index[j] = static_cast<int>(armless.joints.size());
    armless.joints.push_back(jt);
  }
  auto a = MapJoints(armless);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("found no lhumerus"), std::string::npos) << a.status().message();
}

TEST(JointMappingTest, AProfileOverridesNamesAndTopology) {
  const Skeleton sk = OnRig(CmuStyleWalk(6, 8), ForeignRig::kMixamoCentimetres).skeleton;
  SkeletonProfile p;
  p.name = "mine";
  p.joint_names[kLWrist] = std::vector<std::string>{"mixamorig:LeftHandIndex1"};
  p.joint_names[kRWrist] = std::vector<std::string>{};  // the rig has none
  MappingOptions o;
  o.profile = &p;
  auto m = MapJoints(sk, o);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  EXPECT_EQ(sk.joints[m->source(kLWrist)].name, "mixamorig:LeftHandIndex1");
  EXPECT_EQ(m->joints[kLWrist].rule, MappingRule::kProfile);
  EXPECT_FALSE(m->present(kRWrist));
  EXPECT_EQ(m->joints[kRWrist].rule, MappingRule::kAbsent);
  EXPECT_EQ(m->joints[kLFemur].rule, MappingRule::kName);  // unlisted: automatic
}

TEST(JointMappingTest, HelpersFingersAndPropsAreIgnored) {
  const Skeleton sk = OnRig(CmuStyleWalk(7, 8), ForeignRig::kFewerJointsFingersTwists).skeleton;
  auto m = MapJoints(sk);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  std::vector<std::string> ignored;
  for (int j : m->ignored) ignored.push_back(sk.joints[j].name);
  for (const char* name : {"LeftUpperArmTwist", "LeftLowerArmTwist", "LeftIndexProximal", "LeftThumbProximal", "LeftToes"})
    EXPECT_NE(std::find(ignored.begin(), ignored.end(), name), ignored.end()) << name;
  // One spine and one neck joint: the runs share them.
  EXPECT_EQ(m->joints[kUpperBack].rule, MappingRule::kShared);
  EXPECT_EQ(m->joints[kThorax].rule, MappingRule::kShared);
  EXPECT_EQ(m->joints[kUpperNeck].rule, MappingRule::kShared);
  EXPECT_EQ(sk.joints[m->source(kThorax)].name, "Spine");
}

}  // namespace
}  // namespace natmo
