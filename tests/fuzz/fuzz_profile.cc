// libFuzzer target for skeleton-profile JSON.
#include <cstdint>
#include <string_view>

#include "core/motion/profile.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)natmo::ParseProfile(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.json");
  return 0;
}
