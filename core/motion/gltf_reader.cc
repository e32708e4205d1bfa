// glTF 2.0 (.gltf, .glb) through tinygltf (Debian's 2.7 header, what ozz-animation uses;
// core/motion/tinygltf_impl.cc compiles it): the
// animated skeleton only. Its joints are the nodes an animation moves and a skin binds,
// under their common ancestor, with the joints' mesh-less descendants (end effectors);
// meshes, materials and images are ignored (images are never even decoded). glTF's unit is
// the meter. The animation is sampled at ReadOptions::sample_rate, else at its keys' own
// rate (snapped to a whole number), else 30 Hz (a file of two keys per channel has no frame
// rate of its own). External buffers are read only for files on disk, from their own
// directory (ReadOptions::base_directory); a request's must be embedded (a .glb, or data: URIs).
#include <fmt/format.h>

#include "core/motion/tinygltf_config.h"
// clang-format off
#include <tiny_gltf.h>
// clang-format on

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>

#include "core/motion/readers.h"
#include "core/motion/scene_motion.h"

namespace natmo {
namespace {

namespace fs = std::filesystem;

bool NoImages(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;  // images are not motion
}

// File access for external buffers: only under the directory of a file read from disk.
struct FileAccess {
  std::string dir;
};
bool Exists(const std::string& path, void* user) {
  const auto* a = static_cast<FileAccess*>(user);
  // Without a directory, "yes": ReadWhole then says why the buffer cannot be read.
  std::error_code ec;  // a name the filesystem refuses (too long, a NUL) is "no", never a throw
  return a->dir.empty() || fs::exists(fs::path(a->dir) / path, ec);
}
std::string Expand(const std::string& path, void*) { return path; }
bool ReadWhole(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
  const auto* a = static_cast<FileAccess*>(user);
  // The error_code overloads: a URI the filesystem refuses (a name too long, a loop) must
  // come back as a clear error, never as an exception through tinygltf.
  const std::string unavailable =
      "external buffer '" + path + "' is not available (send a .glb, or the .gltf with its files beside it)";
  if (a->dir.empty()) {
    *err = unavailable;
    return false;
  }
  std::error_code ec;
  const fs::path p = fs::weakly_canonical(fs::path(a->dir) / path, ec);
  if (ec) {
    *err = "external buffer '" + path + "' is not a usable path: " + ec.message();
    return false;
  }
  const fs::path base = fs::weakly_canonical(fs::path(a->dir), ec);
  if (ec || std::mismatch(base.begin(), base.end(), p.begin()).first != base.end()) {
    *err = unavailable;
    return false;
  }
  const auto size = fs::file_size(p, ec);
  if (ec || size > (size_t{1} << 30)) {
    *err = "cannot read external buffer '" + path + "'";
    return false;
  }
  FILE* f = std::fopen(p.c_str(), "rb");
  if (!f) {
    *err = "cannot open external buffer '" + path + "'";
    return false;
  }
  out->resize(size);
  const size_t got = std::fread(out->data(), 1, size, f);
  std::fclose(f);
  return got == size;
}
bool NoWrite(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  *err = "natmo writes no files";
  return false;
}

Result<tinygltf::Model> Load(std::string_view bytes, const std::string& base_directory, const std::string& source) {
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(NoImages, nullptr);
  FileAccess access{base_directory};
  tinygltf::FsCallbacks fsc{Exists, Expand, ReadWhole, NoWrite, &access};
  loader.SetFsCallbacks(fsc);
  tinygltf::Model model;
  std::string err, warn;
  if (bytes.size() > 0xffffffffu) return ResourceExhausted(source + ": glTF file over 4 GiB");
  const bool binary = bytes.size() >= 4 && bytes.substr(0, 4) == "glTF";
  const bool ok = binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                                       static_cast<unsigned int>(bytes.size()), access.dir)
                         : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(),
                                                      static_cast<unsigned int>(bytes.size()), access.dir);
  if (!ok) {
    std::string why = err.empty() ? warn : err;
    while (!why.empty() && (why.back() == '\n' || why.back() == ' ')) why.pop_back();
    return InvalidArgument(source + ": not a readable glTF 2.0 file: " + (why.empty() ? "parse failed" : why));
  }
  return model;
}

