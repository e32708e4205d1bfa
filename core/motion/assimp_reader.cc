// FBX and Collada through Debian's assimp (5.2): the animated skeleton only. Its joints are
// the nodes an animation moves and a mesh's bones bind, under their common ancestor, with
// their mesh-less descendants; meshes and materials are ignored. FBX units come from the
// file's UnitScaleFactor (centimetres per unit); assimp has already turned Collada's
// <unit meter> into the root's scale. FBX pivots are baked into the nodes (no
// $AssimpFbx$ helper nodes). The animation is sampled at ReadOptions::sample_rate, else at
// its keys' own rate, else 30 Hz.
#include <assimp/IOStream.hpp>
#include <assimp/IOSystem.hpp>
#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include "core/motion/readers.h"
#include "core/motion/scene_motion.h"

namespace natmo {
namespace {

// The bytes in memory only: a file's references to other files (textures, external Collada
// documents) are not followed, so a request's bytes never make the daemon open a file.
class NoFileSystem final : public Assimp::IOSystem {
 public:
  bool Exists(const char*) const override { return false; }
  char getOsSeparator() const override { return '/'; }
  Assimp::IOStream* Open(const char*, const char*) override { return nullptr; }
  void Close(Assimp::IOStream* stream) override { delete stream; }
};

SceneTransform FromMatrix(const aiMatrix4x4& m) {
  aiVector3D s, t;
  aiQuaternion q;
  m.Decompose(s, q, t);
  SceneTransform out;
  out.translation = Eigen::Vector3d(t.x, t.y, t.z);
  out.rotation = Eigen::Quaterniond(q.w, q.x, q.y, q.z);
  out.scale = Eigen::Vector3d(s.x, s.y, s.z);
  return out;
}

// assimp 5.2's Collada parser loops, allocating until it runs out of memory, on a number
// list holding something that is not a number (one flipped byte in a <p> list took 160 s
// and ended in bad_alloc). Those lists are checked before assimp sees the file: the integer
// lists hold digits, signs and white space, the float arrays also decimal points, exponents
// and the NaN / INF spellings.
Status CheckColladaNumberLists(std::string_view xml, const std::string& source) {
  struct List {
    std::string_view tag;
    bool floats;
  };
  static constexpr List kLists[] = {{"p", false},         {"vcount", false}, {"v", false},
                                    {"int_array", false}, {"h", false},      {"float_array", true}};
  for (const List& list : kLists) {
    const std::string open = "<" + std::string(list.tag), close = "</" + std::string(list.tag) + ">";
    for (size_t at = xml.find(open); at != std::string_view::npos; at = xml.find(open, at + 1)) {
      const size_t after = at + open.size();
      if (after >= xml.size() || (xml[after] != '>' && xml[after] != ' ' && xml[after] != '\t' && xml[after] != '\n' &&
                                  xml[after] != '\r'))
        continue;  // another tag with this prefix (<param>, <vertices>)
      const size_t body = xml.find('>', after);
      if (body == std::string_view::npos) break;
      if (xml[body - 1] == '/') continue;  // <p/>
      const size_t end = xml.find(close, body);
      if (end == std::string_view::npos)
        return InvalidArgument(fmt::format("{}: <{}> at byte {} is never closed: the file is truncated or damaged", source,
                                           list.tag, at));
      for (size_t i = body + 1; i < end; ++i) {
        const char c = xml[i];
        const bool ok = (c >= '0' && c <= '9') || c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '-' ||
                        c == '+' ||
                        (list.floats && c != '\0' && (c == '.' || c == 'e' || c == 'E' || std::strchr("nNaAiIfFtTyY#QD", c)));
        if (!ok)
          return InvalidArgument(fmt::format("{}: <{}> at byte {} holds '{}' at byte {}, not a number: the file is damaged",
                                             source, list.tag, at, c, i));
      }
      at = end;
    }
  }
  return Status::Ok();
}

template <class Key, class Value, class Lerp>
Value Sample(const Key* keys, unsigned n, double ticks, Value rest, Lerp lerp) {
  if (n == 0) return rest;
  if (ticks <= keys[0].mTime) return keys[0].mValue;
  if (ticks >= keys[n - 1].mTime) return keys[n - 1].mValue;
  unsigned lo = 0, hi = n - 1;
  while (hi - lo > 1) {
    const unsigned mid = (lo + hi) / 2;
    (keys[mid].mTime <= ticks ? lo : hi) = mid;
  }
  const double span = keys[hi].mTime - keys[lo].mTime;
  for (const unsigned k : {lo, hi})
    if (KeyIsSample(ticks, keys[k].mTime, span)) return keys[k].mValue;  // Collada's float key times
  const double s = span > 0 ? (ticks - keys[lo].mTime) / span : 0.0;
  return lerp(keys[lo].mValue, keys[hi].mValue, s);
}

class AssimpReader : public MotionReader {
 public:
  AssimpReader(std::string_view format, std::vector<std::string_view> extensions, const char* hint)
      : format_(format), extensions_(std::move(extensions)), hint_(hint) {}
  std::string_view format() const override { return format_; }
  std::vector<std::string_view> extensions() const override { return extensions_; }

