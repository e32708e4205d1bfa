// libFuzzer target: the BVH parser must return an error, never crash, hang or leak.
// A successful parse is also written back and re-read (the writer must cope with
// anything the reader accepts).
#include <cstdint>
#include <string_view>

#include "core/motion/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto m = natmo::ParseBvh(text, "fuzz.bvh");
  if (m.ok() && m->num_frames < 64) {
    const std::string out = natmo::WriteBvh(*m);
    auto again = natmo::ParseBvh(out, "rewritten.bvh");
    if (!again.ok()) __builtin_trap();  // the writer produced something the reader refuses
  }
  return 0;
}