// An accessor's values as floats (count x components), bounds-checked: float, and the
// normalized integer types glTF allows for animation outputs.
Result<std::vector<float>> ReadAccessor(const tinygltf::Model& m, int index, int components, const std::string& what) {
  if (index < 0 || index >= static_cast<int>(m.accessors.size())) return InvalidArgument(what + ": no accessor " + std::to_string(index));
  const auto& a = m.accessors[index];
  const int have = tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type));
  if (have != components)
    return InvalidArgument(fmt::format("{}: accessor {} has {} components, {} expected", what, index, have, components));
  if (a.bufferView < 0 || a.bufferView >= static_cast<int>(m.bufferViews.size()))
    return InvalidArgument(fmt::format("{}: accessor {} has no buffer view", what, index));
  const auto& v = m.bufferViews[a.bufferView];
  if (v.buffer < 0 || v.buffer >= static_cast<int>(m.buffers.size())) return InvalidArgument(what + ": buffer view without buffer");
  const auto& buf = m.buffers[v.buffer].data;
  const int csize = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
  if (csize <= 0) return InvalidArgument(fmt::format("{}: accessor {} has an unknown component type", what, index));
  const size_t elem = static_cast<size_t>(csize) * components;
  const size_t stride = v.byteStride > 0 ? v.byteStride : elem;
  const size_t start = v.byteOffset + a.byteOffset;
  if (a.count == 0) return std::vector<float>{};
  const size_t end = start + stride * (a.count - 1) + elem;
  if (a.count > (size_t{1} << 28) || end > buf.size() || end > v.byteOffset + v.byteLength || stride < elem)
    return InvalidArgument(fmt::format("{}: accessor {} runs past its buffer", what, index));
  std::vector<float> out(a.count * components);
  for (size_t i = 0; i < a.count; ++i)
    for (int c = 0; c < components; ++c) {
      const unsigned char* p = buf.data() + start + i * stride + static_cast<size_t>(c) * csize;
      float x = 0;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: std::memcpy(&x, p, 4); break;
        case TINYGLTF_COMPONENT_TYPE_BYTE: x = std::max(static_cast<int8_t>(*p) / 127.0f, -1.0f); break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: x = *p / 255.0f; break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          int16_t s;
          std::memcpy(&s, p, 2);
          x = std::max(s / 32767.0f, -1.0f);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t s;
          std::memcpy(&s, p, 2);
          x = s / 65535.0f;
          break;
        }
        default: return InvalidArgument(fmt::format("{}: accessor {}: component type {} is not allowed here", what, index, a.componentType));
      }
      out[i * components + c] = x;
    }
  return out;
}

SceneTransform NodeRest(const tinygltf::Node& n) {
  SceneTransform t;
  if (n.matrix.size() == 16) {
    Eigen::Matrix4d m;
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[c * 4 + r];  // column-major
    Eigen::Affine3d a(m);
    Eigen::Matrix3d rot, sc;
    a.computeRotationScaling(&rot, &sc);
    t.translation = a.translation();
    t.rotation = Eigen::Quaterniond(rot).normalized();
    t.scale = sc.diagonal();
    return t;
  }
  if (n.translation.size() == 3) t.translation = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  if (n.rotation.size() == 4) t.rotation = Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]);
  if (n.scale.size() == 3) t.scale = Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]);
  return t;
}

// One sampler of one channel, ready to evaluate.
struct Track {
  std::vector<float> times;
  std::vector<float> values;  // keys x (3 or 4), x3 for CUBICSPLINE (in, value, out)
  int width = 3;
  enum { kLinear, kStep, kCubic } interpolation = kLinear;
};

Eigen::Vector4d Key(const Track& t, size_t k, int part) {  // part: 0 in, 1 value, 2 out (cubic)
  const size_t stride = t.interpolation == Track::kCubic ? 3 : 1;
  const size_t at = (k * stride + (t.interpolation == Track::kCubic ? part : 0)) * t.width;
  Eigen::Vector4d v = Eigen::Vector4d::Zero();
  for (int c = 0; c < t.width; ++c) v[c] = t.values[at + c];
  return v;
}

Eigen::Vector4d Evaluate(const Track& t, double time, bool rotation) {
  const size_t n = t.times.size();
  if (n == 1 || time <= t.times[0]) return Key(t, 0, 1);
  if (time >= t.times[n - 1]) return Key(t, n - 1, 1);
  // Keys are floats, `time` a double: rounded to float it can reach the last key, so k is
  // kept below it.
  const size_t after = static_cast<size_t>(
      std::upper_bound(t.times.begin(), t.times.end(), static_cast<float>(time)) - t.times.begin());
  const size_t k = std::min(std::max<size_t>(after, 1), n - 1) - 1;
  const double h = static_cast<double>(t.times[k + 1]) - t.times[k];
  for (const size_t key : {k, k + 1})
    if (KeyIsSample(time, t.times[key], h)) return Key(t, key, 1);
  const double s = h > 0 ? (time - t.times[k]) / h : 0.0;
  if (t.interpolation == Track::kStep) return Key(t, k, 1);
  if (t.interpolation == Track::kCubic) {
    const double s2 = s * s, s3 = s2 * s;
    return (2 * s3 - 3 * s2 + 1) * Key(t, k, 1) + (s3 - 2 * s2 + s) * h * Key(t, k, 2) + (-2 * s3 + 3 * s2) * Key(t, k + 1, 1) +
           (s3 - s2) * h * Key(t, k + 1, 0);
  }
  const Eigen::Vector4d a = Key(t, k, 1), b = Key(t, k + 1, 1);
  if (!rotation) return (1 - s) * a + s * b;
  const Eigen::Quaterniond qa(a[3], a[0], a[1], a[2]), qb(b[3], b[0], b[1], b[2]);
  const Eigen::Quaterniond q = qa.normalized().slerp(s, qb.normalized());
  return Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
}

