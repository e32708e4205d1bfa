// One reader per motion-file format (STYLE.md: readers beside readers). Each turns a file's
// bytes into the same Motion record (its skeleton's rest pose and frames); nothing after
// the record knows which format it came from. The readers are listed in one table, found by
// format name or by a file's extension; the format is always given or taken from the name,
// never sniffed from the bytes.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/motion/motion.h"

namespace natmo {

struct ReadOptions {
  // AMC: its ASF skeleton's text, and the capture rate (AMC files carry none).
  std::string_view asf_text;
  double amc_frame_rate = 120.0;
  // Files with several animations (FBX, glTF, Collada): which one, by name or by index
  // ("0", "1", ...); empty = the first.
  std::string animation;
  // Keyframed formats (FBX, glTF, Collada): frames per second to sample the animation at;
  // 0 = the file's own rate where it states one (FBX, AMASS), else the rate of its keys,
  // else 30.
  double sample_rate = 0.0;
  // Formats that may refer to other files (a .gltf's external buffers): the directory they
  // are read from, set only for a file read from disk. Empty = the bytes must be
  // self-contained (a request's bytes never make the daemon open a file).
  std::string base_directory;
  // The longest motion to accept, in seconds (0 = only the readers' own caps). Keyframed
  // files say their duration in a few bytes, so a reader checks it before sampling, not
  // after (the daemon sets it from its frame limit).
  double max_seconds = 0.0;
};

// An animation a file holds, for `natmo inspect` and for choosing one.
struct AnimationInfo {
  std::string name;
  double duration_seconds = 0.0;
  int keys = 0;            // most keys on one channel
  double frame_rate = 0.0;  // what Read samples at by default
};

class MotionReader {
 public:
  virtual ~MotionReader() = default;
  virtual std::string_view format() const = 0;  // "bvh", "amc", "fbx", "gltf", "dae", "npz"
  // Lower-case file extensions with the dot, e.g. {".gltf", ".glb"}.
  virtual std::vector<std::string_view> extensions() const = 0;
  // Reads `bytes` (the whole file); `source` names it in every error. Thread-safe.
  virtual Result<Motion> Read(std::string_view bytes, const ReadOptions& options, const std::string& source) const = 0;
  // The animations the file holds (the default: one, unnamed, of the whole file).
  virtual Result<std::vector<AnimationInfo>> Animations(std::string_view bytes, const ReadOptions& options, const std::string& source) const;
};

// Every reader natmo has, in a fixed order.
const std::vector<const MotionReader*>& AllReaders();
// By format name ("bvh", "fbx", "glb", ... case-insensitive; an extension without its dot
// names its format too); null if none.
const MotionReader* ReaderForFormat(std::string_view format);
// By a path's extension; null if none.
const MotionReader* ReaderForPath(std::string_view path);
// "bvh, amc, fbx, ..." and ".bvh, .amc, ..." for messages.
std::string ReaderFormats();
std::string ReaderExtensions();

}  // namespace natmo
