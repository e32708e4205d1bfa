// Loading a motion file by its extension, through its format's reader (core/motion/reader.h):
// .bvh, .amc with its .asf, .fbx, .gltf / .glb, .dae, .npz (AMASS).
#pragma once

#include <string>

#include "core/common/status.h"
#include "core/motion/motion.h"
#include "core/motion/reader.h"

namespace natmo {

struct MotionFileOptions {
  // For .amc: the skeleton file. Empty = the only .asf in the .amc's directory.
  std::string asf_path;
  // For .amc, which carries no rate: the capture rate (the CMU database is 120 Hz).
  double amc_frame_rate = 120.0;
  // For files with several animations (FBX, glTF, Collada): a name or index; empty = the first.
  std::string animation;
  // For keyframed files: frames per second to sample at (0: the file's; ReadOptions).
  double sample_rate = 0.0;
  size_t max_bytes = size_t{1} << 30;
};

Result<Motion> LoadMotionFile(const std::string& path, const MotionFileOptions& options = {});
// The animations a file holds (FBX, glTF and Collada may hold several; the others one).
Result<std::vector<AnimationInfo>> ListAnimations(const std::string& path, const MotionFileOptions& options = {});

// The same from bytes in memory (a request): `format` names the reader ("bvh", "fbx",
// ...), empty = by `source`'s extension; AMC needs options.asf_text. INVALID_ARGUMENT
// naming `source` for an unknown format.
Result<Motion> ParseMotionBytes(std::string_view format, std::string_view bytes, const ReadOptions& options,
                                const std::string& source);

// True for extensions LoadMotionFile reads (every reader's; case-insensitive).
bool IsMotionFile(const std::string& path);

// Every motion file under `paths` (directories recursively, or files), each root's sorted
// and the roots in the order given (so the order is the same wherever the roots lie); a
// file reached twice is listed once.
Result<std::vector<std::string>> FindMotionFiles(const std::vector<std::string>& paths);

}  // namespace natmo
