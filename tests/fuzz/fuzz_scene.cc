// libFuzzer target for the readers natmo does not write itself: glTF/glb (tinygltf),
// FBX and Collada (assimp) and AMASS .npz (libzip + natmo's .npy reader). Byte 0 picks the
// reader, the rest is the file. Each read is an error naming the file or a motion that
// validates and either maps onto the canonical body and retargets to finite rotations or
// says why not; never a crash, a hang or a leak. Reads are bounded the way the daemon
// bounds a request's (ReadOptions::max_seconds).
// NATMO_FUZZ_WRITE_SEEDS=DIR: write seed files (the tests' glTF, glb and .npz fixtures) and stop.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <string>

#include "core/motion/motion_file.h"
#include "core/retarget/retarget.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/motion/scene_fixtures.h"

namespace {

using natmo::fuzz::Require;

constexpr const char* kFormats[] = {"gltf", "dae", "fbx", "npz"};

void WriteSeeds(const std::string& dir) {
  const natmo::Motion walk = natmo::testing::SyntheticWalk(1, 12), wave = natmo::testing::SyntheticWalk(2, 6);
  const auto seed = [&](const std::string& name, char format, const std::string& bytes) {
    std::ofstream(dir + "/" + name, std::ios::binary) << format << bytes;
  };
  seed("walk.gltf", 0, natmo::testing::WriteGltf({{"walk", &walk}, {"wave", &wave}}, false));
  seed("walk.glb", 0, natmo::testing::WriteGltf({{"walk", &walk}}, true));
  natmo::testing::TempDir tmp;
  std::vector<double> poses(6 * 52 * 3), trans(6 * 3, 0.1);
  for (size_t i = 0; i < poses.size(); ++i) poses[i] = 0.3 * std::sin(0.1 * static_cast<double>(i));
  const std::string npz = natmo::testing::WriteAmassNpz(tmp, "a.npz", poses, 52, trans, 60);
  std::ifstream in(npz, std::ios::binary);
  seed("amass.npz", 3, std::string(std::istreambuf_iterator<char>(in), {}));
}

}  // namespace

// Before libFuzzer runs any input: an exit from inside a run is a "fuzz target exited" failure.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  natmo::fuzz::QuietProtobuf();
  natmo::fuzz::WriteSeedsIfAsked(WriteSeeds);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const char* format = kFormats[data[0] % std::size(kFormats)];
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  natmo::ReadOptions o;
  o.max_seconds = 120;  // what the daemon allows a request, order of magnitude
  const std::string name = std::string("fuzz.") + format;
  auto m = natmo::ParseMotionBytes(format, bytes, o, name);
  if (!m.ok()) {
    Require(m.status().message().find(name) != std::string::npos, "an error that does not name the file");
    return 0;
  }
  Require(m->Validate().ok(), "a read motion that does not validate");
  if (m->num_frames > 2000) return 0;  // retargeting cost is the mapping fuzzer's concern
  auto rig = natmo::Retargeter::Create(m->skeleton, {}, &*m);
  if (!rig.ok()) return 0;
  auto frames = rig->Frames(*m);
  if (!frames.ok()) return 0;
  for (const auto& f : *frames) {
    for (const auto& q : f.local) Require(q.coeffs().allFinite() && std::abs(q.norm() - 1) < 1e-6, "a non-unit rotation");
    Require(f.root_position.allFinite(), "a non-finite root position");
  }
  return 0;
}
