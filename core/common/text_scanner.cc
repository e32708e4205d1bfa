#include "core/common/text_scanner.h"

#include <cctype>
#include <charconv>
#include <cmath>

namespace natmo {

TextScanner::TextScanner(std::string source, std::string_view text)
    : source_(std::move(source)), text_(text) {
  // Skip a UTF-8 byte-order mark; some exporters write one.
  if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;
}

bool TextScanner::NextLine() {
  if (pos_ >= text_.size()) return false;
  size_t end = pos_;
  while (end < text_.size() && text_[end] != '\n' && text_[end] != '\r') ++end;
  line_ = text_.substr(pos_, end - pos_);
  ++line_number_;
  if (end < text_.size()) {
    // CRLF counts as one terminator; a lone CR (old Mac files) as one too.
    if (text_[end] == '\r' && end + 1 < text_.size() && text_[end + 1] == '\n') ++end;
    ++end;
  }
  pos_ = end;
  return true;
}

std::vector<std::string_view> TextScanner::Tokens() const { return SplitWhitespace(line_); }
void TextScanner::Tokens(std::vector<std::string_view>* out) const { SplitWhitespace(line_, out); }

Status TextScanner::Error(std::string_view message) const { return ErrorAt(line_number_, message); }

Status TextScanner::ErrorAt(int line, std::string_view message) const {
  return InvalidArgument(source_ + ":" + std::to_string(line) + ": " + std::string(message));
}

bool ParseDouble(std::string_view token, double* out) {
  if (token.empty()) return false;
  if (token.front() == '+') token.remove_prefix(1);
  const char* first = token.data();
  const char* last = token.data() + token.size();
  auto [ptr, ec] = std::from_chars(first, last, *out, std::chars_format::general);
  return ec == std::errc() && ptr == last && std::isfinite(*out);
}

bool IsNonFiniteNumber(std::string_view token) {
  std::string t = ToLower(token);
  if (!t.empty() && (t[0] == '+' || t[0] == '-')) t.erase(0, 1);
  static const char* const kSpellings[] = {"nan", "inf", "infinity", "nan(ind)", "nan(snan)", "1.#qnan", "1.#ind",
                                           "1.#inf", "1.#snan", "#nan", "#inf"};
  for (const char* k : kSpellings)
    if (t == k) return true;
  // "nan(0x7ff8...)" and other payloads.
  return t.rfind("nan(", 0) == 0 && t.back() == ')';
}

bool ParseInt(std::string_view token, long long* out) {
  if (token.empty()) return false;
  auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), *out);
  return ec == std::errc() && ptr == token.data() + token.size();
}

void SplitWhitespace(std::string_view s, std::vector<std::string_view>* out) {
  out->clear();
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && IsAsciiSpace(s[i])) ++i;
    size_t j = i;
    while (j < s.size() && !IsAsciiSpace(s[j])) ++j;
    if (j > i) out->push_back(s.substr(i, j - i));
    i = j;
  }
}

std::vector<std::string_view> SplitWhitespace(std::string_view s) {
  std::vector<std::string_view> out;
  SplitWhitespace(s, &out);
  return out;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsAsciiSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsAsciiSpace(s.back())) s.remove_suffix(1);
  return s;
}

std::string ToLower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace natmo