  Result<std::vector<AnimationInfo>> Animations(std::string_view bytes, const ReadOptions&, const std::string& source) const override {
    Assimp::Importer importer;
    NATMO_ASSIGN_OR_RETURN(const aiScene* scene, Import(&importer, bytes, source));
    std::vector<AnimationInfo> out;
    for (unsigned i = 0; i < scene->mNumAnimations; ++i) {
      const aiAnimation* a = scene->mAnimations[i];
      const double tps = a->mTicksPerSecond > 0 ? a->mTicksPerSecond : 25.0;
      AnimationInfo info;
      info.name = a->mName.C_Str();
      const auto [first, last] = KeyRange(a);
      info.duration_seconds = (last - first) / tps;
      info.frame_rate = RateOfKeys(MedianInterval(a) / tps);
      for (unsigned c = 0; c < a->mNumChannels; ++c)
        info.keys = std::max<int>(info.keys, static_cast<int>(std::max(a->mChannels[c]->mNumRotationKeys, a->mChannels[c]->mNumPositionKeys)));
      out.push_back(info);
    }
    return out;
  }

  Result<Motion> Read(std::string_view bytes, const ReadOptions& o, const std::string& source) const override {
    Assimp::Importer importer;
    NATMO_ASSIGN_OR_RETURN(const aiScene* scene, Import(&importer, bytes, source));
    if (scene->mNumAnimations == 0)
      return InvalidArgument(fmt::format("{}: the file has no animation ({} meshes): natmo scores motion", source,
                                         scene->mNumMeshes));
    unsigned which = 0;
    if (!o.animation.empty()) {
      which = scene->mNumAnimations;
      for (unsigned i = 0; i < scene->mNumAnimations; ++i)
        if (o.animation == scene->mAnimations[i]->mName.C_Str() || o.animation == std::to_string(i)) which = i;
      if (which == scene->mNumAnimations) {
        std::string names;
        for (unsigned i = 0; i < scene->mNumAnimations; ++i)
          names += (names.empty() ? "" : ", ") + std::string(scene->mAnimations[i]->mName.C_Str());
        return NotFound(fmt::format("{}: no animation '{}'; the file holds {}", source, o.animation, names));
      }
    }
    const aiAnimation* anim = scene->mAnimations[which];
    const double tps = anim->mTicksPerSecond > 0 ? anim->mTicksPerSecond : 25.0;
    if (!(anim->mDuration >= 0) || !std::isfinite(anim->mDuration) || anim->mDuration / tps > 36000)
      return InvalidArgument(fmt::format("{}: animation '{}' lasts {} ticks: not a usable length", source, anim->mName.C_Str(),
                                         anim->mDuration));
    const double key_interval = MedianInterval(anim);
    const double rate = o.sample_rate > 0 ? o.sample_rate : RateOfKeys(key_interval / tps);
    // At the keys' own rate, sample on the keys themselves: FBX keeps time in 1/46186158000 s
    // ticks, and Blender's 30 fps keys land 30.000031 apart, so frame f at f/30 s drifts off
    // its key (by 0.15 ms at frame 150: a millimetre of a jump) and interpolates.
    const double tick_step =
        key_interval > 0 && std::abs(rate * key_interval / tps - 1.0) < 1e-3 ? key_interval : tps / rate;
    // From the first key to the last: Blender's Collada starts at its frame 1 (33 ms).
    const std::pair<double, double> key_range = KeyRange(anim);
    // The scene graph.
    std::vector<SceneNode> nodes;
    std::map<std::string, int> by_name;
    std::vector<std::pair<const aiNode*, int>> stack = {{scene->mRootNode, -1}};
    while (!stack.empty()) {
      const auto [n, parent] = stack.back();
      stack.pop_back();
      if (nodes.size() > 100000) return InvalidArgument(source + ": more than 100,000 nodes");
      const int index = static_cast<int>(nodes.size());
      SceneNode sn;
      sn.name = n->mName.C_Str();
      sn.parent = parent;
      sn.rest = FromMatrix(n->mTransformation);
      sn.has_mesh = n->mNumMeshes > 0;
      nodes.push_back(sn);
      if (parent >= 0) nodes[parent].children.push_back(index);
      by_name.emplace(sn.name, index);
      for (unsigned c = n->mNumChildren; c > 0; --c) stack.emplace_back(n->mChildren[c - 1], index);
    }
    std::vector<int> joints;
    NATMO_ASSIGN_OR_RETURN(const std::vector<double> times,
                           SampleTimes((key_range.second - key_range.first) / tps, rate, static_cast<int>(anim->mNumChannels), o.max_seconds,
                                       fmt::format("{}: animation '{}'", source, anim->mName.C_Str())));
    // At the keys' own rate, frame f is the first key plus f evenly spaced steps over the
    // keys' whole span: f times a (median) interval accumulated the keys' float rounding,
    // and a 40-s Collada take at 120 Hz drifted a whole frame off its keys by the end.
    const double step = tick_step == key_interval && times.size() > 1
                            ? (key_range.second - key_range.first) / static_cast<double>(times.size() - 1)
                            : tick_step;
    for (unsigned c = 0; c < anim->mNumChannels; ++c) {
      const aiNodeAnim* ch = anim->mChannels[c];
      const auto it = by_name.find(ch->mNodeName.C_Str());
      if (it == by_name.end()) continue;
      SceneNode& node = nodes[it->second];
      joints.push_back(it->second);
      node.frames.resize(times.size(), node.rest);
      for (size_t f = 0; f < times.size(); ++f) {
        const double ticks = std::min(key_range.first + static_cast<double>(f) * step, key_range.second);
        const aiVector3D t = Sample(ch->mPositionKeys, ch->mNumPositionKeys, ticks,
                                    aiVector3D(static_cast<float>(node.rest.translation.x()), static_cast<float>(node.rest.translation.y()),
                                               static_cast<float>(node.rest.translation.z())),
                                    [](const aiVector3D& a, const aiVector3D& b, double u) { return a + (b - a) * static_cast<float>(u); });
        const aiQuaternion r = Sample(ch->mRotationKeys, ch->mNumRotationKeys, ticks,
                                      aiQuaternion(static_cast<float>(node.rest.rotation.w()), static_cast<float>(node.rest.rotation.x()),
                                                   static_cast<float>(node.rest.rotation.y()), static_cast<float>(node.rest.rotation.z())),
                                      [](const aiQuaternion& a, const aiQuaternion& b, double s) {
                                        aiQuaternion out;
                                        aiQuaternion::Interpolate(out, a, b, static_cast<float>(s));
                                        return out;
                                      });
        const aiVector3D s = Sample(ch->mScalingKeys, ch->mNumScalingKeys, ticks,
                                    aiVector3D(static_cast<float>(node.rest.scale.x()), static_cast<float>(node.rest.scale.y()),
                                               static_cast<float>(node.rest.scale.z())),
                                    [](const aiVector3D& a, const aiVector3D& b, double u) { return a + (b - a) * static_cast<float>(u); });
        node.frames[f].translation = Eigen::Vector3d(t.x, t.y, t.z);
        node.frames[f].rotation = Eigen::Quaterniond(r.w, r.x, r.y, r.z);
        node.frames[f].scale = Eigen::Vector3d(s.x, s.y, s.z);
      }
    }
    for (unsigned i = 0; i < scene->mNumMeshes; ++i)
      for (unsigned b = 0; b < scene->mMeshes[i]->mNumBones; ++b) {
        const auto it = by_name.find(scene->mMeshes[i]->mBones[b]->mName.C_Str());
        if (it != by_name.end()) joints.push_back(it->second);
      }
    NATMO_ASSIGN_OR_RETURN(SceneSkeleton skeleton, SelectSkeleton(nodes, joints, source));
    skeleton.frame_rate = rate;
    skeleton.num_frames = static_cast<int>(times.size());
    skeleton.meters_per_unit = UnitMeters(scene);
    return MotionFromScene(skeleton, source);
  }

