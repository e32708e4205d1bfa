// A line-oriented tokenizer for the text motion formats. It tracks the line number
// so every parse error can name "file:line", copes with CRLF / CR / LF endings, and
// parses numbers strictly (the whole token, finite values only).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"

namespace natmo {

class TextScanner {
 public:
  // `source` names the input in errors (a path or "<request>"); `text` must outlive the scanner.
  TextScanner(std::string source, std::string_view text);

  // Advances to the next line; false at end of input. Blank lines are returned too.
  bool NextLine();
  // Current line without its terminator, and its 1-based number.
  std::string_view line() const { return line_; }
  int line_number() const { return line_number_; }
  // Splits the current line on spaces, tabs and commas-free whitespace.
  std::vector<std::string_view> Tokens() const;
  // The same into `out`, reusing its storage (the frame loops: no allocation per line).
  void Tokens(std::vector<std::string_view>* out) const;
  bool at_end() const { return pos_ >= text_.size(); }

  // "source:line: message" as an INVALID_ARGUMENT status.
  Status Error(std::string_view message) const;
  Status ErrorAt(int line, std::string_view message) const;
  const std::string& source() const { return source_; }

 private:
  std::string source_;
  std::string_view text_;
  size_t pos_ = 0;
  std::string_view line_;
  int line_number_ = 0;
};

// Strict number parsing: the whole token must be a finite number.
bool ParseDouble(std::string_view token, double* out);
// True for the spellings tools write for NaN and infinity ("nan", "-nan", "inf",
// "-Infinity", MSVC's "1.#QNAN", "-1.#IND", "1.#INF", "nan(ind)"), case-insensitive. Frame
// readers record such values (Motion::nonfinite) instead of refusing the file.
bool IsNonFiniteNumber(std::string_view token);
bool ParseInt(std::string_view token, long long* out);
// ASCII whitespace, as the C locale's isspace, without its call (a parser's hot loop).
inline bool IsAsciiSpace(char c) { return c == ' ' || (c >= '\t' && c <= '\r'); }
// Splits on ASCII whitespace.
std::vector<std::string_view> SplitWhitespace(std::string_view s);
void SplitWhitespace(std::string_view s, std::vector<std::string_view>* out);
std::string_view Trim(std::string_view s);
std::string ToLower(std::string_view s);

}  // namespace natmo
