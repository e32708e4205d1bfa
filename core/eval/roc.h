// ROC analysis for naturalness scores (§4): "natural" is the positive class and a higher
// score means more natural. A false positive is an unnatural clip classified natural.
#pragma once

#include <string>
#include <vector>

namespace natmo {

struct RocPoint {
  double threshold;            // classify natural when score >= threshold
  double true_positive_rate;   // natural clips classified natural
  double false_positive_rate;  // unnatural clips classified natural
};

struct RocResult {
  std::vector<RocPoint> curve;  // from (0,0) to (1,1), thresholds decreasing
  double auc = 0.0;             // P(score(natural) > score(unnatural)), ties count 1/2
  double eer = 0.0;             // equal error rate: FPR == 1 - TPR
  double eer_threshold = 0.0;   // threshold at the equal-error point
};

// `natural[i]` is the label of scores[i]. Needs at least one clip of each label;
// otherwise returns an empty curve with auc = NaN.
RocResult ComputeRoc(const std::vector<double>& scores, const std::vector<bool>& natural);

// Fraction of clips classified correctly at `threshold` (natural iff score >= threshold).
double FractionCorrect(const std::vector<double>& scores, const std::vector<bool>& natural, double threshold);

}  // namespace natmo
