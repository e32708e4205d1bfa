// AMASS .npz (SMPL, SMPL-H, SMPL-X) through Debian's libzip and natmo's strict .npy reader:
// `poses` (axis-angle per joint, the SMPL family's local rotations, each relative to the
// T-pose template), `trans` (the pelvis's translation, meters), `mocap_framerate` or
// `mocap_frame_rate`. The joint count says which model: 24 joints (SMPL), 52 (SMPL-H: the
// 22 body joints and 30 finger joints), 55 (SMPL-X: also jaw and eyes).
//
// Rest joint positions. SMPL derives them from the shape (`betas`) through the model
// files (J_regressor applied to the shaped template), which natmo cannot ship (their
// license). natmo uses a fixed adult T-pose template of its own instead (below, meters):
// what the features read is the joints' rotations, which AMASS gives directly, and the
// template's bone directions, which fix each segment's rest frame (core/retarget) and are
// the T-pose's whatever the shape (betas change lengths, not the T-pose's directions); root
// velocities come from `trans`. Absolute joint positions are what it does not give (a
// report's 3-D playback draws the template's proportions).
#include <fmt/format.h>
#include <zip.h>

#include <cmath>
#include <memory>

#include "core/motion/npy.h"
#include "core/motion/readers.h"

namespace natmo {
namespace {

struct SmplJoint {
  const char* name;
  int parent;
  double offset[3];  // from the parent, meters, template T-pose (Y up, facing +Z, +X left)
};

// The 22 body joints shared by SMPL, SMPL-H and SMPL-X, in the models' order.
const SmplJoint kBody[] = {
    {"pelvis", -1, {0, 0, 0}},           {"left_hip", 0, {0.07, -0.09, 0.0}},  {"right_hip", 0, {-0.07, -0.09, 0.0}},
    {"spine1", 0, {0, 0.11, -0.02}},     {"left_knee", 1, {0.0, -0.38, 0.0}},  {"right_knee", 2, {0.0, -0.38, 0.0}},
    {"spine2", 3, {0, 0.13, 0.0}},       {"left_ankle", 4, {0.0, -0.40, -0.04}}, {"right_ankle", 5, {0.0, -0.40, -0.04}},
    {"spine3", 6, {0, 0.05, 0.02}},      {"left_foot", 7, {0.0, -0.05, 0.12}}, {"right_foot", 8, {0.0, -0.05, 0.12}},
    {"neck", 9, {0, 0.21, -0.03}},       {"left_collar", 9, {0.08, 0.11, -0.01}}, {"right_collar", 9, {-0.08, 0.11, -0.01}},
    {"head", 12, {0, 0.09, 0.05}},       {"left_shoulder", 13, {0.12, 0.04, -0.01}}, {"right_shoulder", 14, {-0.12, 0.04, -0.01}},
    {"left_elbow", 16, {0.26, 0.0, -0.02}}, {"right_elbow", 17, {-0.26, 0.0, -0.02}}, {"left_wrist", 18, {0.25, 0.0, 0.0}},
    {"right_wrist", 19, {-0.25, 0.0, 0.0}}};
constexpr int kBodyJoints = 22;

// What follows the body: SMPL's two hand joints; SMPL-H's and SMPL-X's fingers (15 a
// hand: index, middle, pinky, ring, thumb, 3 joints each), after SMPL-X's jaw and eyes.
void AddExtraJoints(int total, Skeleton* sk) {
  const auto add = [&](const std::string& name, int parent, Eigen::Vector3d offset) {
    Joint j;
    j.name = name;
    j.parent = parent;
    j.offset = offset;
    for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) j.channels.push_back({Channel::Kind::kRotation, a});
    sk->joints.push_back(j);
  };
  if (total == 24) {
    add("left_hand", 20, Eigen::Vector3d(0.08, -0.01, -0.01));
    add("right_hand", 21, Eigen::Vector3d(-0.08, -0.01, -0.01));
    return;
  }
  if (total == 55) {
    add("jaw", 15, Eigen::Vector3d(0, -0.02, 0.06));
    add("left_eye_smplhf", 15, Eigen::Vector3d(0.03, 0.05, 0.09));
    add("right_eye_smplhf", 15, Eigen::Vector3d(-0.03, 0.05, 0.09));
  }
  for (const double side : {1.0, -1.0}) {
    const std::string s = side > 0 ? "left_" : "right_";
    const int wrist = side > 0 ? 20 : 21;
    int k = 0;
    for (const char* finger : {"index", "middle", "pinky", "ring", "thumb"}) {
      const bool thumb = std::string(finger) == "thumb";
      int parent = wrist;
      for (int i = 1; i <= 3; ++i) {
        const Eigen::Vector3d off = i == 1 ? Eigen::Vector3d(side * (thumb ? 0.03 : 0.09), -0.01, thumb ? 0.03 : 0.02 - 0.01 * k)
                                           : Eigen::Vector3d(side * 0.03, 0, 0);
        add(s + finger + std::to_string(i), parent, off);
        parent = static_cast<int>(sk->joints.size()) - 1;
      }
      ++k;
    }
  }
}

// One archive member's bytes, and the array parsed from them (which views them).
struct Member {
  std::unique_ptr<char[]> bytes;
  size_t size = 0;
  NpyArray array;
};

class ZipArchive {
 public:
  static Result<std::unique_ptr<ZipArchive>> Open(std::string_view bytes, const std::string& source) {
    zip_error_t error;
    zip_error_init(&error);
    zip_source_t* src = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
    if (!src) return InvalidArgument(source + ": " + zip_error_strerror(&error));
    zip_t* z = zip_open_from_source(src, ZIP_RDONLY, &error);
    if (!z) {
      const std::string why = zip_error_strerror(&error);
      zip_source_free(src);
      zip_error_fini(&error);
      return InvalidArgument(source + ": not a readable .npz (zip) archive: " + why);
    }
    zip_error_fini(&error);
    return std::unique_ptr<ZipArchive>(new ZipArchive(z));
  }
  ~ZipArchive() { zip_discard(z_); }
  bool Has(const std::string& name) const { return zip_name_locate(z_, name.c_str(), 0) >= 0; }
  // The member's inflated bytes (left uninitialised until inflated into: a motion's
  // arrays are megabytes, and zeroing them first cost a sixth of the read);
  // RESOURCE_EXHAUSTED if its size is over `max_bytes`.
  Result<Member> Read(const std::string& name, size_t max_bytes, const std::string& source) const {
    const zip_int64_t i = zip_name_locate(z_, name.c_str(), 0);
    if (i < 0) return NotFound(source + ": the archive has no " + name);
    zip_stat_t st;
    if (zip_stat_index(z_, static_cast<zip_uint64_t>(i), 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE))
      return InvalidArgument(source + ": cannot read " + name + " in the archive");
    if (st.size > max_bytes)
      return ResourceExhausted(fmt::format("{}: {} inflates to {} bytes, more than a motion natmo accepts ({})", source, name,
                                           st.size, max_bytes));
    zip_file_t* f = zip_fopen_index(z_, static_cast<zip_uint64_t>(i), 0);
    if (!f) return InvalidArgument(source + ": cannot open " + name + ": " + zip_strerror(z_));
    Member out{std::unique_ptr<char[]>(new char[st.size]), static_cast<size_t>(st.size), NpyArray()};
    const zip_int64_t got = zip_fread(f, out.bytes.get(), st.size);
    zip_fclose(f);
    if (got < 0 || static_cast<zip_uint64_t>(got) != st.size)
      return InvalidArgument(source + ": " + name + " is truncated or corrupt in the archive");
    return out;
  }

