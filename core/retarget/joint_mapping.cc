#include "core/retarget/joint_mapping.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <optional>
#include <set>

namespace natmo {

std::string_view MappingRuleName(MappingRule rule) {
  switch (rule) {
    case MappingRule::kAbsent: return "absent";
    case MappingRule::kProfile: return "profile";
    case MappingRule::kName: return "name";
    case MappingRule::kTopology: return "topology";
    case MappingRule::kShared: return "shared";
  }
  return "?";
}

namespace {

bool IsAsciiUpper(unsigned char c) { return c >= 'A' && c <= 'Z'; }
bool IsAsciiLower(unsigned char c) { return (c >= 'a' && c <= 'z') || c >= 0x80; }  // UTF-8 bytes read as letters
bool IsAsciiDigit(unsigned char c) { return c >= '0' && c <= '9'; }
bool IsWordChar(unsigned char c) { return IsAsciiUpper(c) || IsAsciiLower(c) || IsAsciiDigit(c); }

// Words of a name: separators split, so do camelCase humps and letter/digit boundaries.
std::vector<std::string> Words(std::string_view name) {
  std::vector<std::string> out;
  std::string cur;
  for (size_t i = 0; i < name.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(name[i]);
    if (!IsWordChar(c)) {
      if (!cur.empty()) out.push_back(std::move(cur)), cur.clear();
      continue;
    }
    if (!cur.empty()) {
      const unsigned char p = static_cast<unsigned char>(name[i - 1]);
      const bool next_lower = i + 1 < name.size() && IsAsciiLower(static_cast<unsigned char>(name[i + 1]));
      const bool boundary = (IsAsciiDigit(c) != IsAsciiDigit(p)) || (IsAsciiUpper(c) && IsAsciiLower(p) && p < 0x80) ||
                            (IsAsciiUpper(c) && IsAsciiUpper(p) && next_lower);
      if (boundary) out.push_back(std::move(cur)), cur.clear();
    }
    cur += static_cast<char>(IsAsciiUpper(c) ? c - 'A' + 'a' : c);
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

bool AllDigits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return IsAsciiDigit(static_cast<unsigned char>(c)); });
}

// Words that say nothing about the role (rig and exporter prefixes).
const std::set<std::string>& NoiseWords() {
  static const std::set<std::string> w = {"mixamorig", "bip", "biped", "def", "jnt", "jt", "j", "b", "bn", "bone",
                                          "joint", "sk", "cc", "base", "rig", "armature", "skel", "skeleton",
                                          "character", "char", "ctrl", "deform", "g", "m", "x", "avatar"};
  return w;
}
// Words that make a joint a helper: it never plays a canonical role.
const std::set<std::string>& HelperWords() {
  static const std::set<std::string> w = {"twist", "roll", "ik", "pole", "target", "nub", "end", "effector", "helper",
                                          "prop", "weapon", "arme", "socket", "attach", "dummy", "mch", "org", "fk",
                                          "offset", "null", "locator", "tip", "site", "goal", "marker", "corrective",
                                          "bend", "share", "mechanism"};
  return w;
}

// Core words a glued one-letter side may precede ("lfemur", "rhand").
const std::set<std::string>& GluedSideCores() {
  static const std::set<std::string> w = {"femur", "tibia", "foot", "toes", "toe", "humerus", "radius", "wrist",
                                          "hand", "fingers", "thumb", "clavicle", "hipjoint", "hip", "shoulder",
                                          "upleg", "leg", "arm", "forearm", "thigh", "calf", "shin", "knee",
                                          "ankle", "elbow", "collar", "uparm", "loarm", "upperarm", "lowerarm",
                                          "upperleg", "lowerleg"};
  return w;
}

JointNameParts::Side SideOfWord(const std::string& w) {
  if (w == "l" || w == "left" || w == "lft" || w == "gauche") return JointNameParts::kLeft;
  if (w == "r" || w == "right" || w == "rgt" || w == "droit" || w == "droite") return JointNameParts::kRight;
  return JointNameParts::kNone;
}

std::string StripLeadingZeros(const std::string& digits) {
  size_t i = 0;
  while (i + 1 < digits.size() && digits[i] == '0') ++i;
  return digits.substr(i);
}

}  // namespace