struct Channels {
  std::map<int, Track> translation, rotation, scale;  // by node
  double start = 0, end = 0;
  int most_keys = 0;
  double median_interval = 0;
};

Result<Channels> ReadChannels(const tinygltf::Model& m, const tinygltf::Animation& anim, const std::string& what) {
  Channels out;
  out.start = 1e300;
  out.end = -1e300;
  std::vector<double> intervals;
  for (const auto& ch : anim.channels) {
    if (ch.target_node < 0) continue;  // no node: an extension's target, not the skeleton
    if (ch.target_node >= static_cast<int>(m.nodes.size()))
      return InvalidArgument(fmt::format("{}: a channel targets node {}; the file has {} nodes", what, ch.target_node,
                                         m.nodes.size()));
    const int width = ch.target_path == "rotation" ? 4 : 3;
    auto* map = ch.target_path == "translation" ? &out.translation
                : ch.target_path == "rotation"  ? &out.rotation
                : ch.target_path == "scale"     ? &out.scale
                                                : nullptr;
    if (!map) continue;  // morph weights: not the skeleton
    if (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size()))
      return InvalidArgument(what + ": a channel names no sampler");
    const auto& sampler = anim.samplers[ch.sampler];
    Track t;
    t.width = width;
    if (sampler.interpolation == "STEP") t.interpolation = Track::kStep;
    if (sampler.interpolation == "CUBICSPLINE") t.interpolation = Track::kCubic;
    NATMO_ASSIGN_OR_RETURN(t.times, ReadAccessor(m, sampler.input, 1, what + " sampler input"));
    NATMO_ASSIGN_OR_RETURN(t.values, ReadAccessor(m, sampler.output, width, what + " sampler output"));
    const size_t per_key = (t.interpolation == Track::kCubic ? 3 : 1) * static_cast<size_t>(width);
    if (t.times.empty() || t.values.size() != t.times.size() * per_key)
      return InvalidArgument(fmt::format("{}: node {} {}: {} key times and {} values", what, ch.target_node, ch.target_path,
                                         t.times.size(), t.values.size() / width));
    for (size_t k = 0; k < t.times.size(); ++k) {
      if (!std::isfinite(t.times[k]) || (k > 0 && t.times[k] < t.times[k - 1]))
        return InvalidArgument(fmt::format("{}: node {} {}: key times are not increasing", what, ch.target_node, ch.target_path));
      if (k > 0 && t.times[k] > t.times[k - 1]) intervals.push_back(t.times[k] - t.times[k - 1]);
    }
    for (float v : t.values)
      if (!std::isfinite(v)) return InvalidArgument(fmt::format("{}: node {} {}: a key is not finite", what, ch.target_node, ch.target_path));
    out.start = std::min(out.start, static_cast<double>(t.times.front()));
    out.end = std::max(out.end, static_cast<double>(t.times.back()));
    out.most_keys = std::max(out.most_keys, static_cast<int>(t.times.size()));
    (*map)[ch.target_node] = std::move(t);
  }
  if (out.most_keys == 0) return InvalidArgument(what + ": it moves no node (no translation, rotation or scale channel)");
  if (!intervals.empty()) {
    std::nth_element(intervals.begin(), intervals.begin() + intervals.size() / 2, intervals.end());
    out.median_interval = intervals[intervals.size() / 2];
  }
  return out;
}

std::string AnimationName(const tinygltf::Model& m, size_t i) {
  return m.animations[i].name.empty() ? "animation " + std::to_string(i) : m.animations[i].name;
}

Result<size_t> ChooseAnimation(const tinygltf::Model& m, const std::string& want, const std::string& source) {
  if (m.animations.empty())
    return InvalidArgument(fmt::format("{}: the file has no animation ({} nodes, {} meshes): natmo scores motion", source,
                                       m.nodes.size(), m.meshes.size()));
  if (want.empty()) return size_t{0};
  for (size_t i = 0; i < m.animations.size(); ++i)
    if (m.animations[i].name == want || std::to_string(i) == want) return i;
  std::string names;
  for (size_t i = 0; i < m.animations.size(); ++i) names += (names.empty() ? "" : ", ") + AnimationName(m, i);
  return NotFound(fmt::format("{}: no animation '{}'; the file holds {}", source, want, names));
}

