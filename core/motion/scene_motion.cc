#include "core/motion/scene_motion.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

namespace natmo {

namespace {

double UniformScale(const Eigen::Vector3d& s, bool* non_uniform) {
  const double mean = (s.x() + s.y() + s.z()) / 3.0;
  if ((s.array() - mean).abs().maxCoeff() > 1e-4 * std::abs(mean)) *non_uniform = true;
  return mean;
}

bool Finite(const SceneTransform& t) {
  return t.translation.allFinite() && t.rotation.coeffs().allFinite() && t.scale.allFinite() &&
         t.rotation.coeffs().norm() > 1e-12;
}

}  // namespace

Result<std::vector<double>> SampleTimes(double duration, double rate, int animated_nodes, double max_seconds,
                                        const std::string& what) {
  if (!std::isfinite(rate) || rate <= 0 || rate > 1000)
    return InvalidArgument(fmt::format("{}: sample rate {} Hz is not usable (0 to 1,000 Hz)", what, rate));
  if (!std::isfinite(duration)) return InvalidArgument(what + ": the animation's duration is not finite");
  duration = std::max(0.0, duration);
  if (max_seconds > 0 && duration > max_seconds)
    return ResourceExhausted(fmt::format("{}: the animation lasts {:.1f} s, over the limit of {:.1f} s", what, duration,
                                         max_seconds));
  // A thousandth of a frame of slack: FBX time bases are floats (30.000031 ticks a second).
  const double frames = std::floor(duration * rate + 1e-3) + 1;
  if (frames > static_cast<double>(kMaxSampledFrames) ||
      frames * std::max(1, animated_nodes) > static_cast<double>(kMaxSampledTransforms))
    return ResourceExhausted(fmt::format("{}: {:.1f} s at {:g} Hz for {} animated nodes is {:.0f} frames, more than "
                                         "natmo samples (give a lower sample rate)",
                                         what, duration, rate, animated_nodes, frames));
  std::vector<double> t(static_cast<size_t>(frames));
  for (size_t k = 0; k < t.size(); ++k) t[k] = static_cast<double>(k) / rate;
  return t;
}

double RateOfKeys(double interval) {
  if (!(interval > 0)) return 30.0;
  const double rate = 1.0 / interval;
  if (rate < 10.0 || rate > 1000.0) return 30.0;
  const double whole = std::round(rate);
  return std::abs(rate - whole) < 0.01 * rate ? whole : rate;
}

bool KeyIsSample(double sample, double key, double spacing) {
  const auto k = static_cast<float>(std::abs(key));
  const double rounding = static_cast<double>(std::nextafter(k, INFINITY) - k);
  return std::abs(sample - key) <= std::max(rounding, 1e-3 * spacing);
}

Result<SceneSkeleton> SelectSkeleton(const std::vector<SceneNode>& nodes, const std::vector<int>& joint_list,
                                     const std::string& source) {
  const int nn = static_cast<int>(nodes.size());
  for (int i = 0; i < nn; ++i) {
    for (int c : nodes[i].children)
      if (c < 0 || c >= nn || c == i || nodes[c].parent != i)
        return InvalidArgument(fmt::format("{}: node {} has a bad or shared child {}", source, i, c));
    int steps = 0;
    for (int a = nodes[i].parent; a >= 0; a = nodes[a].parent)
      if (++steps > nn || a >= nn) return InvalidArgument(source + ": the node hierarchy has a cycle");
  }
  std::set<int> joints;
  for (int j : joint_list)
    if (j >= 0 && j < nn) joints.insert(j);
  if (joints.empty()) return InvalidArgument(source + ": the file has no skeleton (no node is animated or skinned)");
  const auto path_to_top = [&](int n) {
    std::vector<int> p;
    for (; n >= 0; n = nodes[n].parent) p.push_back(n);
    std::reverse(p.begin(), p.end());
    return p;
  };
  std::map<int, int> per_top;
  for (int j : joints) ++per_top[path_to_top(j).front()];
  const int top = std::max_element(per_top.begin(), per_top.end(), [](auto a, auto b) { return a.second < b.second; })->first;
  std::vector<int> common;
  for (int j : joints) {
    const auto p = path_to_top(j);
    if (p.front() != top) continue;
    if (common.empty()) common = p;
    size_t k = 0;
    while (k < common.size() && k < p.size() && common[k] == p[k]) ++k;
    common.resize(k);
  }
  std::vector<bool> keep(nn, false);
  for (int j : joints) {
    const auto p = path_to_top(j);
    if (p.front() != top) continue;
    for (size_t k = common.size() - 1; k < p.size(); ++k) keep[p[k]] = true;
  }
  std::vector<int> stack(joints.begin(), joints.end());
  while (!stack.empty()) {
    const int n = stack.back();
    stack.pop_back();
    for (int c : nodes[n].children)
      if (!keep[c] && !nodes[c].has_mesh && keep[n]) keep[c] = true, stack.push_back(c);
  }
  SceneSkeleton scene;
  for (size_t k = 0; k + 1 < common.size(); ++k) {
    const SceneTransform& t = nodes[common[k]].rest;
    SceneTransform& a = scene.above_root;
    a.translation = a.translation + a.rotation * a.scale.cwiseProduct(t.translation);
    a.rotation = (a.rotation * t.rotation).normalized();
    a.scale = a.scale.cwiseProduct(t.scale);
  }
  // Depth first from the common ancestor: parents first.
  std::vector<std::pair<int, int>> order = {{common.back(), -1}};
  std::map<std::string, int> names;
  for (size_t i = 0; i < order.size(); ++i) {
    const auto [node, parent_index] = order[i];
    const int index = static_cast<int>(scene.joints.size());
    SceneJoint sj;
    sj.name = nodes[node].name.empty() ? "node" + std::to_string(node) : nodes[node].name;
    if (names[sj.name]++ > 0) sj.name += "." + std::to_string(names[sj.name] - 1);  // names need not be unique in a scene
    sj.parent = parent_index;
    sj.rest = nodes[node].rest;
    sj.frames = nodes[node].frames;
    scene.joints.push_back(std::move(sj));
    std::vector<std::pair<int, int>> kids;
    for (int c : nodes[node].children)
      if (keep[c]) kids.emplace_back(c, index);
    order.insert(order.begin() + static_cast<long>(i) + 1, kids.begin(), kids.end());
  }
  return scene;
}

namespace {

// Leaf joints of a scene rarely end anywhere: FBX, glTF and Collada store a node per joint
// and seldom an end effector, so a foot or a head would be a segment of zero length and no
// direction. Most tools give bones a local axis that runs along them (Blender +Y, Maya and
// 3ds Max +X): when at least 80% of the joints with one child agree (their child within 20
// degrees of the same local axis of their rest frame), each leaf gets an end along that axis,
// half as long as the bone that leads to it. `rest_world`: each node's rest world rotation.
void AddLeafEnds(const SceneSkeleton& scene, const std::vector<Eigen::Quaterniond>& rest_world, Skeleton* sk) {
  const int nj = sk->num_joints();
  std::vector<int> children(nj, 0), child(nj, -1);
  for (int j = 1; j < nj; ++j) {
    ++children[sk->joints[j].parent];
    child[sk->joints[j].parent] = j;
  }
  std::map<int, int> votes;  // axis index (0..5 = +X -X +Y -Y +Z -Z) -> joints
  int voters = 0;
  for (int j = 0; j < nj; ++j) {
    if (children[j] != 1) continue;
    const Eigen::Vector3d local = scene.joints[child[j]].rest.translation;
    if (local.norm() < 1e-9) continue;
    ++voters;
    const Eigen::Vector3d d = local.normalized();
    for (int a = 0; a < 6; ++a) {
      Eigen::Vector3d axis = Eigen::Vector3d::Zero();
      axis[a / 2] = a % 2 ? -1.0 : 1.0;
      if (d.dot(axis) > std::cos(20.0 * M_PI / 180.0)) ++votes[a];
    }
  }
  if (voters < 4) return;
  for (const auto& [a, n] : votes) {
    if (n < 0.8 * voters) continue;
    Eigen::Vector3d axis = Eigen::Vector3d::Zero();
    axis[a / 2] = a % 2 ? -1.0 : 1.0;
    for (int j = 1; j < nj; ++j) {
      if (children[j] != 0 || sk->joints[j].end_offset) continue;
      const double lead = sk->joints[j].offset.norm();
      if (!(lead > 0)) continue;
      sk->joints[j].end_offset = rest_world[j] * (0.5 * lead * axis);
      sk->joints[j].end_offset_guessed = true;
    }
    return;
  }
}

}  // namespace

Result<Motion> MotionFromScene(const SceneSkeleton& scene, const std::string& source) {
  const int nj = static_cast<int>(scene.joints.size());
  if (nj == 0) return InvalidArgument(source + ": the file has no skeleton (no joint nodes)");
  if (scene.num_frames <= 0) return InvalidArgument(source + ": the animation has no frames");
  if (!Finite(scene.above_root)) return InvalidArgument(source + ": the skeleton's parent transform is not finite");
  Motion m;
  m.skeleton.source_format = SourceFormat::kBvh;
  m.skeleton.meters_per_unit = scene.meters_per_unit;
  m.frame_rate = scene.frame_rate;
  m.num_frames = scene.num_frames;
  m.warnings = scene.warnings;
  bool non_uniform = false;
  const double above_scale = UniformScale(scene.above_root.scale, &non_uniform);
  // One pass per pose: world rotations G and accumulated scales of every node's frame,
  // then natmo's R = G_rest_parent * q * G_rest^-1 and t = G_rest_parent * (scale * t).
  std::vector<Eigen::Quaterniond> rest_world(nj), world(nj);
  std::vector<double> rest_scale(nj), scale(nj);
  const auto pose = [&](const auto& transform_of, std::vector<Eigen::Quaterniond>* w, std::vector<double>* sc,
                        std::vector<Eigen::Quaterniond>* r_out, std::vector<Eigen::Vector3d>* t_out) -> Status {
    for (int j = 0; j < nj; ++j) {
      const SceneJoint& sj = scene.joints[j];
      if (sj.parent >= j) return Internal(source + ": scene joints must list parents first");
      const SceneTransform& t = transform_of(j);
      if (!Finite(t)) return InvalidArgument(fmt::format("{}: joint '{}': a transform is not finite", source, sj.name));
      const Eigen::Quaterniond pw = sj.parent < 0 ? scene.above_root.rotation : (*w)[sj.parent];
      const double ps = sj.parent < 0 ? above_scale : (*sc)[sj.parent];
      (*w)[j] = (pw * t.rotation.normalized()).normalized();
      (*sc)[j] = ps * UniformScale(t.scale, &non_uniform);
      if (r_out) {
        const Eigen::Quaterniond pr = sj.parent < 0 ? scene.above_root.rotation : rest_world[sj.parent];
        (*r_out)[j] = (pr * t.rotation.normalized() * rest_world[j].conjugate()).normalized();
        (*t_out)[j] = sj.parent < 0 ? Eigen::Vector3d(scene.above_root.translation + pw * (ps * t.translation))
                                    : Eigen::Vector3d(pr * (ps * t.translation));
      }
    }
    return Status::Ok();
  };
  NATMO_RETURN_IF_ERROR(pose([&](int j) -> const SceneTransform& { return scene.joints[j].rest; }, &rest_world,
                             &rest_scale, nullptr, nullptr));
  std::vector<Eigen::Quaterniond> r(nj);
  std::vector<Eigen::Vector3d> t(nj);
  NATMO_RETURN_IF_ERROR(pose([&](int j) -> const SceneTransform& { return scene.joints[j].rest; }, &world, &scale, &r, &t));
  for (int j = 0; j < nj; ++j) {
    Joint joint;
    joint.name = scene.joints[j].name;
    joint.parent = scene.joints[j].parent;
    joint.offset = t[j];
    m.skeleton.joints.push_back(joint);
  }
  AddLeafEnds(scene, rest_world, &m.skeleton);
  m.rotations.resize(static_cast<size_t>(m.num_frames) * nj);
  m.translations.resize(static_cast<size_t>(m.num_frames) * nj);
  std::vector<bool> moves(nj, false);
  moves[0] = true;
  for (int f = 0; f < m.num_frames; ++f) {
    NATMO_RETURN_IF_ERROR(pose(
        [&](int j) -> const SceneTransform& {
          const auto& fr = scene.joints[j].frames;
          return fr.empty() ? scene.joints[j].rest : fr[std::min<size_t>(static_cast<size_t>(f), fr.size() - 1)];
        },
        &world, &scale, &r, &t));
    for (int j = 0; j < nj; ++j) {
      m.rotation(f, j) = r[j];
      m.translation(f, j) = t[j];
      const Eigen::Vector3d& o = m.skeleton.joints[j].offset;
      if ((t[j] - o).norm() > 1e-9 * (1 + o.norm())) moves[j] = true;
    }
  }
  for (int j = 0; j < nj; ++j) {
    Joint& joint = m.skeleton.joints[j];
    if (moves[j])
      for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) joint.channels.push_back({Channel::Kind::kTranslation, a});
    else
      for (int f = 0; f < m.num_frames; ++f) m.translation(f, j) = joint.offset;
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) joint.channels.push_back({Channel::Kind::kRotation, a});
  }
  if (non_uniform) m.warnings.push_back("a joint has a non-uniform scale; natmo takes its mean");
  NATMO_RETURN_IF_ERROR(m.Validate().WithContext(source));
  return m;
}

}  // namespace natmo
