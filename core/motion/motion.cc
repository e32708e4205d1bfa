#include "core/motion/motion.h"

#include <cmath>
#include <unordered_set>

namespace natmo {

std::string_view SourceFormatName(SourceFormat format) {
  switch (format) {
    case SourceFormat::kBvh: return "bvh";
    case SourceFormat::kAsfAmc: return "asf/amc";
    case SourceFormat::kUnknown: break;
  }
  return "unknown";
}

int Skeleton::FindJoint(std::string_view joint_name) const {
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == joint_name) return static_cast<int>(i);
  return -1;
}

std::vector<int> Skeleton::Children(int j) const {
  std::vector<int> out;
  for (size_t i = 0; i < joints.size(); ++i)
    if (joints[i].parent == j) out.push_back(static_cast<int>(i));
  return out;
}

Status Motion::Validate() const {
  const size_t nj = skeleton.joints.size();
  if (nj == 0) return InvalidArgument("skeleton has no joints");
  if (!(frame_rate > 0.0) || !std::isfinite(frame_rate))
    return InvalidArgument("frame rate must be positive and finite, got " + std::to_string(frame_rate));
  if (num_frames < 0) return InvalidArgument("negative frame count");
  std::unordered_set<std::string> names;
  for (size_t j = 0; j < nj; ++j) {
    const Joint& joint = skeleton.joints[j];
    if (joint.name.empty()) return InvalidArgument("joint " + std::to_string(j) + " has no name");
    if (!names.insert(joint.name).second) return InvalidArgument("duplicate joint name '" + joint.name + "'");
    if (j == 0 ? joint.parent != -1 : (joint.parent < 0 || joint.parent >= static_cast<int>(j)))
      return InvalidArgument("joint '" + joint.name + "' has parent " + std::to_string(joint.parent) +
                             "; parents must precede children and only joint 0 is a root");
    if (!joint.offset.allFinite()) return InvalidArgument("joint '" + joint.name + "' has a non-finite offset");
  }
  const size_t expected = static_cast<size_t>(num_frames) * nj;
  if (rotations.size() != expected || translations.size() != expected)
    return InvalidArgument("frame data holds " + std::to_string(rotations.size()) + " rotations and " +
                           std::to_string(translations.size()) + " translations; expected " +
                           std::to_string(expected));
  // Where a bad value is, named only once one is found: this loop sees every value of
  // every reader's output, and building the message per value was most of its cost.
  const auto where = [&](size_t i) {
    return "frame " + std::to_string(i / nj) + ", joint '" + skeleton.joints[i % nj].name + "'";
  };
  for (size_t i = 0; i < expected; ++i) {
    const auto& q = rotations[i];
    if (!q.coeffs().allFinite() || std::abs(q.squaredNorm() - 1.0) > 1e-6)
      return InvalidArgument(where(i) + ": rotation is not a finite unit quaternion");
    if (!translations[i].allFinite()) return InvalidArgument(where(i) + ": translation is not finite");
  }
  return Status::Ok();
}

Motion MakeRestMotion(const Skeleton& skeleton, double frame_rate, int num_frames) {
  Motion m;
  m.skeleton = skeleton;
  m.frame_rate = frame_rate;
  m.num_frames = num_frames;
  const size_t nj = skeleton.joints.size();
  m.rotations.assign(static_cast<size_t>(num_frames) * nj, Eigen::Quaterniond::Identity());
  m.translations.resize(static_cast<size_t>(num_frames) * nj);
  for (int f = 0; f < num_frames; ++f)
    for (size_t j = 0; j < nj; ++j) m.translations[f * nj + j] = skeleton.joints[j].offset;
  return m;
}

void ForwardKinematics(const Motion& motion, int frame, std::vector<Eigen::Vector3d>* world_positions,
                       std::vector<Eigen::Quaterniond>* world_rotations) {
  const int nj = motion.skeleton.num_joints();
  world_positions->resize(nj);
  world_rotations->resize(nj);
  for (int j = 0; j < nj; ++j) {
    const int p = motion.skeleton.joints[j].parent;
    if (p < 0) {
      (*world_positions)[j] = motion.translation(frame, j);
      (*world_rotations)[j] = motion.rotation(frame, j);
    } else {
      (*world_positions)[j] = (*world_positions)[p] + (*world_rotations)[p] * motion.translation(frame, j);
      (*world_rotations)[j] = (*world_rotations)[p] * motion.rotation(frame, j);
    }
  }
}

std::vector<Eigen::Vector3d> SegmentEnds(const Motion& motion, int frame) {
  std::vector<Eigen::Vector3d> pos;
  std::vector<Eigen::Quaterniond> rot;
  ForwardKinematics(motion, frame, &pos, &rot);
  for (int j = 0; j < motion.skeleton.num_joints(); ++j) {
    const auto& end = motion.skeleton.joints[j].end_offset;
    if (end) pos[j] = pos[j] + rot[j] * *end;
  }
  return pos;
}

}  // namespace natmo
