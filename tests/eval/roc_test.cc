#include "core/eval/roc.h"

#include <gtest/gtest.h>

#include <cmath>

namespace natmo {
namespace {

TEST(RocTest, HandComputedCase) {
  // Sorted: 3 (natural), 2 (unnatural), 1 (natural), 0 (unnatural).
  // Pairs natural > unnatural: (3,2) (3,0) (1,0) of 4 -> AUC 0.75. At threshold 2 one
  // natural of two is accepted and one unnatural of two is accepted: EER 0.5.
  const auto r = ComputeRoc({3, 1, 2, 0}, {true, true, false, false});
  EXPECT_DOUBLE_EQ(r.auc, 0.75);
  EXPECT_DOUBLE_EQ(r.eer, 0.5);
  EXPECT_DOUBLE_EQ(r.eer_threshold, 2.0);
  ASSERT_EQ(r.curve.size(), 5u);
  EXPECT_DOUBLE_EQ(r.curve[1].true_positive_rate, 0.5);
  EXPECT_DOUBLE_EQ(r.curve[2].false_positive_rate, 0.5);
  EXPECT_DOUBLE_EQ(r.curve.back().true_positive_rate, 1.0);
  EXPECT_DOUBLE_EQ(r.curve.back().false_positive_rate, 1.0);
}

TEST(RocTest, PerfectReversedAndTied) {
  const auto perfect = ComputeRoc({5, 4, 1, 0}, {true, true, false, false});
  EXPECT_DOUBLE_EQ(perfect.auc, 1.0);
  EXPECT_DOUBLE_EQ(perfect.eer, 0.0);
  EXPECT_EQ(FractionCorrect({5, 4, 1, 0}, {true, true, false, false}, perfect.eer_threshold), 1.0);
  const auto reversed = ComputeRoc({0, 1, 4, 5}, {true, true, false, false});
  EXPECT_DOUBLE_EQ(reversed.auc, 0.0);
  EXPECT_DOUBLE_EQ(reversed.eer, 1.0);
  const auto tied = ComputeRoc({1, 1, 1}, {true, true, false});
  EXPECT_DOUBLE_EQ(tied.auc, 0.5);
  EXPECT_TRUE(std::isnan(ComputeRoc({1, 2}, {true, true}).auc));
}

TEST(RocTest, AucMatchesPairCountingOnALargerCase) {
  std::vector<double> s;
  std::vector<bool> l;
  for (int i = 0; i < 50; ++i) {
    s.push_back(std::sin(i * 1.7) + (i % 3 == 0 ? 0.8 : 0.0));
    l.push_back(i % 3 == 0);
  }
  double pairs = 0, good = 0;
  for (size_t i = 0; i < s.size(); ++i)
    for (size_t j = 0; j < s.size(); ++j)
      if (l[i] && !l[j]) {
        pairs += 1;
        good += s[i] > s[j] ? 1.0 : (s[i] == s[j] ? 0.5 : 0.0);
      }
  EXPECT_NEAR(ComputeRoc(s, l).auc, good / pairs, 1e-12);
}

TEST(RocTest, FractionCorrectCountsBothLabels) {
  EXPECT_DOUBLE_EQ(FractionCorrect({2, 0, 3, -1}, {true, true, false, false}, 1.0), 0.5);
}

}  // namespace
}  // namespace natmo
