#include "core/motion/reader.h"

#include <algorithm>

#include "core/common/text_scanner.h"
#include "core/motion/readers.h"

namespace natmo {

Result<std::vector<AnimationInfo>> MotionReader::Animations(std::string_view bytes, const ReadOptions& options, const std::string& source) const {
  NATMO_ASSIGN_OR_RETURN(Motion m, Read(bytes, options, source));
  AnimationInfo a;
  a.duration_seconds = m.duration_seconds();
  a.keys = m.num_frames;
  a.frame_rate = m.frame_rate;
  return std::vector<AnimationInfo>{a};
}

const std::vector<const MotionReader*>& AllReaders() {
  static const std::vector<const MotionReader*> readers = {&BvhReader(),  &AmcReader(),     &FbxReader(),
                                                           &GltfReader(), &ColladaReader(), &NpzReader()};
  return readers;
}

const MotionReader* ReaderForFormat(std::string_view format) {
  std::string f = ToLower(format);
  if (!f.empty() && f[0] == '.') f.erase(0, 1);
  for (const MotionReader* r : AllReaders()) {
    if (r->format() == f) return r;
    for (std::string_view ext : r->extensions())
      if (ext.substr(1) == f) return r;
  }
  return nullptr;
}

const MotionReader* ReaderForPath(std::string_view path) {
  const size_t dot = path.find_last_of('.');
  const size_t slash = path.find_last_of("/\\");
  if (dot == std::string_view::npos || (slash != std::string_view::npos && dot < slash)) return nullptr;
  const std::string ext = ToLower(path.substr(dot));
  for (const MotionReader* r : AllReaders())
    for (std::string_view e : r->extensions())
      if (e == ext) return r;
  return nullptr;
}

std::string ReaderFormats() {
  std::string out;
  for (const MotionReader* r : AllReaders()) out += (out.empty() ? "" : ", ") + std::string(r->format());
  return out;
}

std::string ReaderExtensions() {
  std::string out;
  for (const MotionReader* r : AllReaders())
    for (std::string_view e : r->extensions()) out += (out.empty() ? "" : ", ") + std::string(e);
  return out;
}

}  // namespace natmo
