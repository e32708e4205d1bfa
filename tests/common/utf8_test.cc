#include "core/common/utf8.h"

#include <gtest/gtest.h>

namespace natmo {
namespace {

TEST(Utf8Test, ValidTextIsUnchanged) {
  for (const std::string s : {"", "Hips", "H\xc3\xbc" "fte", "\xe2\x82\xac", "\xf0\x9f\x98\x80", "\x7f"}) {
    EXPECT_TRUE(IsValidUtf8(s)) << s;
    EXPECT_EQ(AsUtf8(s), s);
  }
}

TEST(Utf8Test, InvalidBytesAreReadAsLatin1) {
  EXPECT_FALSE(IsValidUtf8("H\xfc" "fte"));
  EXPECT_EQ(AsUtf8("H\xfc" "fte"), "H\xc3\xbc" "fte");
  EXPECT_EQ(AsUtf8("\xe9t\xe9"), "\xc3\xa9t\xc3\xa9");
  // Each malformed form: overlong, surrogate, past U+10FFFF, truncated, stray continuation.
  for (const std::string bad : {"\xc0\xaf", "\xe0\x80\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xe2\x82", "\x80", "\xff"}) {
    EXPECT_FALSE(IsValidUtf8(bad)) << bad.size();
    const std::string fixed = AsUtf8(bad);
    EXPECT_TRUE(IsValidUtf8(fixed));
    EXPECT_EQ(fixed.size(), 2 * bad.size());  // every byte became one 2-byte code point
  }
  // Valid sequences around an invalid byte survive intact.
  EXPECT_EQ(AsUtf8("\xe2\x82\xac\xa4\xe2\x82\xac"), "\xe2\x82\xac\xc2\xa4\xe2\x82\xac");
}

}  // namespace
}  // namespace natmo
