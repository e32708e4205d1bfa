#include "core/eval/roc.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace natmo {

RocResult ComputeRoc(const std::vector<double>& scores, const std::vector<bool>& natural) {
  RocResult r;
  const size_t n = scores.size();
  size_t pos = 0;
  for (bool b : natural) pos += b;
  const size_t neg = n - pos;
  if (pos == 0 || neg == 0) {
    r.auc = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  std::vector<size_t> idx(n);
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return scores[a] > scores[b]; });
  // Walk thresholds from high to low; ties move together (a diagonal step).
  r.curve.push_back({std::numeric_limits<double>::infinity(), 0.0, 0.0});
  double tp = 0, fp = 0, auc = 0;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    double dtp = 0, dfp = 0;
    while (j < n && scores[idx[j]] == scores[idx[i]]) {
      (natural[idx[j]] ? dtp : dfp) += 1;
      ++j;
    }
    // Trapezoid in (FPR, TPR): counts pairs natural > unnatural, half for ties.
    auc += dfp * (tp + 0.5 * dtp);
    tp += dtp;
    fp += dfp;
    r.curve.push_back({scores[idx[i]], tp / pos, fp / neg});
    i = j;
  }
  r.auc = auc / (static_cast<double>(pos) * static_cast<double>(neg));
  // Equal error: where FPR crosses FNR = 1 - TPR, interpolated between curve points.
  r.eer = 1.0;
  r.eer_threshold = r.curve.back().threshold;
  for (size_t k = 1; k < r.curve.size(); ++k) {
    const auto& a = r.curve[k - 1];
    const auto& b = r.curve[k];
    const double da = a.false_positive_rate - (1 - a.true_positive_rate);
    const double db = b.false_positive_rate - (1 - b.true_positive_rate);
    if (da <= 0 && db >= 0) {
      const double t = (db - da) > 0 ? -da / (db - da) : 0.0;
      r.eer = a.false_positive_rate + t * (b.false_positive_rate - a.false_positive_rate);
      // The operating threshold: the score at the crossing point (finite side).
      r.eer_threshold = std::isfinite(a.threshold) && t < 0.5 ? a.threshold : b.threshold;
      break;
    }
  }
  return r;
}

double FractionCorrect(const std::vector<double>& scores, const std::vector<bool>& natural, double threshold) {
  if (scores.empty()) return std::numeric_limits<double>::quiet_NaN();
  size_t ok = 0;
  for (size_t i = 0; i < scores.size(); ++i) ok += ((scores[i] >= threshold) == natural[i]);
  return static_cast<double>(ok) / static_cast<double>(scores.size());
}

}  // namespace natmo