JointNameParts ParseJointName(std::string_view name) {
  JointNameParts out;
  const size_t ns = name.find_last_of(":|");
  if (ns != std::string_view::npos) name.remove_prefix(ns + 1);
  std::vector<std::string> words = Words(name);
  // Vertebrae (Xsens L5 L3 T12 T8, C7): a letter and a number, no side.
  if (words.size() == 2 && (words[0] == "l" || words[0] == "t" || words[0] == "c") && AllDigits(words[1])) {
    out.core = words[0] + StripLeadingZeros(words[1]);
    return out;
  }
  std::vector<std::string> kept;
  bool dropped_noise = false;
  for (const std::string& w : words) {
    if (NoiseWords().count(w)) {
      dropped_noise = true;
      continue;
    }
    if (dropped_noise && AllDigits(w)) continue;  // "Bip01", "mixamorig1"
    dropped_noise = false;
    if (HelperWords().count(w)) out.helper = true;
    const JointNameParts::Side s = SideOfWord(w);
    if (s != JointNameParts::kNone && out.side == JointNameParts::kNone) {
      out.side = s;
      continue;
    }
    kept.push_back(w);
  }
  // A side glued to the word: "lefthand", "rightupleg", CMU's "lfemur".
  if (out.side == JointNameParts::kNone && !kept.empty()) {
    std::string& w = kept.front();
    for (const auto& [prefix, side] : {std::pair<std::string, JointNameParts::Side>{"left", JointNameParts::kLeft},
                                       {"right", JointNameParts::kRight}}) {
      if (w.size() > prefix.size() && w.compare(0, prefix.size(), prefix) == 0) {
        out.side = side;
        w = w.substr(prefix.size());
        break;
      }
    }
    if (out.side == JointNameParts::kNone && w.size() > 1 && (w[0] == 'l' || w[0] == 'r') &&
        GluedSideCores().count(w.substr(1))) {
      out.side = w[0] == 'l' ? JointNameParts::kLeft : JointNameParts::kRight;
      w = w.substr(1);
    }
  }
  for (const std::string& w : kept) out.core += AllDigits(w) ? StripLeadingZeros(w) : w;
  return out;
}

