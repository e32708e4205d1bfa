// A strict reader of NumPy's .npy format (versions 1.0 to 3.0), for the arrays of AMASS
// .npz files: little- and big-endian float32 / float64 (read as double), fixed-width
// strings ('<U', '|S'), C and Fortran order (returned in C order). Everything else (object
// arrays, pickles, integer and complex types, a header that is not the documented dict) is
// INVALID_ARGUMENT naming the array.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace natmo {

// A parsed array that views the bytes it was parsed from (keep them alive while it is
// used): numbers are decoded as they are read, so a motion's arrays are never copied
// into a second, converted buffer.
class NpyArray {
 public:
  std::vector<size_t> shape;  // () for a scalar
  std::string text;           // string arrays: the (first) string, trailing NULs removed
  bool is_string = false;
  size_t size() const;
  // The value at `index` in C (row-major) order, whatever the file's byte order, float
  // width and memory order. Numeric arrays only; index < size().
  double at(size_t index) const {
    const char* p = data_ + (fortran_ ? FortranOffset(index) : index) * width_;
    return width_ == 4 ? Decode<uint32_t, float>(p, swap_) : Decode<uint64_t, double>(p, swap_);
  }

 private:
  friend Result<NpyArray> ParseNpy(std::string_view bytes, const std::string& what);
  size_t FortranOffset(size_t c_index) const;
  // One stored value: its bits, byte-swapped if the file's order is not the machine's.
  template <class Bits, class Float>
  static double Decode(const char* p, bool swap) {
    Bits u;
    std::memcpy(&u, p, sizeof u);
    if (swap) {
      if constexpr (sizeof(Bits) == 4) u = __builtin_bswap32(u);
      else u = __builtin_bswap64(u);
    }
    Float f;
    std::memcpy(&f, &u, sizeof f);
    return f;
  }
  const char* data_ = nullptr;
  size_t width_ = 8;
  bool swap_ = false, fortran_ = false;
};

// Checks the header, dtype and that the data holds every value; the array views `bytes`.
Result<NpyArray> ParseNpy(std::string_view bytes, const std::string& what);

}  // namespace natmo