 private:
  Result<const aiScene*> Import(Assimp::Importer* importer, std::string_view bytes, const std::string& source) const {
    importer->SetPropertyBool(AI_CONFIG_IMPORT_FBX_PRESERVE_PIVOTS, false);
    importer->SetPropertyBool(AI_CONFIG_IMPORT_FBX_READ_MATERIALS, false);
    importer->SetPropertyBool(AI_CONFIG_IMPORT_FBX_READ_TEXTURES, false);
    importer->SetPropertyBool(AI_CONFIG_IMPORT_FBX_READ_CAMERAS, false);
    importer->SetPropertyBool(AI_CONFIG_IMPORT_FBX_READ_LIGHTS, false);
    importer->SetPropertyBool(AI_CONFIG_IMPORT_NO_SKELETON_MESHES, true);
    if (bytes.empty()) return InvalidArgument(source + ": empty file");
    if (format_ == "dae") NATMO_RETURN_IF_ERROR(CheckColladaNumberLists(bytes, source));
    importer->SetIOHandler(new NoFileSystem);  // the importer owns it
    const aiScene* scene = importer->ReadFileFromMemory(bytes.data(), bytes.size(), 0, hint_);
    if (!scene || !scene->mRootNode) {
      std::string why = importer->GetErrorString();
      if (why.empty()) why = "assimp could not read it";
      return InvalidArgument(fmt::format("{}: not a readable {} file: {}", source, format_, why));
    }
    return scene;
  }