class Gltf final : public MotionReader {
 public:
  std::string_view format() const override { return "gltf"; }
  std::vector<std::string_view> extensions() const override { return {".gltf", ".glb"}; }

  Result<std::vector<AnimationInfo>> Animations(std::string_view bytes, const ReadOptions& options, const std::string& source) const override {
    NATMO_ASSIGN_OR_RETURN(tinygltf::Model m, Load(bytes, options.base_directory, source));
    std::vector<AnimationInfo> out;
    for (size_t i = 0; i < m.animations.size(); ++i) {
      NATMO_ASSIGN_OR_RETURN(Channels c, ReadChannels(m, m.animations[i], source + ": " + AnimationName(m, i)));
      out.push_back({m.animations[i].name, c.end - c.start, c.most_keys, RateOfKeys(c.median_interval)});
    }
    return out;
  }

  Result<Motion> Read(std::string_view bytes, const ReadOptions& o, const std::string& source) const override {
    NATMO_ASSIGN_OR_RETURN(tinygltf::Model m, Load(bytes, o.base_directory, source));
    NATMO_ASSIGN_OR_RETURN(const size_t which, ChooseAnimation(m, o.animation, source));
    const std::string what = source + ": " + AnimationName(m, which);
    NATMO_ASSIGN_OR_RETURN(Channels ch, ReadChannels(m, m.animations[which], what));
    const double rate = o.sample_rate > 0 ? o.sample_rate : RateOfKeys(ch.median_interval);
    std::set<int> animated;
    for (const auto* tracks : {&ch.translation, &ch.rotation, &ch.scale})
      for (const auto& [node, track] : *tracks) animated.insert(node);
    NATMO_ASSIGN_OR_RETURN(const std::vector<double> times,
                           SampleTimes(ch.end - ch.start, rate, static_cast<int>(animated.size()), o.max_seconds, what));
    // The scene graph, the animated nodes sampled; the joints: animated and skinned nodes.
    const int nn = static_cast<int>(m.nodes.size());
    std::vector<SceneNode> nodes(nn);
    for (int i = 0; i < nn; ++i) {
      nodes[i].name = m.nodes[i].name;
      nodes[i].rest = NodeRest(m.nodes[i]);
      nodes[i].has_mesh = m.nodes[i].mesh >= 0;
      nodes[i].children = m.nodes[i].children;
      for (int c : m.nodes[i].children)
        if (c >= 0 && c < nn) {
          if (nodes[c].parent >= 0) return InvalidArgument(fmt::format("{}: node {} has two parents", source, c));
          nodes[c].parent = i;
        }
    }
    std::vector<int> joints;
    for (const auto* map : {&ch.translation, &ch.rotation, &ch.scale})
      for (const auto& [node, track] : *map) {
        joints.push_back(node);
        if (!nodes[node].frames.empty()) continue;
        const auto tr = ch.translation.find(node), ro = ch.rotation.find(node), sc = ch.scale.find(node);
        auto& frames = nodes[node].frames;
        frames.resize(times.size(), nodes[node].rest);
        for (size_t f = 0; f < times.size(); ++f) {
          const double at = ch.start + times[f];
          if (tr != ch.translation.end()) frames[f].translation = Evaluate(tr->second, at, false).head<3>();
          if (ro != ch.rotation.end()) {
            const Eigen::Vector4d q = Evaluate(ro->second, at, true);
            frames[f].rotation = Eigen::Quaterniond(q[3], q[0], q[1], q[2]);
          }
          if (sc != ch.scale.end()) frames[f].scale = Evaluate(sc->second, at, false).head<3>();
        }
      }
    for (const auto& skin : m.skins) joints.insert(joints.end(), skin.joints.begin(), skin.joints.end());
    NATMO_ASSIGN_OR_RETURN(SceneSkeleton scene, SelectSkeleton(nodes, joints, source));
    scene.frame_rate = rate;
    scene.num_frames = static_cast<int>(times.size());
    if (ch.most_keys <= 2 && ch.end > ch.start)
      scene.warnings.push_back(fmt::format("the animation has at most {} keys per channel: sampled at {:g} Hz", ch.most_keys, rate));
    return MotionFromScene(scene, source);
  }
};

}  // namespace

const MotionReader& GltfReader() {
  static const Gltf reader;
  return reader;
}

}  // namespace natmo
