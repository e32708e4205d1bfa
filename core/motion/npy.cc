#include "core/motion/npy.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

namespace natmo {

size_t NpyArray::size() const {
  size_t n = 1;
  for (size_t d : shape) n *= d;
  return n;
}

size_t NpyArray::FortranOffset(size_t c_index) const {
  // C order's last index runs fastest, Fortran order's first.
  size_t offset = 0, stride = 1, rest = c_index;
  size_t idx[8] = {};  // ParseNpy refuses more than 8 dimensions
  for (size_t k = shape.size(); k-- > 0;) {
    idx[k] = rest % shape[k];
    rest /= shape[k];
  }
  for (size_t k = 0; k < shape.size(); ++k) {
    offset += idx[k] * stride;
    stride *= shape[k];
  }
  return offset;
}

namespace {

// The header dict: {'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }
struct Header {
  std::string descr;
  bool fortran = false;
  std::vector<size_t> shape;
};

Result<Header> ParseHeader(std::string_view h, const std::string& what) {
  Header out;
  const auto value_of = [&](std::string_view key) -> Result<std::string_view> {
    const std::string k1 = "'" + std::string(key) + "'";
    const size_t at = h.find(k1);
    if (at == std::string_view::npos) return InvalidArgument(what + ": the .npy header has no " + k1);
    size_t p = h.find(':', at + k1.size());
    if (p == std::string_view::npos) return InvalidArgument(what + ": malformed .npy header");
    ++p;
    while (p < h.size() && h[p] == ' ') ++p;
    size_t end = p;
    if (p < h.size() && (h[p] == '\'' || h[p] == '"')) {
      end = h.find(h[p], p + 1);
      if (end == std::string_view::npos) return InvalidArgument(what + ": malformed .npy header");
      return h.substr(p + 1, end - p - 1);
    }
    if (p < h.size() && h[p] == '(') {
      end = h.find(')', p);
      if (end == std::string_view::npos) return InvalidArgument(what + ": malformed .npy header");
      return h.substr(p + 1, end - p - 1);
    }
    while (end < h.size() && h[end] != ',' && h[end] != '}') ++end;
    return h.substr(p, end - p);
  };
  NATMO_ASSIGN_OR_RETURN(std::string_view descr, value_of("descr"));
  out.descr = std::string(descr);
  NATMO_ASSIGN_OR_RETURN(std::string_view fortran, value_of("fortran_order"));
  while (!fortran.empty() && fortran.back() == ' ') fortran.remove_suffix(1);
  if (fortran == "True") out.fortran = true;
  else if (fortran != "False") return InvalidArgument(what + ": fortran_order is neither True nor False");
  NATMO_ASSIGN_OR_RETURN(std::string_view shape, value_of("shape"));
  size_t p = 0;
  while (p < shape.size()) {
    while (p < shape.size() && (shape[p] == ' ' || shape[p] == ',')) ++p;
    if (p >= shape.size()) break;
    size_t v = 0, digits = 0;
    while (p < shape.size() && shape[p] >= '0' && shape[p] <= '9') {
      if (v > (size_t{1} << 40)) return InvalidArgument(what + ": a dimension is too large");
      v = v * 10 + static_cast<size_t>(shape[p++] - '0');
      ++digits;
    }
    if (digits == 0) return InvalidArgument(what + ": the shape is not a tuple of integers");
    out.shape.push_back(v);
  }
  if (out.shape.size() > 8) return InvalidArgument(what + ": more than 8 dimensions");
  return out;
}

}  // namespace

Result<NpyArray> ParseNpy(std::string_view b, const std::string& what) {
  if (b.size() < 10 || b.substr(0, 6) != "\x93NUMPY") return InvalidArgument(what + ": not a .npy array (no \\x93NUMPY magic)");
  const int major = static_cast<unsigned char>(b[6]);
  if (major < 1 || major > 3) return InvalidArgument(fmt::format("{}: .npy version {} is not one natmo reads (1 to 3)", what, major));
  size_t header_len = 0, pos = 0;
  if (major == 1) {
    header_len = static_cast<unsigned char>(b[8]) | (static_cast<size_t>(static_cast<unsigned char>(b[9])) << 8);
    pos = 10;
  } else {
    if (b.size() < 12) return InvalidArgument(what + ": truncated .npy header");
    for (int i = 0; i < 4; ++i) header_len |= static_cast<size_t>(static_cast<unsigned char>(b[8 + i])) << (8 * i);
    pos = 12;
  }
  if (pos + header_len > b.size()) return InvalidArgument(what + ": truncated .npy header");
  NATMO_ASSIGN_OR_RETURN(Header h, ParseHeader(b.substr(pos, header_len), what));
  pos += header_len;
  NpyArray out;
  out.shape = h.shape;
  const size_t n = out.size();
  const std::string& d = h.descr;
  if (d.size() < 3) return InvalidArgument(what + ": dtype '" + d + "' is not one natmo reads");
  const char order = d[0], kind = d[1];
  size_t width = 0;
  for (size_t i = 2; i < d.size(); ++i) {
    if (d[i] < '0' || d[i] > '9' || width > 100000) return InvalidArgument(what + ": dtype '" + d + "' is not one natmo reads");
    width = width * 10 + static_cast<size_t>(d[i] - '0');
  }
  const std::string_view data = b.substr(pos);
  if (kind == 'f' && (width == 4 || width == 8) && (order == '<' || order == '>' || order == '=')) {
    if (n > (size_t{1} << 31) || data.size() < n * width)
      return InvalidArgument(fmt::format("{}: truncated: {} values of {} bytes need {} bytes, the array holds {}", what, n, width,
                                         n * width, data.size()));
    out.data_ = data.data();
    out.width_ = width;
    out.swap_ = order == '>';  // natmo runs on little-endian machines ('=' is native)
    out.fortran_ = h.fortran && out.shape.size() >= 2;
    return out;
  }
  if ((kind == 'U' || kind == 'S') && width > 0) {
    out.is_string = true;
    const size_t bytes_per = kind == 'U' ? 4 * width : width;
    if (n == 0) return out;
    if (data.size() < bytes_per) return InvalidArgument(what + ": truncated string array");
    for (size_t i = 0; i < width; ++i) {
      if (kind == 'S') {
        const char c = data[i];
        if (c == '\0') break;
        out.text += c;
      } else {
        uint32_t cp = 0;
        for (int k = 0; k < 4; ++k)
          cp |= static_cast<uint32_t>(static_cast<unsigned char>(data[i * 4 + (order == '>' ? 3 - k : k)])) << (8 * k);
        if (cp == 0) break;
        if (cp < 0x80) out.text += static_cast<char>(cp);
        else out.text += '?';  // names natmo needs are ASCII
      }
    }
    return out;
  }
  return InvalidArgument(fmt::format("{}: dtype '{}' is not one natmo reads (float32, float64, or a string; object "
                                     "arrays and pickles are refused)",
                                     what, d));
}

}  // namespace natmo
