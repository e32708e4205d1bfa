// libFuzzer target for the ASF and AMC parsers. The input is split at the first NUL
// byte: ASF text before it, AMC text after (no NUL: the input is tried as both against
// a small fixed skeleton).
#include <cstdint>
#include <cstring>
#include <string_view>

#include "core/motion/asf_amc.h"

namespace {
constexpr const char* kFixedAsf =
    ":units\n angle deg\n:root\n order TX TY TZ RX RY RZ\n axis XYZ\n position 0 0 0\n orientation 0 0 0\n"
    ":bonedata\n begin\n id 1\n name a\n direction 0 1 0\n length 1\n axis 0 0 30 XYZ\n dof rx rz\n end\n"
    ":hierarchy\n begin\n root a\n end\n";
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  const size_t nul = all.find('\0');
  std::string_view asf = all, amc = all;
  if (nul != std::string_view::npos) {
    asf = all.substr(0, nul);
    amc = all.substr(nul + 1);
  }
  auto sk = natmo::ParseAsf(asf, "fuzz.asf");
  if (sk.ok()) {
    (void)natmo::WriteAsf(*sk);
    auto m = natmo::ParseAmc(amc, "fuzz.amc", *sk, 120.0);
    if (m.ok() && m->num_frames < 64) (void)natmo::WriteAmc(*m);
  }
  auto fixed = natmo::ParseAsf(kFixedAsf, "fixed.asf");
  if (!fixed.ok()) __builtin_trap();
  auto m = natmo::ParseAmc(amc, "fuzz.amc", *fixed, 120.0);
  if (m.ok() && m->num_frames < 64) {
    auto text = natmo::WriteAmc(*m);
    if (!text.ok() || !natmo::ParseAmc(*text, "rewritten.amc", *fixed, 120.0).ok()) __builtin_trap();
  }
  return 0;
}
