#include "core/common/text_scanner.h"

#include <gtest/gtest.h>

namespace natmo {
namespace {

TEST(TextScannerTest, CountsLinesAcrossCrLfCrAndLf) {
  TextScanner s("f", "a\r\nb\rc\nd");
  std::vector<std::string> lines;
  std::vector<int> numbers;
  while (s.NextLine()) {
    lines.emplace_back(s.line());
    numbers.push_back(s.line_number());
  }
  EXPECT_EQ(lines, (std::vector<std::string>{"a", "b", "c", "d"}));
  EXPECT_EQ(numbers, (std::vector<int>{1, 2, 3, 4}));
}

TEST(TextScannerTest, ErrorNamesSourceAndLine) {
  TextScanner s("clip.bvh", "x\ny\n");
  s.NextLine();
  s.NextLine();
  const Status st = s.Error("bad");
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "clip.bvh:2: bad");
}

TEST(TextScannerTest, StrictNumbers) {
  double v;
  EXPECT_TRUE(ParseDouble("1.5e-3", &v));
  EXPECT_DOUBLE_EQ(v, 1.5e-3);
  EXPECT_TRUE(ParseDouble("+2", &v));
  EXPECT_TRUE(ParseDouble("-7.62852e-016", &v));
  EXPECT_FALSE(ParseDouble("nan", &v));
  EXPECT_FALSE(ParseDouble("inf", &v));
  EXPECT_FALSE(ParseDouble("-inf", &v));
  EXPECT_FALSE(ParseDouble("1.0x", &v));
  EXPECT_FALSE(ParseDouble("", &v));
  EXPECT_FALSE(ParseDouble("1e999", &v));
  long long i;
  EXPECT_TRUE(ParseInt("42", &i));
  EXPECT_FALSE(ParseInt("4.2", &i));
}

}  // namespace
}  // namespace natmo
