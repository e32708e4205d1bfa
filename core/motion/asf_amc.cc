#include "core/motion/asf_amc.h"

#include <fmt/format.h>

#include <cmath>
#include <map>
#include <unordered_map>

#include "core/common/text_scanner.h"
#include "core/motion/readers.h"

namespace natmo {
namespace {

bool ParseAxisOrder(std::string_view s, std::vector<Axis>* out) {
  out->clear();
  for (char c : s) {
    switch (c) {
      case 'X': case 'x': out->push_back(Axis::kX); break;
      case 'Y': case 'y': out->push_back(Axis::kY); break;
      case 'Z': case 'z': out->push_back(Axis::kZ); break;
      default: return false;
    }
  }
  return out->size() == 3 && (*out)[0] != (*out)[1] && (*out)[1] != (*out)[2] && (*out)[0] != (*out)[2];
}

// Acclaim composes in reverse of the listed order: "XYZ" with angles (a, b, c) -> Rz(c)*Ry(b)*Rx(a).
Eigen::Quaterniond AcclaimCompose(const std::vector<Axis>& listed, const std::vector<double>& angles_rad) {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (size_t i = 0; i < listed.size(); ++i) q = AxisRotation(listed[i], angles_rad[i]) * q;
  return q.normalized();
}

// Inverse of AcclaimCompose (distinct axes).
void AcclaimDecompose(const Eigen::Quaterniond& q, const std::vector<Axis>& listed, std::vector<double>* angles) {
  std::vector<Axis> reversed(listed.rbegin(), listed.rend());
  double tmp[3] = {0, 0, 0};
  DecomposeEuler(q, reversed, tmp);
  angles->assign(listed.size(), 0.0);
  for (size_t i = 0; i < listed.size(); ++i) (*angles)[i] = tmp[listed.size() - 1 - i];
}

bool ParseDof(std::string_view tok, Channel* out) {
  const std::string t = ToLower(tok);
  if (t.size() != 2 || (t[0] != 'r' && t[0] != 't')) return false;
  Axis a;
  if (t[1] == 'x') a = Axis::kX;
  else if (t[1] == 'y') a = Axis::kY;
  else if (t[1] == 'z') a = Axis::kZ;
  else return false;
  *out = {t[0] == 'r' ? Channel::Kind::kRotation : Channel::Kind::kTranslation, a};
  return true;
}

// Limits allow +-inf, which strict ParseDouble refuses.
bool ParseLimit(std::string_view tok, double* out) {
  const std::string t = ToLower(tok);
  if (t == "inf" || t == "+inf") { *out = INFINITY; return true; }
  if (t == "-inf") { *out = -INFINITY; return true; }
  return ParseDouble(tok, out);
}

struct RawBone {
  std::string name;
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();
  double length = 0.0;
  Eigen::Vector3d axis_deg = Eigen::Vector3d::Zero();
  std::vector<Axis> axis_order = {Axis::kX, Axis::kY, Axis::kZ};
  std::vector<Channel> dofs;
  std::vector<std::pair<double, double>> limits;
  int line = 0;
};

std::vector<Axis> RotationAxes(const std::vector<Channel>& channels) {
  std::vector<Axis> out;
  for (const Channel& c : channels)
    if (c.kind == Channel::Kind::kRotation) out.push_back(c.axis);
  return out;
}

}  // namespace

Result<Skeleton> ParseAsf(std::string_view text, const std::string& source) {
  TextScanner sc(source, text);
  Skeleton sk;
  sk.source_format = SourceFormat::kAsfAmc;
  std::string section;
  std::vector<RawBone> bones;
  RawBone* bone = nullptr;
  bool in_limits = false;
  size_t limits_expected = 0;
  std::vector<Channel> root_order;
  std::vector<Axis> root_axis = {Axis::kX, Axis::kY, Axis::kZ};
  Eigen::Vector3d root_orientation = Eigen::Vector3d::Zero();
  std::multimap<std::string, std::string> children;  // parent -> child, in listed order
  std::vector<std::pair<std::string, std::string>> edges;
  bool hierarchy_begun = false, hierarchy_ended = false;
  int hierarchy_line = 0;

  auto read_vec3 = [&](const std::vector<std::string_view>& t, size_t from, Eigen::Vector3d* v) -> Status {
    if (t.size() < from + 3) return sc.Error("'" + std::string(t[0]) + "' needs 3 numbers");
    for (int i = 0; i < 3; ++i)
      if (!ParseDouble(t[from + i], &(*v)[i]))
        return sc.Error("'" + std::string(t[from + i]) + "' is not a finite number");
    return Status::Ok();
  };

  while (sc.NextLine()) {
    const auto line = Trim(sc.line());
    if (line.empty() || line[0] == '#') continue;
    auto t = sc.Tokens();
    if (t[0][0] == ':') {
      section = ToLower(t[0]);
      in_limits = false;
      if (section == ":name" && t.size() > 1) sk.name = std::string(Trim(line.substr(t[0].size())));
      if (section != ":units" && section != ":root" && section != ":bonedata" && section != ":hierarchy") {
        // :version, :name, :documentation and vendor sections (:namespace, ...) are informational.
        section = ":info";
      }
      if (section == ":hierarchy") hierarchy_line = sc.line_number();
      continue;
    }
    if (section == ":units") {
      if (t.size() < 2) return sc.Error("unit '" + std::string(t[0]) + "' needs a value");
      const std::string key = ToLower(t[0]);
      if (key == "mass") {
        if (!ParseDouble(t[1], &sk.asf_mass)) return sc.Error("mass unit is not a number");
      } else if (key == "length") {
        if (!ParseDouble(t[1], &sk.asf_length) || !(sk.asf_length > 0))
          return sc.Error("length unit must be a positive number");
      } else if (key == "angle") {
        const std::string v = ToLower(t[1]);
        if (v == "deg" || v == "degrees") sk.asf_degrees = true;
        else if (v == "rad" || v == "radians") sk.asf_degrees = false;
        else return sc.Error("angle unit must be deg or rad, got '" + std::string(t[1]) + "'");
      }
      // Other units are informational.
    } else if (section == ":root") {
      const std::string key = ToLower(t[0]);
      if (key == "order") {
        root_order.clear();
        for (size_t i = 1; i < t.size(); ++i) {
          Channel ch;
          if (!ParseDof(t[i], &ch)) return sc.Error("root order entry '" + std::string(t[i]) + "' is not TX..RZ");
          for (const Channel& seen : root_order)
            if (seen == ch) return sc.Error("root order lists '" + std::string(t[i]) + "' twice");
          root_order.push_back(ch);
        }
      } else if (key == "axis") {
        if (t.size() != 2 || !ParseAxisOrder(t[1], &root_axis)) return sc.Error("root axis must be like XYZ");
      } else if (key == "position") {
        NATMO_RETURN_IF_ERROR(read_vec3(t, 1, &sk.asf_root_position));
      } else if (key == "orientation") {
        NATMO_RETURN_IF_ERROR(read_vec3(t, 1, &root_orientation));
      } else {
        return sc.Error("unknown :root entry '" + std::string(t[0]) + "'");
      }
    } else if (section == ":bonedata") {
      const std::string key = ToLower(t[0]);
      if (in_limits && (t[0][0] == '(' || key == "limits")) {
        // Continuation line of limits.
      } else {
        in_limits = false;
      }
      if (key == "begin") {
        if (bone) return sc.Error("'begin' inside a bone that did not 'end'");
        bones.emplace_back();
        bone = &bones.back();
        bone->line = sc.line_number();
      } else if (key == "end") {
        if (!bone) return sc.Error("'end' without 'begin'");
        if (bone->name.empty()) return sc.ErrorAt(bone->line, "bone without a name");
        if (bone->limits.size() != 0 && bone->limits.size() != bone->dofs.size())
          return sc.Error("bone '" + bone->name + "' has " + std::to_string(bone->dofs.size()) + " dofs but " +
                          std::to_string(bone->limits.size()) + " limits");
        bone = nullptr;
      } else if (!bone) {
        return sc.Error("'" + std::string(t[0]) + "' outside begin/end");
      } else if (key == "id") {
      } else if (key == "name") {
        if (t.size() != 2) return sc.Error("name needs one word");
        bone->name = std::string(t[1]);
      } else if (key == "direction") {
        NATMO_RETURN_IF_ERROR(read_vec3(t, 1, &bone->direction));
      } else if (key == "length") {
        if (t.size() != 2 || !ParseDouble(t[1], &bone->length) || bone->length < 0)
          return sc.Error("length must be a non-negative number");
      } else if (key == "axis") {
        NATMO_RETURN_IF_ERROR(read_vec3(t, 1, &bone->axis_deg));
        if (t.size() != 5 || !ParseAxisOrder(t[4], &bone->axis_order))
          return sc.Error("bone axis needs three angles and an order like XYZ");
      } else if (key == "dof") {
        bone->dofs.clear();
        for (size_t i = 1; i < t.size(); ++i) {
          Channel ch;
          if (!ParseDof(t[i], &ch))
            return sc.Error("dof '" + std::string(t[i]) + "' of bone '" + bone->name +
                            "' is not supported (rx ry rz tx ty tz)");
          for (const Channel& seen : bone->dofs)
            if (seen == ch) return sc.Error("dof '" + std::string(t[i]) + "' listed twice");
          bone->dofs.push_back(ch);
        }
      } else if (key == "limits" || t[0][0] == '(') {
        if (key == "limits") {
          in_limits = true;
          limits_expected = bone->dofs.size();
          t.erase(t.begin());
        }
        if (!in_limits) return sc.Error("limit values outside a 'limits' entry");
        // Tokens like "(-160.0", "20.0)" or "(", "-160.0", "20.0", ")".
        std::vector<double> nums;
        for (auto tok : t) {
          std::string s(tok);
          std::erase(s, '(');
          std::erase(s, ')');
          if (s.empty()) continue;
          double v;
          if (!ParseLimit(s, &v)) return sc.Error("limit '" + std::string(tok) + "' is not a number");
          nums.push_back(v);
        }
        if (nums.size() % 2 != 0) return sc.Error("limits come in (min max) pairs");
        for (size_t i = 0; i < nums.size(); i += 2) bone->limits.emplace_back(nums[i], nums[i + 1]);
        if (bone->limits.size() > limits_expected)
          return sc.Error("more limits than dofs for bone '" + bone->name + "'");
      } else if (key == "bodymass" || key == "cofmass") {
        // Informational.
      } else {
        return sc.Error("unknown bone entry '" + std::string(t[0]) + "'");
      }
    } else if (section == ":hierarchy") {
      const std::string key = ToLower(t[0]);
      if (key == "begin") { hierarchy_begun = true; continue; }
      if (key == "end") { hierarchy_ended = true; continue; }
      if (!hierarchy_begun || hierarchy_ended) return sc.Error("hierarchy entry outside begin/end");
      for (size_t i = 1; i < t.size(); ++i) edges.emplace_back(std::string(t[0]), std::string(t[i]));
    } else if (section == ":info") {
      // Free text.
    } else {
      return sc.Error("data before the first ASF section");
    }
  }
  if (bone) return sc.ErrorAt(bone->line, "truncated: bone '" + bone->name + "' has no 'end'");
  if (!hierarchy_begun) return sc.Error("truncated: no :hierarchy section");
  if (!hierarchy_ended) return sc.Error("truncated: :hierarchy has no 'end'");

  std::unordered_map<std::string, size_t> by_name;
  for (size_t i = 0; i < bones.size(); ++i) {
    if (ToLower(bones[i].name) == "root") return sc.ErrorAt(bones[i].line, "a bone may not be called 'root'");
    if (!by_name.emplace(bones[i].name, i).second)
      return sc.ErrorAt(bones[i].line, "duplicate bone name '" + bones[i].name + "'");
  }
  std::unordered_map<std::string, std::string> parent_of;
  for (const auto& [p, c] : edges) {
    if (p != "root" && !by_name.count(p))
      return sc.ErrorAt(hierarchy_line, "hierarchy names unknown bone '" + p + "'");
    if (!by_name.count(c)) return sc.ErrorAt(hierarchy_line, "hierarchy names unknown bone '" + c + "'");
    if (!parent_of.emplace(c, p).second)
      return sc.ErrorAt(hierarchy_line, "bone '" + c + "' has two parents in the hierarchy");
    children.emplace(p, c);
  }

  // Root joint.
  Joint root;
  root.name = "root";
  root.channels = root_order;
  std::vector<double> orient_rad = {root_orientation.x(), root_orientation.y(), root_orientation.z()};
  if (sk.asf_degrees)
    for (double& v : orient_rad) v *= kDegToRad;
  // "orientation a b c" pairs with "axis" order as listed.
  std::vector<double> orient_listed(3);
  for (int i = 0; i < 3; ++i) orient_listed[i] = orient_rad[static_cast<int>(root_axis[i])];
  root.axis_frame = AcclaimCompose(root_axis, orient_listed);
  root.offset = sk.asf_root_position;
  sk.asf_root_axis_order = root_axis;
  sk.joints.push_back(root);

  // Depth-first from the root in hierarchy order: parents precede children.
  std::vector<std::pair<std::string, int>> stack;
  auto push_children = [&](const std::string& name, int index) {
    auto range = children.equal_range(name);
    std::vector<std::string> kids;
    for (auto it = range.first; it != range.second; ++it) kids.push_back(it->second);
    for (auto it = kids.rbegin(); it != kids.rend(); ++it) stack.emplace_back(*it, index);
  };
  push_children("root", 0);
  while (!stack.empty()) {
    auto [name, parent] = stack.back();
    stack.pop_back();
    const RawBone& b = bones[by_name.at(name)];
    Joint j;
    j.name = b.name;
    j.parent = parent;
    // The joint sits at its parent's bone end: offset = parent's bone vector (zero for the root).
    j.offset = parent == 0 ? Eigen::Vector3d::Zero() : *sk.joints[parent].end_offset;
    const double norm = b.direction.norm();
    j.end_offset = norm > 0 ? Eigen::Vector3d(b.direction / norm * b.length) : Eigen::Vector3d::Zero();
    j.channels = b.dofs;
    j.limits = b.limits;
    std::vector<double> axis_listed(3);
    for (int i = 0; i < 3; ++i)
      axis_listed[i] = b.axis_deg[static_cast<int>(b.axis_order[i])] * (sk.asf_degrees ? kDegToRad : 1.0);
    j.axis_frame = AcclaimCompose(b.axis_order, axis_listed);
    const int index = sk.num_joints();
    sk.joints.push_back(std::move(j));
    if (sk.num_joints() > 4096) return sc.Error("more than 4096 bones");
    push_children(name, index);
  }
  if (sk.num_joints() != static_cast<int>(bones.size()) + 1) {
    for (const RawBone& b : bones)
      if (sk.FindJoint(b.name) < 0)
        return sc.ErrorAt(b.line, "bone '" + b.name + "' is not connected to the root in :hierarchy");
  }
  sk.meters_per_unit = 0.0254 / sk.asf_length;
  return sk;
}

Result<Motion> ParseAmc(std::string_view text, const std::string& source, const Skeleton& skeleton,
                        double frame_rate) {
  if (!(frame_rate > 0) || !std::isfinite(frame_rate))
    return InvalidArgument(source + ": AMC frame rate must be positive");
  if (skeleton.source_format != SourceFormat::kAsfAmc || skeleton.joints.empty())
    return FailedPrecondition(source + ": an AMC file needs an ASF skeleton");
  TextScanner sc(source, text);
  Motion m;
  m.skeleton = skeleton;
  m.frame_rate = frame_rate;
  const int nj = skeleton.num_joints();
  bool degrees = skeleton.asf_degrees;
  bool fully_specified = false;
  // :FORCE-ALL-JOINTS-BE-3DOF (the CMU/USC mocapPlayer tools' output): every bone line but
  // the root's holds 3 values, the bone's own dofs in ASF order, then zeros.
  bool force_three = false;
  int nonzero_padding = 0, padding_line = 0;
  std::unordered_map<std::string, int> index;
  for (int j = 0; j < nj; ++j) index.emplace(skeleton.joints[j].name, j);
  std::vector<int> needs_data;  // joints with dofs
  for (int j = 0; j < nj; ++j)
    if (!skeleton.joints[j].channels.empty()) needs_data.push_back(j);
  std::vector<std::vector<Axis>> rot_axes(nj);
  for (int j = 0; j < nj; ++j) rot_axes[j] = RotationAxes(skeleton.joints[j].channels);

  long long expected_number = -1;
  std::vector<char> seen(nj, 0);
  int frame_line = 0;
  bool in_frame = false;
  const double angle_scale_deg = kDegToRad;
  // `at_end`: the file stops inside this frame. Published CMU files do that (07_12-walk.amc):
  // the missing bones keep the previous frame's values and the motion carries a warning.
  auto finish_frame = [&](bool at_end) -> Status {
    if (!in_frame || !fully_specified) return Status::Ok();
    std::string carried;
    for (int j : needs_data) {
      if (seen[j]) continue;
      if (!at_end || m.num_frames < 2)
        return sc.ErrorAt(frame_line, "frame " + std::to_string(expected_number - 1) + ": bone '" +
                                          skeleton.joints[j].name + "' is missing from a :FULLY-SPECIFIED file");
      const size_t cur = static_cast<size_t>(m.num_frames - 1) * nj + j, prev = cur - nj;
      m.rotations[cur] = m.rotations[prev];
      m.translations[cur] = m.translations[prev];
      carried += (carried.empty() ? "" : ", ") + skeleton.joints[j].name;
    }
    if (!carried.empty())
      m.warnings.push_back(source + ":" + std::to_string(frame_line) + ": the file ends inside frame " +
                           std::to_string(expected_number - 1) + "; " + carried + " repeat the previous frame");
    return Status::Ok();
  };
  std::vector<double> angles;
  std::vector<std::string_view> t;
  // Bones come in the same order every frame: each bone's successor in the last frame is
  // tried before the name lookup (a string compare instead of a hash and an allocation).
  std::vector<int> next_bone(static_cast<size_t>(nj) + 1, -1);  // [nj]: a frame's first
  int previous_bone = nj;
  while (sc.NextLine()) {
    const auto line = Trim(sc.line());
    if (line.empty() || line[0] == '#') continue;
    sc.Tokens(&t);
    if (t[0][0] == ':') {
      const std::string k = ToLower(t[0]);
      if (k == ":fully-specified") fully_specified = true;
      else if (k == ":degrees") degrees = true;
      else if (k == ":radians") degrees = false;
      else if (k == ":force-all-joints-be-3dof") force_three = true;
      else return sc.Error("unknown AMC keyword '" + std::string(t[0]) + "'");
      if (in_frame) return sc.Error("keyword after the first frame");
      continue;
    }
    long long number;
    if (t.size() == 1 && ParseInt(t[0], &number)) {
      NATMO_RETURN_IF_ERROR(finish_frame(false));
      if (expected_number >= 0 && number != expected_number)
        return sc.Error("frame number " + std::to_string(number) + " follows " + std::to_string(expected_number - 1) +
                        "; frames must be consecutive");
      expected_number = number + 1;
      if (m.num_frames >= 10'000'000) return sc.Error("more than 10,000,000 frames");
      // New frame starts at rest.
      for (int j = 0; j < nj; ++j) {
        m.rotations.push_back(Eigen::Quaterniond::Identity());
        m.translations.push_back(skeleton.joints[j].offset);
      }
      ++m.num_frames;
      m.frame_lines.push_back(sc.line_number());
      std::fill(seen.begin(), seen.end(), 0);
      frame_line = sc.line_number();
      in_frame = true;
      previous_bone = nj;
      continue;
    }
    if (!in_frame) return sc.Error("bone data before the first frame number");
    int j = next_bone[static_cast<size_t>(previous_bone)];
    if (j < 0 || skeleton.joints[j].name != t[0]) {
      auto it = index.find(std::string(t[0]));
      if (it == index.end()) return sc.Error("unknown bone '" + std::string(t[0]) + "' (not in the ASF)");
      j = it->second;
      next_bone[static_cast<size_t>(previous_bone)] = j;
    }
    previous_bone = j;
    const Joint& joint = skeleton.joints[j];
    if (seen[j]) return sc.Error("bone '" + joint.name + "' appears twice in one frame");
    seen[j] = 1;
    const bool padded = force_three && j != 0 && joint.channels.size() <= 3;
    if (padded ? t.size() - 1 != 3 : t.size() - 1 != joint.channels.size())
      return sc.Error("bone '" + joint.name + "' has " + std::to_string(t.size() - 1) + " values; " +
                      (padded ? std::string("a :FORCE-ALL-JOINTS-BE-3DOF file gives every bone 3")
                              : "its ASF dofs are " + std::to_string(joint.channels.size())));
    if (padded)
      for (size_t c = joint.channels.size(); c < 3; ++c) {
        double pad;
        if (!ParseDouble(t[c + 1], &pad))
          return sc.Error("bone '" + joint.name + "' padding value '" + std::string(t[c + 1]) + "' is not a number");
        if (pad != 0.0 && nonzero_padding++ == 0) padding_line = sc.line_number();
      }
    const size_t base = static_cast<size_t>(m.num_frames - 1) * nj + j;
    angles.clear();
    Eigen::Vector3d tr = joint.offset;
    for (size_t c = 0; c < joint.channels.size(); ++c) {
      double v;
      if (!ParseDouble(t[c + 1], &v)) {
        if (!IsNonFiniteNumber(t[c + 1]))
          return sc.Error("bone '" + joint.name + "' value " + std::to_string(c + 1) + ": '" + std::string(t[c + 1]) +
                          "' is not a number");
        v = 0.0;  // recorded: refused later only where it reaches the canonical body
        m.nonfinite.push_back({m.num_frames - 1, j, sc.line_number()});
      }
      if (joint.channels[c].kind == Channel::Kind::kTranslation) tr[static_cast<int>(joint.channels[c].axis)] = v;
      else angles.push_back(degrees ? v * angle_scale_deg : v);
    }
    const Eigen::Quaterniond mrot = AcclaimCompose(rot_axes[j], angles);
    m.rotations[base] = (joint.axis_frame * mrot * joint.axis_frame.conjugate()).normalized();
    m.translations[base] = tr;
  }
  NATMO_RETURN_IF_ERROR(finish_frame(true));
  if (m.num_frames == 0) return sc.Error("no frames in AMC file");
  if (nonzero_padding > 0)
    m.warnings.push_back(fmt::format("{}:{}: {} padding value(s) of a :FORCE-ALL-JOINTS-BE-3DOF file are not 0; natmo "
                                     "reads each bone's own dofs only",
                                     source, padding_line, nonzero_padding));
  NATMO_RETURN_IF_ERROR(m.Validate().WithContext(source));
  return m;
}

std::string WriteAsf(const Skeleton& sk) {
  std::string out = ":version 1.10\n:name " + (sk.name.empty() ? std::string("natmo") : sk.name) + "\n";
  out += fmt::format(":units\n  mass {:.10g}\n  length {:.10g}\n  angle {}\n", sk.asf_mass, sk.asf_length,
                     sk.asf_degrees ? "deg" : "rad");
  out += ":documentation\n  written by natmo\n:root\n  order";
  const Joint& root = sk.joints[0];
  auto dof_name = [](const Channel& c, bool upper) {
    std::string s(1, c.kind == Channel::Kind::kRotation ? 'r' : 't');
    s += "xyz"[static_cast<int>(c.axis)];
    if (upper)
      for (char& ch : s) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
    return s;
  };
  for (const Channel& c : root.channels) {
    out += ' ';
    out += dof_name(c, true);
  }
  const double ang = sk.asf_degrees ? kRadToDeg : 1.0;
  std::string order;
  for (Axis a : sk.asf_root_axis_order) order += "XYZ"[static_cast<int>(a)];
  std::vector<double> orient;
  AcclaimDecompose(root.axis_frame, sk.asf_root_axis_order, &orient);
  Eigen::Vector3d orient_xyz;
  for (int i = 0; i < 3; ++i) orient_xyz[static_cast<int>(sk.asf_root_axis_order[i])] = orient[i] * ang;
  out += fmt::format("\n  axis {}\n  position {:.10g} {:.10g} {:.10g}\n  orientation {:.10g} {:.10g} {:.10g}\n", order,
                     root.offset.x(), root.offset.y(), root.offset.z(), orient_xyz.x(), orient_xyz.y(),
                     orient_xyz.z());
  out += ":bonedata\n";
  const std::vector<Axis> xyz = {Axis::kX, Axis::kY, Axis::kZ};
  for (int j = 1; j < sk.num_joints(); ++j) {
    const Joint& b = sk.joints[j];
    const Eigen::Vector3d v = b.end_offset.value_or(Eigen::Vector3d::Zero());
    const double len = v.norm();
    const Eigen::Vector3d dir = len > 0 ? Eigen::Vector3d(v / len) : Eigen::Vector3d::Zero();
    std::vector<double> axis;
    AcclaimDecompose(b.axis_frame, xyz, &axis);
    out += fmt::format("  begin\n    id {}\n    name {}\n    direction {:.12g} {:.12g} {:.12g}\n    length {:.12g}\n",
                       j, b.name, dir.x(), dir.y(), dir.z(), len);
    out += fmt::format("    axis {:.12g} {:.12g} {:.12g} XYZ\n", axis[0] * ang, axis[1] * ang, axis[2] * ang);
    if (!b.channels.empty()) {
      out += "    dof";
      for (const Channel& c : b.channels) {
        out += ' ';
        out += dof_name(c, false);
      }
      out += "\n";
      for (size_t i = 0; i < b.limits.size(); ++i)
        out += fmt::format("    {}({:.10g} {:.10g})\n", i == 0 ? "limits " : "       ", b.limits[i].first,
                           b.limits[i].second);
    }
    out += "  end\n";
  }
  out += ":hierarchy\n  begin\n";
  for (int j = 0; j < sk.num_joints(); ++j) {
    const auto kids = sk.Children(j);
    if (kids.empty()) continue;
    out += "    " + sk.joints[j].name;
    for (int c : kids) out += " " + sk.joints[c].name;
    out += "\n";
  }
  out += "  end\n";
  return out;
}

Result<std::string> WriteAmc(const Motion& m) {
  const Skeleton& sk = m.skeleton;
  if (sk.source_format != SourceFormat::kAsfAmc)
    return FailedPrecondition("AMC output needs a skeleton read from ASF (dofs and axis frames); write BVH instead");
  std::string out = ":FULLY-SPECIFIED\n";
  out += sk.asf_degrees ? ":DEGREES\n" : ":RADIANS\n";
  const double ang = sk.asf_degrees ? kRadToDeg : 1.0;
  std::vector<std::vector<Axis>> rot_axes(sk.num_joints());
  for (int j = 0; j < sk.num_joints(); ++j) rot_axes[j] = RotationAxes(sk.joints[j].channels);
  std::vector<double> angles;
  for (int f = 0; f < m.num_frames; ++f) {
    out += fmt::format("{}\n", f + 1);
    for (int j = 0; j < sk.num_joints(); ++j) {
      const Joint& joint = sk.joints[j];
      if (joint.channels.empty()) continue;
      const Eigen::Quaterniond mrot = joint.axis_frame.conjugate() * m.rotation(f, j) * joint.axis_frame;
      angles.clear();
      if (!rot_axes[j].empty()) AcclaimDecompose(mrot, rot_axes[j], &angles);
      out += joint.name;
      size_t r = 0;
      for (const Channel& c : joint.channels) {
        const double v = c.kind == Channel::Kind::kTranslation ? m.translation(f, j)[static_cast<int>(c.axis)]
                                                               : angles[r++] * ang;
        out += fmt::format(" {:.10g}", v);
      }
      out += "\n";
    }
  }
  return out;
}

}  // namespace natmo

namespace natmo {
namespace {
class Amc final : public MotionReader {
 public:
  std::string_view format() const override { return "amc"; }
  std::vector<std::string_view> extensions() const override { return {".amc"}; }
  Result<Motion> Read(std::string_view bytes, const ReadOptions& o, const std::string& source) const override {
    if (o.asf_text.empty()) return InvalidArgument(source + ": AMC motion needs its ASF skeleton");
    NATMO_ASSIGN_OR_RETURN(Skeleton sk, ParseAsf(o.asf_text, source + " (asf)"));
    return ParseAmc(bytes, source, sk, o.amc_frame_rate);
  }
};
}  // namespace

const MotionReader& AmcReader() {
  static const Amc reader;
  return reader;
}

}  // namespace natmo
