// Test-side writers for the keyframed and archive formats natmo reads but never writes:
// glTF 2.0 (.gltf with a data: URI buffer, or .glb) and AMASS-style .npz. They write what
// the formats' specifications say, from a Motion whose every rest rotation is identity (a
// BVH-like skeleton), so that a reader's result can be compared with the source motion.
#pragma once

#include <fmt/format.h>
#include <zip.h>

#include <cstdint>
#include <cmath>
#include <cstring>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "core/motion/motion.h"
#include "tests/test_util.h"

namespace natmo::testing {

inline std::string Base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8) | uint8_t(in[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out += k[(v >> s) & 63];
  }
  if (i + 1 == in.size()) {
    const uint32_t v = uint8_t(in[i]) << 16;
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == in.size()) {
    const uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += k[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

inline std::string FromBase64(const std::string& in) {
  static const std::string k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  int val = 0, bits = -8;
  for (char c : in) {
    const size_t p = k.find(c);
    if (p == std::string::npos) break;  // '=' padding ends it
    val = (val << 6) + static_cast<int>(p);
    bits += 6;
    if (bits >= 0) {
      out += static_cast<char>((val >> bits) & 0xFF);
      bits -= 8;
    }
  }
  return out;
}

struct GltfAnimation {
  std::string name;
  const Motion* motion = nullptr;  // its rotations per joint, its root translation
};

// A glTF document of the skeleton of `animations[0].motion` (one node per joint, named as
// the joint, translation = offset; an End Site becomes a child node "<joint>_end") and one
// animation per entry: LINEAR rotation channels on every joint, translation channels on the
// root and on every joint whose translation moves (Bandai-Namco's Hips under a static root).
// `binary`: a .glb (JSON chunk + BIN chunk); else .gltf text with a base64 data: URI.
// `meters_per_unit`: lengths are written times this (glTF's unit is the meter); rotations
// and times are written as the 32-bit floats glTF holds, from the motion's doubles.
inline std::string WriteGltf(const std::vector<GltfAnimation>& animations, bool binary, double meters_per_unit = 1.0) {
  const Skeleton& sk = animations.at(0).motion->skeleton;
  std::string bin;
  nlohmann::json views = nlohmann::json::array(), accessors = nlohmann::json::array();
  const auto add_floats = [&](const std::vector<float>& v, const char* type, int count) {
    while (bin.size() % 4) bin += '\0';
    views.push_back({{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", v.size() * 4}});
    bin.append(reinterpret_cast<const char*>(v.data()), v.size() * 4);
    nlohmann::json a = {{"bufferView", views.size() - 1}, {"componentType", 5126}, {"count", count}, {"type", type}};
    if (std::string(type) == "SCALAR") a["min"] = {v.front()}, a["max"] = {v.back()};
    accessors.push_back(a);
    return static_cast<int>(accessors.size()) - 1;
  };
  nlohmann::json nodes = nlohmann::json::array();
  std::vector<std::vector<int>> children(sk.joints.size());
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const auto& joint = sk.joints[j];
    const Eigen::Vector3d o = joint.offset * meters_per_unit;
    nodes.push_back({{"name", joint.name}, {"translation", {o.x(), o.y(), o.z()}}});
    if (joint.parent >= 0) children[joint.parent].push_back(static_cast<int>(j));
  }
  for (size_t j = 0; j < sk.joints.size(); ++j) {
    const auto& e = sk.joints[j].end_offset;
    if (e && children[j].empty()) {
      const Eigen::Vector3d o = *e * meters_per_unit;
      nodes.push_back({{"name", sk.joints[j].name + "_end"}, {"translation", {o.x(), o.y(), o.z()}}});
      children[j].push_back(static_cast<int>(nodes.size()) - 1);
    }
  }
  for (size_t j = 0; j < sk.joints.size(); ++j)
    if (!children[j].empty()) nodes[j]["children"] = children[j];
  nlohmann::json anims = nlohmann::json::array();
  for (const auto& a : animations) {
    const Motion& m = *a.motion;
    std::vector<float> times(m.num_frames);
    for (int f = 0; f < m.num_frames; ++f) times[f] = static_cast<float>(f / m.frame_rate);
    const int input = add_floats(times, "SCALAR", m.num_frames);
    nlohmann::json samplers = nlohmann::json::array(), channels = nlohmann::json::array();
    for (int j = 0; j < sk.num_joints(); ++j) {
      std::vector<float> q;
      for (int f = 0; f < m.num_frames; ++f) {
        const auto& r = m.rotation(f, j);
        q.insert(q.end(), {float(r.x()), float(r.y()), float(r.z()), float(r.w())});
      }
      samplers.push_back({{"input", input}, {"output", add_floats(q, "VEC4", m.num_frames)}, {"interpolation", "LINEAR"}});
      channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", j}, {"path", "rotation"}}}});
    }
    for (int j = 0; j < sk.num_joints(); ++j) {
      bool moves = j == 0;
      for (int f = 0; f < m.num_frames && !moves; ++f) moves = m.translation(f, j) != sk.joints[j].offset;
      if (!moves) continue;
      std::vector<float> t;
      for (int f = 0; f < m.num_frames; ++f) {
        const Eigen::Vector3d p = m.translation(f, j) * meters_per_unit;
        t.insert(t.end(), {float(p.x()), float(p.y()), float(p.z())});
      }
      samplers.push_back({{"input", input}, {"output", add_floats(t, "VEC3", m.num_frames)}, {"interpolation", "LINEAR"}});
      channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", j}, {"path", "translation"}}}});
    }
    anims.push_back({{"name", a.name}, {"samplers", samplers}, {"channels", channels}});
  }
  while (bin.size() % 4) bin += '\0';
  nlohmann::json buffer = {{"byteLength", bin.size()}};
  if (!binary) buffer["uri"] = "data:application/octet-stream;base64," + Base64(bin);
  nlohmann::json doc = {{"asset", {{"version", "2.0"}, {"generator", "natmo tests"}}},
                        {"scene", 0},
                        {"scenes", {{{"nodes", {0}}}}},
                        {"nodes", nodes},
                        {"buffers", {buffer}},
                        {"bufferViews", views},
                        {"accessors", accessors},
                        {"animations", anims}};
  std::string json = doc.dump();
  if (!binary) return json;
  while (json.size() % 4) json += ' ';
  std::string glb;
  const auto u32 = [&](uint32_t v) { glb.append(reinterpret_cast<const char*>(&v), 4); };
  glb += "glTF";
  u32(2);
  u32(static_cast<uint32_t>(12 + 8 + json.size() + 8 + bin.size()));
  u32(static_cast<uint32_t>(json.size()));
  u32(0x4E4F534A);  // JSON
  glb += json;
  u32(static_cast<uint32_t>(bin.size()));
  u32(0x004E4942);  // BIN
  glb += bin;
  return glb;
}

// A Collada 1.4.1 document of `m`'s skeleton (one JOINT node per joint, named and id'd as
// the joint, its rest matrix the offset; an End Site becomes a child "<joint>_end") and one
// animation: a LINEAR float4x4 matrix channel per joint, every frame. Collada is text: the
// numbers are written with 17 significant digits (the motion's doubles), in meters
// (`meters_per_unit` times the motion's lengths).
inline std::string WriteCollada(const Motion& m, double meters_per_unit) {
  const Skeleton& sk = m.skeleton;
  const auto matrix = [&](const Eigen::Vector3d& t, const Eigen::Quaterniond& q) {
    Eigen::Matrix4d a = Eigen::Matrix4d::Identity();
    a.block<3, 3>(0, 0) = q.normalized().toRotationMatrix();
    a.block<3, 1>(0, 3) = t * meters_per_unit;
    std::string out;
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) out += fmt::format("{:.17g} ", a(r, c));
    return out;
  };
  std::string anims;
  std::string times;
  for (int f = 0; f < m.num_frames; ++f) times += fmt::format("{:.17g} ", f / m.frame_rate);
  for (int j = 0; j < sk.num_joints(); ++j) {
    const std::string id = sk.joints[j].name;
    std::string out, interp;
    for (int f = 0; f < m.num_frames; ++f) out += matrix(m.translation(f, j), m.rotation(f, j)), interp += "LINEAR ";
    anims += fmt::format(
        "<animation id=\"{0}-anim\">"
        "<source id=\"{0}-time\"><float_array id=\"{0}-time-array\" count=\"{1}\">{2}</float_array><technique_common>"
        "<accessor source=\"#{0}-time-array\" count=\"{1}\" stride=\"1\"><param name=\"TIME\" type=\"float\"/></accessor>"
        "</technique_common></source>"
        "<source id=\"{0}-out\"><float_array id=\"{0}-out-array\" count=\"{3}\">{4}</float_array><technique_common>"
        "<accessor source=\"#{0}-out-array\" count=\"{1}\" stride=\"16\"><param name=\"TRANSFORM\" type=\"float4x4\"/>"
        "</accessor></technique_common></source>"
        "<source id=\"{0}-interp\"><Name_array id=\"{0}-interp-array\" count=\"{1}\">{5}</Name_array><technique_common>"
        "<accessor source=\"#{0}-interp-array\" count=\"{1}\" stride=\"1\"><param name=\"INTERPOLATION\" type=\"name\"/>"
        "</accessor></technique_common></source>"
        "<sampler id=\"{0}-sampler\"><input semantic=\"INPUT\" source=\"#{0}-time\"/><input semantic=\"OUTPUT\" "
        "source=\"#{0}-out\"/><input semantic=\"INTERPOLATION\" source=\"#{0}-interp\"/></sampler>"
        "<channel source=\"#{0}-sampler\" target=\"{0}/transform\"/></animation>\n",
        id, m.num_frames, times, 16 * m.num_frames, out, interp);
  }
  std::vector<std::vector<int>> children(sk.joints.size());
  for (int j = 1; j < sk.num_joints(); ++j) children[sk.joints[j].parent].push_back(j);
  std::function<std::string(int)> node = [&](int j) {
    const auto& joint = sk.joints[j];
    std::string s = fmt::format("<node id=\"{0}\" name=\"{0}\" sid=\"{0}\" type=\"JOINT\"><matrix sid=\"transform\">{1}</matrix>",
                                joint.name, matrix(joint.offset, Eigen::Quaterniond::Identity()));
    for (int c : children[j]) s += node(c);
    if (joint.end_offset && children[j].empty())
      s += fmt::format("<node id=\"{0}_end\" name=\"{0}_end\" sid=\"{0}_end\" type=\"JOINT\"><matrix sid=\"transform\">{1}</matrix></node>",
                       joint.name, matrix(*joint.end_offset, Eigen::Quaterniond::Identity()));
    return s + "</node>";
  };
  return "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
         "<COLLADA xmlns=\"http://www.collada.org/2005/11/COLLADASchema\" version=\"1.4.1\">"
         "<asset><unit name=\"meter\" meter=\"1\"/><up_axis>Y_UP</up_axis></asset>\n"
         "<library_animations>\n" + anims + "</library_animations>\n"
         "<library_visual_scenes><visual_scene id=\"Scene\" name=\"Scene\">" + node(0) +
         "</visual_scene></library_visual_scenes><scene><instance_visual_scene url=\"#Scene\"/></scene></COLLADA>\n";
}

// An ASCII FBX 7.4 document of `m`: one LimbNode Model per joint (its Lcl Translation the
// offset; an End Site becomes a static child "<joint>_end"), one animation stack whose layer has an Lcl Translation and an Lcl Rotation curve
// node per joint (Euler XYZ in degrees, FBX's default order: R = Rz Ry Rx), a key every
// frame. Key times are FBX's integer ticks (1/46186158000 s), values are written with 17
// digits (FBX's KeyValueFloat holds them as floats), lengths in the motion's units with
// UnitScaleFactor saying how many centimetres one is.
inline std::string WriteFbxAscii(const Motion& m) {
  const Skeleton& sk = m.skeleton;
  constexpr long long kTicksPerSecond = 46186158000LL;
  std::string objects, connections;
  const auto model_id = [](int j) { return 1000000 + j; };
  long long next_id = 2000000;
  const long long stack = next_id++, layer = next_id++;
  std::string times;
  for (int f = 0; f < m.num_frames; ++f)
    times += fmt::format("{}{}", f ? "," : "", static_cast<long long>(std::llround(f * kTicksPerSecond / m.frame_rate)));
  const auto curve = [&](const std::vector<double>& v, long long node, const char* axis) {
    const long long id = next_id++;
    std::string values;
    for (size_t i = 0; i < v.size(); ++i) values += fmt::format("{}{:.17g}", i ? "," : "", v[i]);
    objects += fmt::format(
        "\tAnimationCurve: {}, \"AnimCurve::\", \"\" {{\n\t\tDefault: 0\n\t\tKeyVer: 4008\n"
        "\t\tKeyTime: *{} {{\n\t\t\ta: {}\n\t\t}}\n\t\tKeyValueFloat: *{} {{\n\t\t\ta: {}\n\t\t}}\n"
        "\t\tKeyAttrFlags: *1 {{\n\t\t\ta: 260\n\t\t}}\n\t\tKeyAttrDataFloat: *4 {{\n\t\t\ta: 0,0,0,0\n\t\t}}\n"
        "\t\tKeyAttrRefCount: *1 {{\n\t\t\ta: {}\n\t\t}}\n\t}}\n",
        id, m.num_frames, times, v.size(), values, m.num_frames);
    connections += fmt::format("\tC: \"OP\",{},{}, \"d|{}\"\n", id, node, axis);
  };
  for (int j = 0; j < sk.num_joints(); ++j) {
    const auto& joint = sk.joints[j];
    objects += fmt::format(
        "\tModel: {}, \"Model::{}\", \"LimbNode\" {{\n\t\tVersion: 232\n\t\tProperties70:  {{\n"
        "\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\",{:.17g},{:.17g},{:.17g}\n\t\t}}\n\t}}\n",
        model_id(j), joint.name, joint.offset.x(), joint.offset.y(), joint.offset.z());
    connections += fmt::format("\tC: \"OO\",{},{}\n", model_id(j), joint.parent < 0 ? 0 : model_id(joint.parent));
    bool has_children = false;
    for (const auto& other : sk.joints) has_children = has_children || other.parent == j;
    if (joint.end_offset && !has_children) {  // an End Site: a static child "<joint>_end"
      const long long end = next_id++;
      objects += fmt::format(
          "\tModel: {}, \"Model::{}_end\", \"LimbNode\" {{\n\t\tVersion: 232\n\t\tProperties70:  {{\n"
          "\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\",{:.17g},{:.17g},{:.17g}\n\t\t}}\n\t}}\n",
          end, joint.name, joint.end_offset->x(), joint.end_offset->y(), joint.end_offset->z());
      connections += fmt::format("\tC: \"OO\",{},{}\n", end, model_id(j));
    }
    std::vector<double> tx, ty, tz, rx, ry, rz;
    for (int f = 0; f < m.num_frames; ++f) {
      const Eigen::Vector3d t = m.translation(f, j);
      tx.push_back(t.x()), ty.push_back(t.y()), tz.push_back(t.z());
      const Eigen::Vector3d zyx = m.rotation(f, j).normalized().toRotationMatrix().eulerAngles(2, 1, 0) * (180.0 / M_PI);
      rz.push_back(zyx[0]), ry.push_back(zyx[1]), rx.push_back(zyx[2]);
    }
    for (const auto& [prop, name, x, y, z] :
         {std::tuple{"Lcl Translation", "T", &tx, &ty, &tz}, std::tuple{"Lcl Rotation", "R", &rx, &ry, &rz}}) {
      const long long node = next_id++;
      objects += fmt::format("\tAnimationCurveNode: {}, \"AnimCurveNode::{}\", \"\" {{\n\t\tProperties70:  {{\n"
                             "\t\t\tP: \"d|X\", \"Number\", \"\", \"A\",0\n\t\t\tP: \"d|Y\", \"Number\", \"\", \"A\",0\n"
                             "\t\t\tP: \"d|Z\", \"Number\", \"\", \"A\",0\n\t\t}}\n\t}}\n",
                             node, name);
      connections += fmt::format("\tC: \"OO\",{},{}\n\tC: \"OP\",{},{}, \"{}\"\n", node, layer, node, model_id(j), prop);
      curve(*x, node, "X");
      curve(*y, node, "Y");
      curve(*z, node, "Z");
    }
  }
  const long long stop = static_cast<long long>(std::llround((m.num_frames - 1) * kTicksPerSecond / m.frame_rate));
  objects += fmt::format("\tAnimationStack: {}, \"AnimStack::take\", \"\" {{\n\t\tProperties70:  {{\n"
                         "\t\t\tP: \"LocalStop\", \"KTime\", \"Time\", \"\",{}\n\t\t\tP: \"ReferenceStop\", \"KTime\", "
                         "\"Time\", \"\",{}\n\t\t}}\n\t}}\n\tAnimationLayer: {}, \"AnimLayer::BaseLayer\", \"\" {{\n\t}}\n",
                         stack, stop, stop, layer);
  connections += fmt::format("\tC: \"OO\",{},{}\n", layer, stack);
  return fmt::format(
      "; FBX 7.4.0 project file\nFBXHeaderExtension:  {{\n\tFBXHeaderVersion: 1003\n\tFBXVersion: 7400\n}}\n"
      "GlobalSettings:  {{\n\tVersion: 1000\n\tProperties70:  {{\n"
      "\t\tP: \"UpAxis\", \"int\", \"Integer\", \"\",1\n\t\tP: \"UpAxisSign\", \"int\", \"Integer\", \"\",1\n"
      "\t\tP: \"FrontAxis\", \"int\", \"Integer\", \"\",2\n\t\tP: \"FrontAxisSign\", \"int\", \"Integer\", \"\",1\n"
      "\t\tP: \"CoordAxis\", \"int\", \"Integer\", \"\",0\n\t\tP: \"CoordAxisSign\", \"int\", \"Integer\", \"\",1\n"
      "\t\tP: \"UnitScaleFactor\", \"double\", \"Number\", \"\",{:.17g}\n\t}}\n}}\n"
      "Objects:  {{\n{}}}\nConnections:  {{\n{}}}\n",
      sk.meters_per_unit * 100.0, objects, connections);
}

// One .npy file: version 1.0 header, the dict padded to a 64-byte boundary.
inline std::string Npy(const std::string& descr, const std::vector<size_t>& shape, const std::string& data,
                       bool fortran = false) {
  // Python's tuple spelling: (), (4,), (2, 3).
  std::string dims = "(";
  for (size_t i = 0; i < shape.size(); ++i) dims += (i ? ", " : "") + std::to_string(shape[i]);
  dims += shape.size() == 1 ? ",)" : ")";
  std::string header = "{'descr': '" + descr + "', 'fortran_order': " + (fortran ? "True" : "False") +
                       ", 'shape': " + dims + ", }";
  while ((10 + header.size() + 1) % 64) header += ' ';
  header += '\n';
  std::string out = "\x93NUMPY";
  out += '\x01';
  out += '\x00';
  const uint16_t len = static_cast<uint16_t>(header.size());
  out.append(reinterpret_cast<const char*>(&len), 2);
  return out + header + data;
}
inline std::string NpyDoubles(const std::vector<size_t>& shape, const std::vector<double>& v) {
  return Npy("<f8", shape, std::string(reinterpret_cast<const char*>(v.data()), v.size() * 8));
}
// NumPy's '<U' string scalar, as AMASS stores `gender`.
inline std::string NpyString(const std::string& s) {
  std::string data;
  for (char c : s) data += std::string(1, c) + std::string(3, '\0');
  return Npy("<U" + std::to_string(s.size()), {}, data);
}

// An .npz (zip) of the named .npy files, written with libzip: deflated, as
// numpy.savez_compressed writes them, or stored, as numpy.savez (and AMASS) does.
inline std::string WriteNpz(const TempDir& dir, const std::string& name,
                            const std::vector<std::pair<std::string, std::string>>& arrays, bool compressed = true) {
  const std::string path = dir.File(name);
  int err = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
  EXPECT_NE(z, nullptr) << "zip_open " << err;
  if (!z) return path;
  std::vector<std::string> keep;  // libzip reads the buffers at zip_close
  keep.reserve(arrays.size());
  for (const auto& [member, bytes] : arrays) {
    keep.push_back(bytes);
    zip_source_t* src = zip_source_buffer(z, keep.back().data(), keep.back().size(), 0);
    const zip_int64_t index = zip_file_add(z, (member + ".npy").c_str(), src, ZIP_FL_OVERWRITE);
    EXPECT_GE(index, 0);
    if (!compressed && index >= 0) {
      EXPECT_EQ(zip_set_file_compression(z, static_cast<zip_uint64_t>(index), ZIP_CM_STORE, 0), 0);
    }
  }
  EXPECT_EQ(zip_close(z), 0);
  return path;
}

// An AMASS-style clip: `poses` frames x (3 joints) axis-angle, `trans`, the rate, gender, betas.
inline std::string WriteAmassNpz(const TempDir& dir, const std::string& name, const std::vector<double>& poses,
                                 int joints, const std::vector<double>& trans, double rate,
                                 const std::string& rate_name = "mocap_framerate", bool compressed = true) {
  const size_t frames = trans.size() / 3;
  return WriteNpz(dir, name,
                  {{"poses", NpyDoubles({frames, size_t(3 * joints)}, poses)},
                   {"trans", NpyDoubles({frames, 3}, trans)},
                   {rate_name, NpyDoubles({}, {rate})},
                   {"gender", NpyString("female")},
                   {"betas", NpyDoubles({16}, std::vector<double>(16, 0.1))}},
                  compressed);
}

}  // namespace natmo::testing
