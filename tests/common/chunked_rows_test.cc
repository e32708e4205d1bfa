// ChunkedRows (core/common/chunked_rows.h): rows appended across chunk boundaries read back
// where they were written, and never move while more are appended.
#include "core/common/chunked_rows.h"

#include <gtest/gtest.h>

namespace natmo {
namespace {

TEST(ChunkedRowsTest, RowsReadBackAcrossChunksAndNeverMove) {
  ChunkedRows<double> rows(3, 4);  // 4 rows per chunk: 10 rows span 3 chunks
  EXPECT_EQ(rows.rows(), 0u);
  EXPECT_TRUE(rows.Contiguous().empty());
  std::vector<const double*> where;
  for (int r = 0; r < 10; ++r) {
    double* p = rows.Append();
    for (int c = 0; c < 3; ++c) p[c] = 10 * r + c;
    where.push_back(p);
  }
  EXPECT_EQ(rows.rows(), 10u);
  EXPECT_EQ(rows.width(), 3u);
  for (int r = 0; r < 10; ++r) {
    EXPECT_EQ(rows.row(r), where[r]);  // appending moved nothing
    for (int c = 0; c < 3; ++c) EXPECT_EQ(rows.row(r)[c], 10 * r + c);
  }
  const std::vector<double> all = rows.Contiguous();
  ASSERT_EQ(all.size(), 30u);
  for (int i = 0; i < 30; ++i) EXPECT_EQ(all[i], 10 * (i / 3) + i % 3);
}

}  // namespace
}  // namespace natmo