 private:
  explicit ZipArchive(zip_t* z) : z_(z) {}
  zip_t* z_;
};

class Npz final : public MotionReader {
 public:
  std::string_view format() const override { return "npz"; }
  std::vector<std::string_view> extensions() const override { return {".npz"}; }

  Result<Motion> Read(std::string_view bytes, const ReadOptions& options, const std::string& source) const override {
    NATMO_ASSIGN_OR_RETURN(auto zip, ZipArchive::Open(bytes, source));
    // Arrays are read whole, so their sizes are checked against what the motion can be
    // before they are inflated (a small .npz can hold gigabytes of zeros).
    const auto array = [&](const std::string& name, size_t max_bytes) -> Result<Member> {
      NATMO_ASSIGN_OR_RETURN(Member m, zip->Read(name + ".npy", max_bytes, source));
      NATMO_ASSIGN_OR_RETURN(m.array, ParseNpy(std::string_view(m.bytes.get(), m.size), source + ": " + name));
      return m;
    };
    constexpr size_t kSmallArray = 1 << 20;
    if (!zip->Has("poses.npy") || !zip->Has("trans.npy"))
      return InvalidArgument(source + ": not an AMASS motion: it needs poses.npy and trans.npy");
    const std::string rate_name = zip->Has("mocap_framerate.npy") ? "mocap_framerate" : "mocap_frame_rate";
    if (!zip->Has(rate_name + ".npy")) return InvalidArgument(source + ": no mocap_framerate or mocap_frame_rate array");
    NATMO_ASSIGN_OR_RETURN(Member rate_member, array(rate_name, kSmallArray));
    const NpyArray& rate_array = rate_member.array;
    if (rate_array.is_string || rate_array.size() != 1 || !(rate_array.at(0) > 0) || !(rate_array.at(0) <= 10000))
      return InvalidArgument(source + ": " + rate_name + " must be one rate in Hz (above 0, at most 10000)");
    // At most kMaxJoints x frames transforms, and no longer than options.max_seconds.
    constexpr size_t kMaxJoints = 55, kMaxTransforms = 40'000'000;
    size_t max_frames = kMaxTransforms / kMaxJoints;
    if (options.max_seconds > 0)
      max_frames = std::min(max_frames, static_cast<size_t>(options.max_seconds * rate_array.at(0)) + 1);
    NATMO_ASSIGN_OR_RETURN(Member poses_member, array("poses", max_frames * kMaxJoints * 3 * 8 + 4096));
    NATMO_ASSIGN_OR_RETURN(Member trans_member, array("trans", max_frames * 3 * 8 + 4096));
    const NpyArray& poses = poses_member.array;
    const NpyArray& trans = trans_member.array;
    const double rate = rate_array.at(0);
    if (poses.is_string || poses.shape.size() != 2 || poses.shape[1] % 3 != 0)
      return InvalidArgument(source + ": poses must be a frames x (3 x joints) float array");
    const int joints = static_cast<int>(poses.shape[1] / 3);
    if (joints != 24 && joints != 52 && joints != 55)
      return InvalidArgument(fmt::format("{}: poses has {} joints; SMPL has 24, SMPL-H 52, SMPL-X 55", source, joints));
    const size_t frames = poses.shape[0];
    if (trans.is_string || trans.shape.size() != 2 || trans.shape[1] != 3 || trans.shape[0] != frames)
      return InvalidArgument(fmt::format("{}: trans must be {} x 3 (one translation per pose)", source, frames));
    if (frames == 0) return InvalidArgument(source + ": the motion has no frames");
    if (frames > max_frames)
      return ResourceExhausted(fmt::format("{}: {} frames at {:g} Hz, more than the limit of {}", source, frames,
                                           rate, max_frames));
    Motion m;
    m.skeleton.name = joints == 24 ? "smpl" : joints == 52 ? "smplh" : "smplx";
    m.skeleton.source_format = SourceFormat::kBvh;
    m.skeleton.meters_per_unit = 1.0;
    for (int j = 0; j < kBodyJoints; ++j) {
      Joint jt;
      jt.name = kBody[j].name;
      jt.parent = kBody[j].parent;
      jt.offset = Eigen::Vector3d(kBody[j].offset[0], kBody[j].offset[1], kBody[j].offset[2]);
      if (j == 0)
        for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) jt.channels.push_back({Channel::Kind::kTranslation, a});
      for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) jt.channels.push_back({Channel::Kind::kRotation, a});
      m.skeleton.joints.push_back(jt);
    }
    AddExtraJoints(joints, &m.skeleton);
    m.frame_rate = rate;
    m.num_frames = static_cast<int>(frames);
    m.rotations.resize(frames * joints);
    m.translations.resize(frames * joints);
    if (zip->Has("gender.npy")) {
      NATMO_ASSIGN_OR_RETURN(Member gender_member, array("gender", kSmallArray));
      const NpyArray& gender = gender_member.array;
      if (!gender.is_string) return InvalidArgument(source + ": gender must be a string");
      if (!gender.text.empty()) m.skeleton.name += " (" + gender.text + ")";  // shown by natmo inspect
    }
    for (size_t f = 0; f < frames; ++f)
      for (int j = 0; j < joints; ++j) {
        const size_t at = (f * joints + j) * 3;
        const Eigen::Vector3d aa(poses.at(at), poses.at(at + 1), poses.at(at + 2));
        const double angle = aa.norm();
        if (!aa.allFinite() || angle > 1e3) {
          // Recorded like a reader's NaN: refused where it reaches the canonical body.
          m.nonfinite.push_back({static_cast<int>(f), j, 0});
          m.rotation(static_cast<int>(f), j) = Eigen::Quaterniond::Identity();
        } else {
          m.rotation(static_cast<int>(f), j) =
              angle > 1e-12 ? Eigen::Quaterniond(Eigen::AngleAxisd(angle, aa / angle)) : Eigen::Quaterniond::Identity();
        }
        m.translation(static_cast<int>(f), j) = m.skeleton.joints[j].offset;
      }
    for (size_t f = 0; f < frames; ++f) {
      const Eigen::Vector3d t(trans.at(f * 3), trans.at(f * 3 + 1), trans.at(f * 3 + 2));
      if (!t.allFinite()) return InvalidArgument(fmt::format("{}: trans of frame {} is not finite", source, f));
      m.translation(static_cast<int>(f), 0) = t;
    }
    NATMO_RETURN_IF_ERROR(m.Validate().WithContext(source));
    return m;
  }
};

}  // namespace

const MotionReader& NpzReader() {
  static const Npz reader;
  return reader;
}

}  // namespace natmo