  // The first and last key times of any channel, in ticks; [0, duration] without keys.
  static std::pair<double, double> KeyRange(const aiAnimation* a) {
    double first = 1e300, last = -1e300;
    for (unsigned c = 0; c < a->mNumChannels; ++c) {
      const aiNodeAnim* ch = a->mChannels[c];
      if (ch->mNumPositionKeys > 0) {
        first = std::min(first, ch->mPositionKeys[0].mTime);
        last = std::max(last, ch->mPositionKeys[ch->mNumPositionKeys - 1].mTime);
      }
      if (ch->mNumRotationKeys > 0) {
        first = std::min(first, ch->mRotationKeys[0].mTime);
        last = std::max(last, ch->mRotationKeys[ch->mNumRotationKeys - 1].mTime);
      }
      if (ch->mNumScalingKeys > 0) {
        first = std::min(first, ch->mScalingKeys[0].mTime);
        last = std::max(last, ch->mScalingKeys[ch->mNumScalingKeys - 1].mTime);
      }
    }
    if (!(first <= last) || !std::isfinite(first) || !std::isfinite(last)) return {0.0, std::max(0.0, a->mDuration)};
    return {first, last};
  }

  // The median spacing of the animation's rotation keys, in ticks.
  static double MedianInterval(const aiAnimation* a) {
    std::vector<double> intervals;
    for (unsigned c = 0; c < a->mNumChannels && intervals.size() < 100000; ++c)
      for (unsigned k = 1; k < a->mChannels[c]->mNumRotationKeys; ++k) {
        const double d = a->mChannels[c]->mRotationKeys[k].mTime - a->mChannels[c]->mRotationKeys[k - 1].mTime;
        if (d > 0) intervals.push_back(d);
      }
    if (intervals.empty()) return 0;
    std::nth_element(intervals.begin(), intervals.begin() + intervals.size() / 2, intervals.end());
    return intervals[intervals.size() / 2];
  }

  double UnitMeters(const aiScene* scene) const {
    if (format_ == "fbx" && scene->mMetaData) {
      double d = 0;
      float f = 0;
      if (scene->mMetaData->Get("UnitScaleFactor", d) && d > 0 && std::isfinite(d)) return d * 0.01;
      if (scene->mMetaData->Get("UnitScaleFactor", f) && f > 0 && std::isfinite(f)) return f * 0.01;
      return 0.01;  // FBX's default unit is the centimetre
    }
    return 1.0;  // assimp scales Collada's <unit> into meters
  }

  std::string_view format_;
  std::vector<std::string_view> extensions_;
  const char* hint_;
};

}  // namespace

const MotionReader& FbxReader() {
  static const AssimpReader reader("fbx", {".fbx"}, "fbx");
  return reader;
}

const MotionReader& ColladaReader() {
  static const AssimpReader reader("dae", {".dae"}, "dae");
  return reader;
}

}  // namespace natmo
