// The readers of reader.h, one per format, each beside its parser (internal to core/motion).
#pragma once

#include "core/motion/reader.h"

namespace natmo {

const MotionReader& BvhReader();      // bvh.cc
const MotionReader& AmcReader();      // asf_amc.cc
const MotionReader& GltfReader();     // gltf_reader.cc (tinygltf; mesh-less files too)
const MotionReader& FbxReader();      // assimp_reader.cc
const MotionReader& ColladaReader();  // assimp_reader.cc
const MotionReader& NpzReader();      // npz_reader.cc (AMASS SMPL / SMPL-H / SMPL-X)

}  // namespace natmo