namespace {

// Roles along a limb chain, in order from the body outward. The non-canonical ones
// (clavicle, hip bone, toe) are recognized so that they are not taken for the others.
enum LimbRole { kClavicleOrHipBone, kUpper, kLower, kEnd, kDigit, kNumLimbRoles };

struct LimbVocabulary {
  // Core words and the roles each may play.
  std::vector<std::pair<std::string, std::vector<LimbRole>>> words;
  std::string_view what;  // "arm" or "leg"
};

const LimbVocabulary& ArmWords() {
  static const LimbVocabulary v{{{"clavicle", {kClavicleOrHipBone}}, {"collar", {kClavicleOrHipBone}},
                                 {"clav", {kClavicleOrHipBone}}, {"scapula", {kClavicleOrHipBone}},
                                 {"shoulder", {kClavicleOrHipBone, kUpper}}, {"épaule", {kClavicleOrHipBone}},
                                 {"upperarm", {kUpper}}, {"humerus", {kUpper}}, {"uparm", {kUpper}},
                                 {"arm", {kUpper}}, {"bras", {kUpper}}, {"forearm", {kLower}},
                                 {"lowerarm", {kLower}}, {"elbow", {kLower}}, {"radius", {kLower}},
                                 {"loarm", {kLower}}, {"avantbras", {kLower}}, {"hand", {kEnd}}, {"wrist", {kEnd}},
                                 {"fist", {kEnd}}, {"main", {kEnd}}, {"palm", {kEnd}}},
                                "arm"};
  return v;
}
const LimbVocabulary& LegWords() {
  static const LimbVocabulary v{{{"hipjoint", {kClavicleOrHipBone}}, {"upleg", {kUpper}}, {"upperleg", {kUpper}},
                                 {"thigh", {kUpper}}, {"femur", {kUpper}}, {"uleg", {kUpper}}, {"hip", {kUpper}},
                                 {"cuisse", {kUpper}}, {"leg", {kUpper, kLower}}, {"jambe", {kUpper, kLower}},
                                 {"lowerleg", {kLower}}, {"calf", {kLower}}, {"shin", {kLower}}, {"knee", {kLower}},
                                 {"tibia", {kLower}}, {"loleg", {kLower}}, {"lleg", {kLower}}, {"foot", {kEnd}},
                                 {"ankle", {kEnd}}, {"pied", {kEnd}}, {"metatarsal", {kEnd}}, {"toe", {kDigit}},
                                 {"toes", {kDigit}}, {"toebase", {kDigit}}, {"ball", {kDigit}}, {"orteil", {kDigit}}},
                                "leg"};
  return v;
}

const std::vector<LimbRole>* RolesOf(const LimbVocabulary& v, const std::string& core) {
  for (const auto& [w, roles] : v.words)
    if (w == core) return &roles;
  return nullptr;
}

bool StartsWithAny(const std::string& s, std::initializer_list<std::string_view> prefixes) {
  for (auto p : prefixes)
    if (s.compare(0, p.size(), p) == 0) return true;
  return false;
}
bool IsVertebra(const std::string& core, char letter) {
  return core.size() >= 2 && core[0] == letter && AllDigits(core.substr(1));
}
bool IsSpineWord(const std::string& core) {
  return StartsWithAny(core, {"spine", "chest", "upperchest", "abdomen", "torso", "back", "lowerback", "upperback",
                              "thorax", "waist", "belly", "stomach", "ribcage", "torse", "lumbar", "dorsal"}) ||
         IsVertebra(core, 'l') || IsVertebra(core, 't');
}
bool IsNeckWord(const std::string& core) {
  return StartsWithAny(core, {"neck", "cou", "cervical", "lowerneck", "upperneck"}) || IsVertebra(core, 'c');
}
bool IsHeadWord(const std::string& core) { return core == "head" || core == "tête" || core == "tete" || core == "kopf" || core == "skull"; }
int RootWordRank(const std::string& core) {  // lower is better; -1 = not a root word
  static const std::vector<std::string> words = {"hips", "hip", "pelvis", "bassin", "cog", "root"};
  for (size_t i = 0; i < words.size(); ++i)
    if (core == words[i]) return static_cast<int>(i);
  return -1;
}

// The naming convention a set of names matches best, for `natmo inspect` only.
std::string GuessConvention(const Skeleton& sk) {
  auto has = [&](std::initializer_list<std::string_view> names) {
    int n = 0;
    for (const auto& j : sk.joints) {
      std::string_view nm = j.name;
      const size_t ns = nm.find_last_of(":|");
      if (ns != std::string_view::npos) nm.remove_prefix(ns + 1);
      for (auto want : names)
        if (nm == want) ++n;
    }
    return n;
  };
  struct Conv {
    std::string_view name;
    int score;
  };
  std::vector<Conv> c = {
      {"cmu-asf", has({"lowerback", "upperback", "thorax", "lowerneck", "upperneck", "lfemur", "rfemur", "lhumerus"})},
      {"cmu-bvh", has({"LHipJoint", "LowerBack", "Neck1", "LeftFingerBase", "lhipjoint", "hip"})},
      {"mixamo", has({"Hips", "LeftUpLeg", "LeftLeg", "LeftForeArm", "Spine1", "Spine2", "HeadTop_End", "LeftToeBase"})},
      {"unreal", has({"pelvis", "spine_01", "spine_02", "thigh_l", "calf_l", "upperarm_l", "lowerarm_l", "clavicle_l"})},
      {"unity", has({"LeftUpperLeg", "LeftLowerLeg", "LeftUpperArm", "LeftLowerArm", "Chest", "UpperChest"})},
      {"smpl", has({"pelvis", "left_hip", "left_knee", "left_ankle", "left_collar", "left_shoulder", "left_elbow",
                    "spine1", "spine2", "spine3"})},
      {"xsens", has({"Pelvis", "L5", "L3", "T12", "T8", "RightUpperLeg", "RightLowerLeg", "RightUpperArm"})},
      {"rokoko", has({"LeftThigh", "LeftShin", "Spine4", "RightThigh", "RightShin"})},
      {"bandai-namco", has({"joint_Root", "UpperLeg_L", "LowerLeg_L", "UpperArm_L", "LowerArm_L", "Shoulder_L"})},
      {"biped", has({"Bip01", "Bip01 Pelvis", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L UpperArm"})},
      {"blender", has({"thigh.L", "shin.L", "upper_arm.L", "forearm.L", "spine.001", "DEF-thigh.L"})},
  };
  const auto best = std::max_element(c.begin(), c.end(), [](const Conv& a, const Conv& b) { return a.score < b.score; });
  return best->score >= 3 ? std::string(best->name) : "";
}

}  // namespace

std::string_view SharedNamePrefix(const Skeleton& sk) {
  if (sk.num_joints() < 3) return {};
  std::string_view prefix = sk.joints[0].name;
  for (const auto& j : sk.joints) {
    size_t k = 0;
    while (k < prefix.size() && k < j.name.size() && prefix[k] == j.name[k]) ++k;
    prefix = prefix.substr(0, k);
  }
  const size_t cut = prefix.find_last_of("_:|. -");
  if (cut == std::string_view::npos) return {};
  prefix = prefix.substr(0, cut + 1);
  for (const auto& j : sk.joints)
    if (j.name.size() <= prefix.size()) return {};
  return prefix;
}

namespace {

class Mapper {
 public:
  Mapper(const Skeleton& sk, const MappingOptions& o) : sk_(sk), o_(o), n_(sk.num_joints()) {
    parts_.reserve(n_);
    const std::string_view shared = SharedNamePrefix(sk);
    for (const auto& j : sk.joints) parts_.push_back(ParseJointName(std::string_view(j.name).substr(shared.size())));
    children_.assign(n_, {});
    for (int j = 1; j < n_; ++j) children_[sk.joints[j].parent].push_back(j);
    positions_ = o.pose_positions;
    if (static_cast<int>(positions_.size()) != n_) positions_ = RestPositions();
    height_.assign(n_, 1);
    size_.assign(n_, 1);
    for (int j = n_ - 1; j > 0; --j) {
      const int p = sk.joints[j].parent;
      height_[p] = std::max(height_[p], height_[j] + 1);
      size_[p] += size_[j];
    }
  }

  Result<JointMapping> Run() {
    JointMapping m;
    m.convention = GuessConvention(sk_);
    if (o_.profile) m.profile = o_.profile->name;
    NATMO_RETURN_IF_ERROR(FindRoot(&m));
    NATMO_RETURN_IF_ERROR(FindAxial(&m));
    for (const bool left : {true, false}) {
      NATMO_RETURN_IF_ERROR(FindLimb(&m, ArmWords(), left));
      NATMO_RETURN_IF_ERROR(FindLimb(&m, LegWords(), left));
    }
    ApplyProfile(&m);
    NATMO_RETURN_IF_ERROR(CheckHumanoid(m));
    ShareAxialRuns(&m);
    ListIgnored(&m);
    return m;
  }

 private:
  std::vector<Eigen::Vector3d> RestPositions() const {
    std::vector<Eigen::Vector3d> p(n_);
    for (int j = 0; j < n_; ++j) {
      const int par = sk_.joints[j].parent;
      p[j] = (par < 0 ? Eigen::Vector3d::Zero() : p[par]) + sk_.joints[j].offset;
    }
    return p;
  }
  bool IsAncestor(int a, int j) const {  // a is j or an ancestor of j
    for (; j >= 0; j = sk_.joints[j].parent)
      if (j == a) return true;
    return false;
  }
  std::vector<int> PathBelow(int from, int to) const {  // joints strictly below `from` down to `to`
    std::vector<int> path;
    for (int j = to; j >= 0 && j != from; j = sk_.joints[j].parent) path.push_back(j);
    std::reverse(path.begin(), path.end());
    return path;
  }
  const std::string& Name(int j) const { return sk_.joints[j].name; }
  // A child "worth following": not a helper leaf.
  bool Substantial(int j) const { return !parts_[j].helper && height_[j] >= 2; }

  static void Assign(JointAssignment* a, int joint, MappingRule rule, std::string why) {
    a->joint = joint;
    a->rule = rule;
    a->why = std::move(why);
  }

  // ---- root --------------------------------------------------------------------------
  Status FindRoot(JointMapping* m) {
    if (o_.profile)
      for (const auto& name : o_.profile->root_names) {
        const int j = sk_.FindJoint(name);
        if (j >= 0) {
          Assign(&m->root, j, MappingRule::kProfile, fmt::format("profile '{}' names '{}'", o_.profile->name, name));
          return Status::Ok();
        }
      }
    int best = -1, best_rank = 1 << 30;
    for (int j = 0; j < n_; ++j) {
      const int rank = RootWordRank(parts_[j].core);
      if (rank < 0 || parts_[j].side != JointNameParts::kNone || parts_[j].helper) continue;
      // A named root must carry the body: at least three substantial branches below it
      // (UE's "root" above "pelvis" has one; Bandai-Namco's "joint_Root" above "Hips" too).
      if (CountLimbBranches(j) < 3) continue;
      if (rank < best_rank) best = j, best_rank = rank;
    }
    if (best >= 0) {
      Assign(&m->root, best, MappingRule::kName, fmt::format("name '{}'", Name(best)));
      return Status::Ok();
    }
    // The highest joint under which three substantial chains begin (the chest has three
    // too, the neck and the arms, but below the pelvis).
    int best_depth = 1 << 30;
    for (int j = 0; j < n_; ++j) {
      int depth = 0;
      for (int a = sk_.joints[j].parent; a >= 0; a = sk_.joints[a].parent) ++depth;
      if (depth < best_depth && CountLimbBranches(j) >= 3) best = j, best_depth = depth;
    }
    if (best < 0)
      return NotFound("not a humanoid skeleton: no joint has the three chains of a pelvis below it (two legs and "
                      "a spine), by name (Hips, pelvis, root, ...) or by topology");
    Assign(&m->root, best, MappingRule::kTopology,
           fmt::format("'{}': the highest joint with three chains below it", Name(best)));
    return Status::Ok();
  }
  // Substantial chains that start at or below j's children, counting a child that splits
  // at once into several (a "Pelvis" under "Hips" carrying both legs) as its branches.
  int CountLimbBranches(int j) const {
    int n = 0;
    for (int c : children_[j]) {
      if (!Substantial(c)) continue;
      int sub = 0;
      for (int g : children_[c]) sub += Substantial(g) ? 1 : 0;
      n += (sub >= 2 && IsHipsLike(c)) ? sub : 1;
    }
    return n;
  }
  bool IsHipsLike(int j) const { return RootWordRank(parts_[j].core) >= 0; }

  // ---- spine, neck, head ---------------------------------------------------------------
  Status FindAxial(JointMapping* m) {
    const int root = m->root.joint;
    int head = -1;
    bool head_by_name = false;
    if (o_.profile) head = ProfileJoint(kHead);
    if (head < 0) {
      for (int j = 0; j < n_; ++j)
        if (IsAncestor(root, j) && j != root && IsHeadWord(parts_[j].core) && parts_[j].side == JointNameParts::kNone &&
            !parts_[j].helper && (head < 0 || IsAncestor(j, head)))
          head = j;
      head_by_name = head >= 0;
    }
    if (head < 0) head = HeadByTopology(root);
    if (head < 0)
      return NotFound(fmt::format("not a humanoid skeleton: found no head below the root '{}' (no joint named "
                                  "head, and no chain up from it that the arms branch off)", Name(root)));
    const std::vector<int> path = PathBelow(root, head);  // ..., head
    std::vector<int> axial(path.begin(), path.end() - 1);
    std::vector<int> spine, neck;
    // Where the arms branch off: the last axial joint with a substantial non-axial child.
    int branch = -1;
    for (size_t i = 0; i < axial.size(); ++i)
      for (int c : children_[axial[i]])
        if (Substantial(c) && (i + 1 == axial.size() ? c != head : c != axial[i + 1])) branch = static_cast<int>(i);
    for (size_t i = 0; i < axial.size(); ++i) {
      const int j = axial[i];
      if (parts_[j].helper) continue;
      const std::string& core = parts_[j].core;
      const bool named_neck = IsNeckWord(core), named_spine = IsSpineWord(core);
      if (named_neck || (!named_spine && branch >= 0 && static_cast<int>(i) > branch)) neck.push_back(j);
      else spine.push_back(j);
    }
    const auto rule_of = [&](int j, bool named) {
      return named ? std::pair{MappingRule::kName, fmt::format("name '{}'", Name(j))}
                   : std::pair{MappingRule::kTopology, fmt::format("'{}': on the chain from the root to the head", Name(j))};
    };
    auto put = [&](int c, int j, std::string_view where) {
      auto [rule, why] = rule_of(j, IsSpineWord(parts_[j].core) || IsNeckWord(parts_[j].core));
      Assign(&m->joints[c], j, rule, fmt::format("{}, {}", why, where));
    };
    // Spine: 1 -> lowerback; 2 -> lowerback, upperback; 3+ -> first, middle, last.
    if (!spine.empty()) {
      put(kLowerBack, spine.front(), fmt::format("spine joint 1 of {}", spine.size()));
      if (spine.size() == 2) put(kUpperBack, spine[1], "spine joint 2 of 2");
      if (spine.size() >= 3) {
        const size_t mid = (spine.size() - 1) / 2 + (spine.size() % 2 == 0 ? 1 : 0);
        put(kUpperBack, spine[mid], fmt::format("spine joint {} of {}", mid + 1, spine.size()));
        put(kThorax, spine.back(), fmt::format("spine joint {} of {}", spine.size(), spine.size()));
      }
    }
    if (!neck.empty()) {
      put(kLowerNeck, neck.front(), fmt::format("neck joint 1 of {}", neck.size()));
      if (neck.size() >= 2) put(kUpperNeck, neck.back(), fmt::format("neck joint {} of {}", neck.size(), neck.size()));
    }
    if (head_by_name) Assign(&m->joints[kHead], head, MappingRule::kName, fmt::format("name '{}'", Name(head)));
    else Assign(&m->joints[kHead], head, MappingRule::kTopology, fmt::format("'{}': the top of the chain up from the root", Name(head)));
    axial_top_ = spine.empty() ? root : spine.back();
    head_ = head;
    return Status::Ok();
  }
  // Up from the root through the child carrying the most joints, to the joint the arms
  // branch off, then along its child that continues the spine's direction.
  int HeadByTopology(int root) const {
    int j = -1;
    for (int c : children_[root])
      if (Substantial(c) && (j < 0 || size_[c] > size_[j])) j = c;
    while (j >= 0) {
      std::vector<int> subs;
      for (int c : children_[j])
        if (Substantial(c) || (!parts_[c].helper && !children_[c].empty())) subs.push_back(c);
      if (subs.size() >= 3) {
        const Eigen::Vector3d up = positions_[j] - positions_[root];
        int best = -1;
        double best_cos = -2;
        for (int c : subs) {
          const Eigen::Vector3d d = positions_[c] - positions_[j];
          const double cs = d.norm() > 0 && up.norm() > 0 ? d.normalized().dot(up.normalized()) : -1;
          if (cs > best_cos) best_cos = cs, best = c;
        }
        // The head is the end of that branch (its last non-helper joint).
        int h = best;
        while (true) {
          int next = -1;
          for (int c : children_[h])
            if (!parts_[c].helper && (next < 0 || size_[c] > size_[next])) next = c;
          if (next < 0) break;
          h = next;
        }
        return h;
      }
      if (subs.empty()) return -1;
      j = *std::max_element(subs.begin(), subs.end(), [&](int a, int b) { return size_[a] < size_[b]; });
    }
    return -1;
  }

  // ---- limbs -----------------------------------------------------------------------------
  // The limb chain of one side: named joints of that side (and, where names say nothing,
  // the chain's joints in order), roles assigned in order by a small dynamic programme
  // that fills the most canonical roles.
  Status FindLimb(JointMapping* m, const LimbVocabulary& v, bool left) {
    const bool arm = v.what == "arm";
    const int upper = arm ? (left ? kLHumerus : kRHumerus) : (left ? kLFemur : kRFemur);
    const int lower = upper + 1, end = upper + 2;
    const int base = arm ? axial_top_ : m->root.joint;
    const JointNameParts::Side side = left ? JointNameParts::kLeft : JointNameParts::kRight;
    // The deepest named joint of this limb and side below its base, off the spine.
    int tip = -1;
    for (int j = 0; j < n_; ++j) {
      if (parts_[j].side != side || parts_[j].helper || !RolesOf(v, parts_[j].core)) continue;
      if (!IsAncestor(m->root.joint, j) || OnAxial(*m, j)) continue;
      if (RolesOf(v, parts_[j].core)->front() == kDigit) continue;
      if (tip < 0 || IsAncestor(tip, j)) tip = j;
    }
    std::vector<int> chain;
    MappingRule rule = MappingRule::kName;
    if (tip >= 0) {
      chain = PathBelow(LimbAnchor(*m, tip), tip);
      // Extend past the tip along the chain for a canonical end the names left out.
      ExtendChain(v, &chain);
    } else {
      chain = ChainByTopology(*m, base, arm, left);
      rule = MappingRule::kTopology;
    }
    if (chain.empty()) return Status::Ok();  // checked by CheckHumanoid
    // Roles by dynamic programming over the chain: each joint takes a role later than the
    // one before, among those its name allows (an unknown name allows any); canonical
    // roles weigh 10, the clavicle / hip bone 1.
    const int len = static_cast<int>(chain.size());
    std::vector<std::vector<LimbRole>> allowed(len);
    for (int i = 0; i < len; ++i) {
      const int j = chain[i];
      const auto* roles = parts_[j].helper ? nullptr : RolesOf(v, parts_[j].core);
      if (parts_[j].helper) continue;
      if (roles) allowed[i] = *roles;
      else if (rule == MappingRule::kTopology || parts_[j].side == JointNameParts::kNone ||
               parts_[j].side == side)
        allowed[i] = {kClavicleOrHipBone, kUpper, kLower, kEnd};
    }
    TopologyClavicle(chain, &allowed);
    const auto weight = [](LimbRole r) { return r == kClavicleOrHipBone || r == kDigit ? 1 : 10; };
    // best[i][r]: best score of chain[0..i] with the last assigned role r (kNumLimbRoles = none yet).
    const int R = kNumLimbRoles + 1;
    std::vector<std::vector<int>> best(len + 1, std::vector<int>(R, -1));
    std::vector<std::vector<std::pair<int, int>>> from(len + 1, std::vector<std::pair<int, int>>(R, {-1, -1}));
    best[0][kNumLimbRoles] = 0;
    for (int i = 0; i < len; ++i) {
      // Skipping chain[i] first, so that a tie keeps the role on the joint nearer the body
      // (CMU's "lwrist" before an unnamed finger).
      for (int r = 0; r < R; ++r)
        if (best[i][r] >= 0) best[i + 1][r] = best[i][r], from[i + 1][r] = {r, -1};
      for (int r = 0; r < R; ++r) {
        if (best[i][r] < 0) continue;
        for (LimbRole nr : allowed[i]) {
          if (r != kNumLimbRoles && nr <= r) continue;
          const int s = best[i][r] + weight(nr);
          if (s > best[i + 1][nr]) best[i + 1][nr] = s, from[i + 1][nr] = {r, i};
        }
      }
    }
    int r = static_cast<int>(std::max_element(best[len].begin(), best[len].end()) - best[len].begin());
    std::array<int, kNumLimbRoles> role_joint;
    role_joint.fill(-1);
    for (int i = len; i > 0; --i) {
      const auto [pr, at] = from[i][r];
      if (at >= 0) role_joint[r] = chain[at];
      r = pr;
    }
    if (arm) role_joint[kEnd] = CmuHand(role_joint[kEnd]);
    const std::string_view side_name = left ? "left" : "right";
    const int targets[3] = {upper, lower, end};
    const LimbRole roles[3] = {kUpper, kLower, kEnd};
    const char* ordinal[3] = {"upper", "lower", "end"};
    for (int k = 0; k < 3; ++k) {
      const int j = role_joint[roles[k]];
      if (j < 0) continue;
      const bool named = rule == MappingRule::kName && RolesOf(v, parts_[j].core);
      Assign(&m->joints[targets[k]], j, named ? MappingRule::kName : MappingRule::kTopology,
             named ? fmt::format("name '{}'", Name(j))
                   : fmt::format("'{}': the {} segment of the {} {} chain", Name(j), ordinal[k], side_name, v.what));
    }
    return Status::Ok();
  }
  bool OnAxial(const JointMapping& m, int j) const {
    return j == m.root.joint || IsAncestor(j, head_) || (IsAncestor(m.root.joint, j) && IsAncestor(j, axial_top_));
  }
  // The joint a named limb hangs from: its nearest ancestor on the axial chain.
  int LimbAnchor(const JointMapping& m, int tip) const {
    int j = sk_.joints[tip].parent;
    while (j >= 0 && !OnAxial(m, j)) j = sk_.joints[j].parent;
    return j < 0 ? m.root.joint : j;
  }
  // Follows single non-helper children past the chain's end (a leg named down to its
  // foot whose toes are unnamed gains nothing; one named to the knee gains the ankle).
  void ExtendChain(const LimbVocabulary& v, std::vector<int>* chain) const {
    int j = chain->back();
    for (int steps = 0; steps < 3; ++steps) {
      int next = -1, count = 0;
      for (int c : children_[j])
        if (!parts_[c].helper) next = c, ++count;
      if (count != 1 || RolesOf(v, parts_[next].core)) break;
      chain->push_back(next);
      j = next;
    }
  }
  // CMU: the forearm ends in a short wrist joint (its one dof the forearm's twist) from
  // which "hand" (the hand's own flexion, with the fingers below it) and the thumb branch:
  // the hand is the segment. SMPL's "left_hand" below "left_wrist" is a leaf (the finger
  // tips): the wrist stays.
  int CmuHand(int end) const {
    if (end < 0 || parts_[end].core != "wrist") return end;
    for (int c : children_[end])
      if (parts_[c].core == "hand" && !children_[c].empty()) return c;
    return end;
  }
  // Unnamed chains: a first segment much shorter than the next is a clavicle (arms) or a
  // hip bone (legs), not the limb.
  void TopologyClavicle(const std::vector<int>& chain, std::vector<std::vector<LimbRole>>* allowed) const {
    if (chain.size() < 4) return;
    const auto unnamed = [&](int i) { return (*allowed)[i].size() == 4; };
    if (!unnamed(0)) return;
    const double first = (positions_[chain[1]] - positions_[chain[0]]).norm();
    const double second = (positions_[chain[2]] - positions_[chain[1]]).norm();
    (*allowed)[0] = first < 0.6 * second ? std::vector<LimbRole>{kClavicleOrHipBone} : std::vector<LimbRole>{kUpper};
  }
  // Limb chains without names: the substantial branches off `base` that are not the
  // axial chain; arms off the upper spine, legs off the root; left or right by position.
  std::vector<int> ChainByTopology(const JointMapping& m, int base, bool arm, bool left) const {
    std::vector<int> starts;
    // Arms may branch a joint or two below the top of the spine.
    std::vector<int> bases = {base};
    if (arm)
      for (int j = sk_.joints[base].parent, k = 0; j >= 0 && k < 2 && j != m.root.joint; j = sk_.joints[j].parent, ++k)
        bases.push_back(j);
    for (int b : bases)
      for (int c : children_[b])
        if (Substantial(c) && !OnAxial(m, c)) {
          if (!arm && IsHipsLike(c) && !children_[c].empty()) {
            for (int g : children_[c])
              if (Substantial(g)) starts.push_back(g);
          } else {
            starts.push_back(c);
          }
        }
    // Keep the candidates whose side (by position) is this one.
    const Eigen::Vector3d lateral = Lateral(m);
    std::vector<int> mine;
    for (int s : starts) {
      const double x = (positions_[Deepest(s)] - positions_[m.root.joint]).dot(lateral);
      if ((x > 0) == left && std::abs(x) > 1e-9) mine.push_back(s);
    }
    if (mine.empty()) return {};
    const int s = *std::max_element(mine.begin(), mine.end(), [&](int a, int b) { return height_[a] < height_[b]; });
    std::vector<int> chain;
    for (int j = s; j >= 0;) {
      chain.push_back(j);
      int next = -1;
      for (int c : children_[j])
        if (!parts_[c].helper && (next < 0 || size_[c] > size_[next])) next = c;
      j = next;
    }
    return chain;
  }
  int Deepest(int j) const {
    while (true) {
      int next = -1;
      for (int c : children_[j])
        if (!parts_[c].helper && (next < 0 || height_[c] > height_[next])) next = c;
      if (next < 0) return j;
      j = next;
    }
  }
  // The body's left in pose coordinates: up (root to head) crossed with forward (the feet's
  // direction, else the face's: head to its end), or the named sides' difference.
  Eigen::Vector3d Lateral(const JointMapping& m) const {
    const Eigen::Vector3d up = (positions_[head_] - positions_[m.root.joint]).normalized();
    // Named left and right joints, where some exist, say it directly.
    Eigen::Vector3d named = Eigen::Vector3d::Zero();
    for (int j = 0; j < n_; ++j) {
      if (parts_[j].side == JointNameParts::kLeft) named += positions_[j] - positions_[m.root.joint];
      if (parts_[j].side == JointNameParts::kRight) named -= positions_[j] - positions_[m.root.joint];
    }
    named -= named.dot(up) * up;
    if (named.norm() > 1e-9) return named.normalized();
    // Toes point forward: a leaf two or more segments below the root that is nearly level.
    Eigen::Vector3d fwd = Eigen::Vector3d::Zero();
    for (int j = 1; j < n_; ++j) {
      if (!children_[j].empty() || OnAxial(m, j) || !IsAncestor(m.root.joint, j)) continue;
      const int p = sk_.joints[j].parent;
      const Eigen::Vector3d d = positions_[j] - positions_[p];
      if (d.norm() > 0 && std::abs(d.normalized().dot(up)) < 0.5 && (positions_[j] - positions_[m.root.joint]).dot(up) < 0)
        fwd += d.normalized();
    }
    fwd -= fwd.dot(up) * up;
    return fwd.norm() > 1e-9 ? up.cross(fwd).normalized() : Eigen::Vector3d::Zero();
  }

  // ---- profile, checks, sharing ------------------------------------------------------------
  int ProfileJoint(int c) const {
    if (!o_.profile || !o_.profile->joint_names[c]) return -1;
    for (const auto& name : *o_.profile->joint_names[c]) {
      const int j = sk_.FindJoint(name);
      if (j >= 0) return j;
    }
    return -1;
  }
  void ApplyProfile(JointMapping* m) const {
    if (!o_.profile) return;
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      const auto& names = o_.profile->joint_names[c];
      if (!names) continue;  // unlisted: automatic
      if (names->empty()) {
        Assign(&m->joints[c], -1, MappingRule::kAbsent, fmt::format("profile '{}' says the rig has none", o_.profile->name));
        continue;
      }
      const int j = ProfileJoint(c);
      if (j >= 0) Assign(&m->joints[c], j, MappingRule::kProfile, fmt::format("profile '{}' names '{}'", o_.profile->name, Name(j)));
    }
  }
  Status CheckHumanoid(const JointMapping& m) const {
    std::vector<std::string> missing;
    for (int c : {kLFemur, kRFemur, kLHumerus, kRHumerus})
      if (!m.present(c) && !(o_.profile && o_.profile->joint_names[c] && o_.profile->joint_names[c]->empty()))
        missing.push_back(std::string(CanonicalJointName(c)));
    if (missing.empty()) {
      // One joint may not play two roles.
      std::set<int> used;
      for (int c = 0; c < kNumCanonicalJoints; ++c) {
        const int j = m.joints[c].joint;
        if (j < 0) continue;
        if (!used.insert(j).second || j == m.root.joint)
          return NotFound(fmt::format("ambiguous skeleton: joint '{}' would play two canonical roles (one is {}); give "
                                      "a profile (--profile) that names the joints",
                                      Name(j), CanonicalJointName(c)));
      }
      return Status::Ok();
    }
    std::string list;
    for (const auto& s : missing) list += (list.empty() ? "" : ", ") + s;
    return NotFound(fmt::format(
        "not a humanoid skeleton, or one natmo cannot map: found no {} below the root '{}' (by names such as "
        "LeftUpLeg / thigh_l / UpperLeg_L / lfemur / left_hip and LeftArm / upperarm_l / UpperArm_L / lhumerus, or by "
        "two chains off the root and two off the upper spine); give a profile (--profile) that names the joints",
        list, Name(m.root.joint)));
  }
  // A rig joint whose segment spans several canonical ones shares its rotation with those
  // it spans (DESIGN.md, "Canonical body"). On the spine, absent joints take equal parts of
  // the rotation of the present joint below them: Bandai-Namco's Chest is upperback and
  // thorax. On the neck, a lone neck joint is lowerneck and upperneck; a rig with no neck
  // joint at all has its head joint at the neck's base, and the head's rotation is shared
  // by lowerneck, upperneck and head. A spine with no joint at all stays absent (a rigid
  // torso has no rotation to share). A profile's null says the same as a missing joint.
  void ShareAxialRuns(JointMapping* m) const {
    const auto share = [&](int c, int with) {
      Assign(&m->joints[c], m->joints[with].joint, MappingRule::kShared,
             fmt::format("shares '{}' with {}", Name(m->joints[with].joint), CanonicalJointName(with)));
    };
    int below = -1;
    for (int c : {kLowerBack, kUpperBack, kThorax}) {
      if (m->present(c)) below = c;
      else if (below >= 0) share(c, below);
    }
    if (!m->present(kLowerNeck) && !m->present(kUpperNeck)) {
      for (int c : {kLowerNeck, kUpperNeck}) share(c, kHead);
    } else if (!m->present(kUpperNeck)) {
      share(kUpperNeck, kLowerNeck);
    } else if (!m->present(kLowerNeck)) {
      share(kLowerNeck, kUpperNeck);
    }
  }
  void ListIgnored(JointMapping* m) const {
    std::vector<bool> used(n_, false);
    auto mark = [&](int j) {
      for (; j >= 0 && !used[j]; j = sk_.joints[j].parent) used[j] = true;
    };
    mark(m->root.joint);
    for (const auto& a : m->joints) mark(a.joint);
    for (int j = 0; j < n_; ++j)
      if (!used[j]) m->ignored.push_back(j);
  }

  const Skeleton& sk_;
  const MappingOptions& o_;
  const int n_;
  std::vector<JointNameParts> parts_;
  std::vector<std::vector<int>> children_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<int> height_, size_;
  int axial_top_ = -1, head_ = -1;
};

}  // namespace

Result<JointMapping> MapJoints(const Skeleton& skeleton, const MappingOptions& options) {
  if (skeleton.joints.empty()) return NotFound("not a humanoid skeleton: it has no joints");
  return Mapper(skeleton, options).Run();
}

}  // namespace natmo
