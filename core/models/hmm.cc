#include "core/models/hmm.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>

#if defined(__AVX__)
#include <immintrin.h>
#endif

#include "core/common/clamped_exp.h"
#include "core/common/scratch.h"
#include "core/models/gaussian.h"
#include "core/models/param_checks.h"

namespace natmo {

Status HmmParams::Validate() const {
  const auto k = initial.size();
  if (k == 0 || transition.rows() != k || transition.cols() != k || means.rows() != k || variances.rows() != k ||
      variances.cols() != means.cols() || means.cols() == 0)
    return DataLoss("HMM parameters have inconsistent sizes");
  if (!initial.allFinite() || !transition.allFinite() || !means.allFinite() || !variances.allFinite())
    return DataLoss("HMM parameters hold non-finite numbers");
  if ((initial.array() < 0).any() || std::abs(initial.sum() - 1.0) > 1e-6)
    return DataLoss("HMM initial distribution does not sum to 1");
  if ((transition.array() < 0).any() || ((transition.rowwise().sum().array() - 1.0).abs() > 1e-6).any())
    return DataLoss("HMM transition rows do not sum to 1");
  if ((variances.array() <= 0).any()) return DataLoss("HMM variance is not positive");
  NATMO_RETURN_IF_ERROR(CheckMagnitudes(means, "HMM mean"));
  return CheckVariances(variances, "HMM variance");
}

HmmModel::HmmModel(HmmParams p) : p_(std::move(p)) {
  transition_t_ = p_.transition.transpose();
  log_transition_ = p_.transition.array().max(1e-300).log();
  log_initial_ = p_.initial.array().max(1e-300).log();
  const Eigen::MatrixXd inv_var = p_.variances.cwiseInverse();
  const Eigen::VectorXd log_norm =
      -0.5 * (p_.variances.array().log().rowwise().sum() + static_cast<double>(dims()) * kLog2Pi);
  // Scoring vectors are padded to whole SIMD packets (8 floats) with zero-probability
  // states: the matrix-vector product then has no scalar tail.
  const Eigen::Index k = p_.num_states(), padded = (k + 7) / 8 * 8;
  transition_t_f_ = Eigen::MatrixXf::Zero(padded, padded);
  transition_t_f_.topLeftCorner(k, k) = transition_t_.cast<float>();
  initial_f_ = Eigen::VectorXf::Zero(padded);
  initial_f_.head(k) = p_.initial.cast<float>();
  transition_f_ = p_.transition.cast<float>();
  BuildSparseTransition();
  // The stationary distribution: pi (A - I) = 0 with sum(pi) = 1, one LU (the trainer's
  // floored transitions make the chain ergodic, so it is unique); rounding's negatives to 0.
  {
    Eigen::MatrixXd m = p_.transition.transpose() - Eigen::MatrixXd::Identity(k, k);
    m.row(k - 1).setOnes();
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(k);
    rhs[k - 1] = 1.0;
    stationary_ = m.partialPivLu().solve(rhs).cwiseMax(0.0);
    const double total = stationary_.sum();
    if (std::isfinite(total) && total > 0) stationary_ /= total;
    else stationary_ = Eigen::VectorXd::Constant(k, 1.0 / static_cast<double>(k));
    stationary_f_ = Eigen::VectorXf::Zero(padded);
    stationary_f_.head(k) = stationary_.cast<float>();
    log_stationary_ = stationary_.array().max(1e-300).log();
  }
  // log N(x; mu_k, diag var_k) = const_k + lin_k . x + quad_k . x^2
  const Eigen::MatrixXd quad = -0.5 * inv_var;
  const Eigen::MatrixXd lin = p_.means.cwiseProduct(inv_var);
  const Eigen::VectorXd constant = log_norm - 0.5 * p_.means.cwiseAbs2().cwiseProduct(inv_var).rowwise().sum();
  emit_k_.resize(k, 2 * dims() + 1);
  emit_k_ << quad, lin, constant;
  emit_t_ = emit_k_.transpose();
}

void HmmModel::BuildSparseTransition() {
  const Eigen::Index k = p_.num_states();
  const Eigen::VectorXd floor = p_.transition.rowwise().minCoeff();
  floor_f_ = floor.cast<float>();
  sparse_start_.assign(1, 0);
  sparse_from_.clear();
  sparse_value_.clear();
  for (Eigen::Index i = 0; i < k; ++i) {
    for (Eigen::Index j = 0; j < k; ++j) {
      // Entries within rounding of their row's floor are the floor (the trainer set them).
      const double above = p_.transition(j, i) - floor[j];
      if (above <= 1e-6 * floor[j]) continue;
      sparse_from_.push_back(static_cast<int>(j));
      sparse_value_.push_back(static_cast<float>(above));
    }
    sparse_start_.push_back(static_cast<int>(sparse_from_.size()));
  }
  // SELL-8 from the CSR. Sorting the states by their number of entries halves the
  // slots of the embedded model's 180-state member (216 -> 100, against 91 entries' worth).
  const Eigen::Index slices = (k + 7) / 8;
  sell_state_.resize(static_cast<size_t>(8 * slices));
  for (size_t i = 0; i < sell_state_.size(); ++i) sell_state_[i] = static_cast<int>(i);
  auto entries = [&](int i) { return i < k ? sparse_start_[i + 1] - sparse_start_[i] : 0; };
  std::stable_sort(sell_state_.begin(), sell_state_.end(), [&](int a, int b) { return entries(a) > entries(b); });
  sell_start_.assign(1, 0);
  sell_from_.clear();
  sell_value_.clear();
  for (Eigen::Index s = 0; s < slices; ++s) {
    const int* lanes = sell_state_.data() + 8 * s;
    int width = 0;
    for (int l = 0; l < 8; ++l) width = std::max(width, entries(lanes[l]));
    for (int e = 0; e < width; ++e) {
      for (int l = 0; l < 8; ++l) {
        const bool has = e < entries(lanes[l]);
        sell_from_.push_back(has ? sparse_from_[sparse_start_[lanes[l]] + e] : 0);
        sell_value_.push_back(has ? sparse_value_[sparse_start_[lanes[l]] + e] : 0.0f);  // 0 * alpha_0 adds nothing
      }
    }
    sell_start_.push_back(static_cast<int>(sell_from_.size()));
  }
  // Measured (natmo_bench, in turn): a gathered slot (8 products) costs ~10 cycles, a
  // dense packet multiply-add ~0.5, so the step gathers when its slots are fewer than a
  // twentieth of the dense product's packets: the embedded model's 180-state member (100
  // slots against 4,140 packets; the dense product was 3x its time) and the benchmark's
  // one-iteration 180-state HMM (198 slots: BM_HmmForward/180/34 +40%). Never at 64
  // padded states, whose fused kernel (FilterOf64Rows) beats the gathers and the filter's
  // separate passes even at 17 slots (the synthetic ensemble's chains:
  // BM_HmmEnsembleOffline/0 118 k frames/s against 104 k). A batch adds whole columns of
  // streams, which pays off at the 60-state members' ~15% density.
  const double dense_packets = static_cast<double>(k) * static_cast<double>(slices);
  sparse_step_ = 8 * slices != 64 && kGatherSlotCost * static_cast<double>(sell_from_.size() / 8) < dense_packets;
  const double density = static_cast<double>(sparse_from_.size()) / static_cast<double>(k * k);
  sparse_batch_ = density < kSparseBatchDensity;
}

namespace {
bool UsableNormalizer(double c) { return c > 1e-30 && std::isfinite(c); }

// One frame of the scoring recursion at 64 (padded) states, in registers: the result's 8
// packets of A^T x accumulate across all the columns of `a` (A^T, 64 x 64, column-major),
// are multiplied by the relative emissions `b`, summed, and stored normalized into `out`
// if the sum is usable (else `out` is left alone). Returns the sum. Measured in turn
// against Eigen's general matrix-vector product followed by the filter's passes over
// memory: BM_HmmForward/60/8 +4-18% (the product with its sums in registers), then
// BM_HmmStreamingStep +10% more with the filter folded in (offline: within noise).
// Only the first `k` columns are summed: the padding states' x is 0.
double FilterOf64Rows(const float* a, const float* x, Eigen::Index k, const float* b, float* out) {
  using Packet = Eigen::Array<float, 8, 1>;
  using Map = Eigen::Map<const Packet>;
  Packet a0 = Packet::Zero(), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0;
  for (Eigen::Index j = 0; j < k; ++j) {
    const float s = x[j];
    const float* col = a + j * 64;
    a0 += s * Map(col);
    a1 += s * Map(col + 8);
    a2 += s * Map(col + 16);
    a3 += s * Map(col + 24);
    a4 += s * Map(col + 32);
    a5 += s * Map(col + 40);
    a6 += s * Map(col + 48);
    a7 += s * Map(col + 56);
  }
  a0 *= Map(b);
  a1 *= Map(b + 8);
  a2 *= Map(b + 16);
  a3 *= Map(b + 24);
  a4 *= Map(b + 32);
  a5 *= Map(b + 40);
  a6 *= Map(b + 48);
  a7 *= Map(b + 56);
  const double c = (((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))).sum();
  if (!UsableNormalizer(c)) return c;
  const float inv = static_cast<float>(1.0 / c);
  Eigen::Map<Packet>(out + 0) = a0 * inv;
  Eigen::Map<Packet>(out + 8) = a1 * inv;
  Eigen::Map<Packet>(out + 16) = a2 * inv;
  Eigen::Map<Packet>(out + 24) = a3 * inv;
  Eigen::Map<Packet>(out + 32) = a4 * inv;
  Eigen::Map<Packet>(out + 40) = a5 * inv;
  Eigen::Map<Packet>(out + 48) = a6 * inv;
  Eigen::Map<Packet>(out + 56) = a7 * inv;
  return c;
}
}  // namespace

void HmmModel::Predict(const Eigen::VectorXf& alpha_prev, Eigen::VectorXf* out) const {
  if (!sparse_step_) {
    out->noalias() = transition_t_f_ * alpha_prev;
    return;
  }
  const Eigen::Index k = p_.num_states();
  const float g = floor_f_.dot(alpha_prev.head(k));
#if defined(__AVX2__) && defined(__FMA__)
  // Eight next states at a time, each lane summing its column's entries in CSR order.
  // Measured (natmo_bench, in turn): the one-lane loop over the CSR was 12% of the
  // embedded ensemble's offline time, for its one 180-state member.
  const __m256 floor_mass = _mm256_set1_ps(g);
  for (size_t s = 0; s + 1 < sell_start_.size(); ++s) {
    __m256 acc = floor_mass;
    for (int e = sell_start_[s]; e < sell_start_[s + 1]; e += 8) {
      const __m256i from = _mm256_load_si256(reinterpret_cast<const __m256i*>(sell_from_.data() + e));
      acc = _mm256_fmadd_ps(_mm256_load_ps(sell_value_.data() + e), _mm256_i32gather_ps(alpha_prev.data(), from, 4), acc);
    }
    alignas(32) float lanes[8];
    _mm256_store_ps(lanes, acc);
    const int* state = sell_state_.data() + 8 * s;
    for (int l = 0; l < 8; ++l) (*out)[state[l]] = lanes[l];
  }
  out->tail(out->size() - k).setZero();  // padding
#else
  out->tail(out->size() - k).setZero();  // padding
  for (Eigen::Index i = 0; i < k; ++i) {
    float acc = g;
    for (int e = sparse_start_[i]; e < sparse_start_[i + 1]; ++e) acc += sparse_value_[e] * alpha_prev[sparse_from_[e]];
    (*out)[i] = acc;
  }
#endif
}

int64_t HmmModel::num_parameters() const {
  const int64_t k = p_.num_states(), d = dims();
  return (k - 1) + k * (k - 1) + 2 * k * d;
}

namespace {
// The emission product's right operand, a row per frame of x (T x d): [x^2 x 1] (T x 2d+1).
void FillEmissionTerms(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Ref<Eigen::MatrixXd> terms) {
  const Eigen::Index d = x.cols();
  terms.leftCols(d) = x.cwiseAbs2();
  terms.middleCols(d, d) = x;
  terms.col(2 * d).setOnes();
}
}  // namespace

void HmmModel::LogEmissions(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::MatrixXd* out) const {
  // K x T = [-0.5 inv_var, mu .* inv_var, log_norm - 0.5 sum mu^2 inv_var] [x^2 x 1]^T:
  // one product, whose output is written once (three terms cost three passes over it).
  const Eigen::Index d = dims();
  Eigen::MatrixXd terms(x.rows(), 2 * d + 1);
  FillEmissionTerms(x, terms);
  // emit_t_'s transpose, not emit_k_ (the same numbers): the product's blocks, and so its
  // sums' order, follow the operand's storage, and the default model's calibration scores
  // were computed this way (default_model_reproducible).
  out->noalias() = emit_t_.transpose() * terms.transpose();
}

void HmmModel::LogEmissionsRow(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* terms,
                               Eigen::VectorXd* out) const {
  // LogEmissions' one product, for one frame: [quad lin const] (K x 2d+1) [x^2 x 1].
  const Eigen::Index d = dims();
  terms->head(d) = x.cwiseAbs2();
  terms->segment(d, d) = x;
  (*terms)[2 * d] = 1.0;
  out->noalias() = emit_k_ * *terms;
}

double HmmModel::ScoreStep(const Eigen::VectorXf* alpha_prev, const Eigen::Ref<const Eigen::VectorXd>& log_b,
                           Eigen::VectorXf* alpha, Eigen::VectorXf* b, Eigen::VectorXd* scratch, double* gain) const {
  const double m = log_b.maxCoeff();
  if (!std::isfinite(m)) {
    *alpha = alpha_prev ? *alpha_prev : initial_f_;
    if (gain) *gain = 0.0;
    return -std::numeric_limits<double>::infinity();
  }
  // Relative emissions in (0, 1]: float's exp (8 lanes) is as exact as the float recursion.
  // The difference in double, cast, then ClampedExp over the whole padded vector, as
  // LogLikelihood's block pass computes them; the clamp keeps exp away from float's
  // denormals (e^-80 ~ 2e-35 ~ 0).
  const Eigen::Index k = log_b.size();
  b->head(k) = (log_b.array() - m).cast<float>();
  ClampedExp(b->data(), b->data(), b->size());
  b->tail(b->size() - k).setZero();
  const double lc = FilterRelative(alpha_prev, b->data(), m, log_b, alpha, scratch);
  if (gain) *gain = GainOf(lc, m, b->dot(stationary_f_), log_b);
  return lc;
}

double HmmModel::FilterRelative(const Eigen::VectorXf* alpha_prev, const float* b, double m,
                                const Eigen::Ref<const Eigen::VectorXd>& log_b, Eigen::VectorXf* alpha,
                                Eigen::VectorXd* scratch) const {
  const Eigen::Index k = log_b.size(), padded = initial_f_.size();
  double c = 0.0;
  if (alpha_prev && !sparse_step_ && padded == 64) {
    c = FilterOf64Rows(transition_t_f_.data(), alpha_prev->data(), k, b, alpha->data());
  } else {
    if (alpha_prev) Predict(*alpha_prev, alpha);
    else *alpha = initial_f_;
    alpha->array() *= Eigen::Map<const Eigen::ArrayXf>(b, padded);
    c = alpha->sum();
    if (UsableNormalizer(c)) *alpha *= static_cast<float>(1.0 / c);
  }
  if (UsableNormalizer(c)) return std::log(c) + m;
  // Underflow in float (the likely states are nearly unreachable): this step in double,
  // falling back to log space if double underflows too.
  Eigen::VectorXd prev_d, next_d(k);
  if (alpha_prev) prev_d = alpha_prev->head(k).cast<double>();
  double mx = 0.0;
  const double lc = ForwardStep(alpha_prev ? &prev_d : nullptr, log_b, next_d, scratch, &mx);
  alpha->setZero();
  alpha->head(k) = next_d.cast<float>();
  return lc;
}

double HmmModel::ForwardStep(const Eigen::VectorXd* alpha_prev, const Eigen::Ref<const Eigen::VectorXd>& log_b,
                             Eigen::Ref<Eigen::VectorXd> alpha, Eigen::VectorXd* scratch, double* max_log_b) const {
  const double m = log_b.maxCoeff();
  *max_log_b = m;
  if (!std::isfinite(m)) return -std::numeric_limits<double>::infinity();
  if (alpha_prev) alpha.noalias() = transition_t_ * *alpha_prev;
  else alpha = p_.initial;
  alpha.array() *= (log_b.array() - m).exp();
  const double c = alpha.sum();
  if (c > 1e-280 && std::isfinite(c)) {
    alpha /= c;
    return std::log(c) + m;
  }
  // Underflow (the likely states are nearly unreachable): redo this step in log space.
  scratch->resize(alpha.size());
  for (Eigen::Index k = 0; k < alpha.size(); ++k) {
    if (alpha_prev) {
      double best = -std::numeric_limits<double>::infinity(), acc = 0.0;
      for (Eigen::Index j = 0; j < alpha.size(); ++j) {
        const double v = std::log(std::max((*alpha_prev)[j], 1e-300)) + log_transition_(j, k);
        if (v > best) {
          acc = acc * std::exp(best - v) + 1.0;
          best = v;
        } else {
          acc += std::exp(v - best);
        }
      }
      (*scratch)[k] = best + std::log(acc) + log_b[k];
    } else {
      (*scratch)[k] = log_initial_[k] + log_b[k];
    }
  }
  const double lc = LogSumExp(*scratch);
  alpha = ((*scratch).array() - lc).exp();
  return lc;
}

double HmmModel::Forward(const Eigen::MatrixXd& log_b, Eigen::MatrixXd* alpha, Eigen::VectorXd* log_c,
                         Eigen::MatrixXd* scaled_b, Eigen::VectorXd* log_scale) const {
  const Eigen::Index k = log_b.rows(), t_len = log_b.cols();
  alpha->resize(k, t_len);
  log_c->resize(t_len);
  if (log_scale) log_scale->resize(t_len);
  Eigen::VectorXd prev(k), scratch(k);
  double total = 0.0, m = 0.0;
  for (Eigen::Index t = 0; t < t_len; ++t) {
    (*log_c)[t] = ForwardStep(t == 0 ? nullptr : &prev, log_b.col(t), alpha->col(t), &scratch, &m);
    if (log_scale) (*log_scale)[t] = m;
    total += (*log_c)[t];
    prev = alpha->col(t);
  }
  if (scaled_b) {
    const Eigen::RowVectorXd mx = log_b.colwise().maxCoeff();
    *scaled_b = (log_b.rowwise() - mx).array().exp();
  }
  return total;
}

double HmmModel::GainOf(double ll, double m, double stationary_dot, const Eigen::Ref<const Eigen::VectorXd>& log_b) const {
  if (!std::isfinite(m)) return 0.0;
  return ll - m - (UsableNormalizer(stationary_dot) ? std::log(stationary_dot) : LogSumExp(log_b + log_stationary_) - m);
}

double HmmModel::LogLikelihood(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame) const {
  return LogLikelihoodAndGain(x, per_frame, nullptr);
}

double HmmModel::LogLikelihoodAndGain(const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::VectorXd* per_frame,
                                      Eigen::VectorXd* gain) const {
  const Eigen::Index k = p_.num_states(), t_len = x.rows(), padded = initial_f_.size();
  per_frame->resize(t_len);
  if (gain) gain->resize(t_len);
  Eigen::VectorXf alpha(padded), next(padded), b = Eigen::VectorXf::Zero(padded);
  Eigen::VectorXd scratch(k), max_log_b;
  Eigen::MatrixXd log_b;
  Eigen::MatrixXf rel_b;
  Eigen::VectorXf stationary_dots;
  // Emissions by GEMM in blocks of frames (bounded scratch for long clips), and their
  // relative values exp(log_b - max) for the whole block in one vectorized pass (per
  // frame on a short vector, that work cost as much as a 60-state member's transitions).
  // The values are ScoreStep's, lane for lane; so is the recursion (FilterRelative).
  constexpr Eigen::Index kBlock = 256;
  double total = 0.0;
  for (Eigen::Index t0 = 0; t0 < t_len; t0 += kBlock) {
    const Eigen::Index n = std::min(kBlock, t_len - t0);
    LogEmissions(x.middleRows(t0, n), &log_b);
    max_log_b = log_b.colwise().maxCoeff().transpose();
    rel_b.resize(padded, n);
    rel_b.topRows(k) = (log_b.rowwise() - max_log_b.transpose()).cast<float>();
    rel_b.bottomRows(padded - k).setZero();  // defined values for exp to read
    ClampedExp(rel_b.data(), rel_b.data(), rel_b.size());
    rel_b.bottomRows(padded - k).setZero();  // the padding states: probability 0
    // The gains' stationary mixtures for the whole block in one product.
    if (gain) stationary_dots.noalias() = rel_b.transpose() * stationary_f_;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::VectorXf* prev = t0 + i == 0 ? nullptr : &alpha;
      const double m = max_log_b[i];
      const double lc = std::isfinite(m) ? FilterRelative(prev, rel_b.col(i).data(), m, log_b.col(i), &next, &scratch)
                                         : ScoreStep(prev, log_b.col(i), &next, &b, &scratch);
      (*per_frame)[t0 + i] = lc;
      if (gain) (*gain)[t0 + i] = GainOf(lc, m, stationary_dots[i], log_b.col(i));
      total += lc;
      std::swap(alpha, next);
    }
  }
  return total;
}

namespace {
struct HmmStream final : StreamState {
  // StepBatch's gather reads these two, together at the object's start.
  bool started = false;
  Eigen::VectorXf alpha;  // the filter, padded (the padding stays 0)
  double gain = 0.0;      // the last frame's dynamics gain
  // What one stream's own step needs besides (Step, or StepBatch's fallback for a frame
  // whose emissions underflow), made on first use. A daemon's streams step in batches:
  // made up front, these ~1.5 KB would have spread the filters StepBatch gathers over
  // five times the memory and pages (1,000 streams x 26 members).
  struct Buffers {
    Eigen::VectorXf next, b;
    Eigen::VectorXd log_b, scratch, terms;
  };
  std::unique_ptr<Buffers> buffers;
  Buffers& Own(Eigen::Index padded, Eigen::Index k, Eigen::Index d) {
    if (!buffers) {
      buffers = std::make_unique<Buffers>();
      buffers->next = Eigen::VectorXf::Zero(padded);
      buffers->b = Eigen::VectorXf::Zero(padded);
      buffers->log_b.resize(k);
      buffers->scratch.resize(k);
      buffers->terms.resize(2 * d + 1);
    }
    return *buffers;
  }
};
}  // namespace

std::unique_ptr<StreamState> HmmModel::NewStream() const {
  auto s = std::make_unique<HmmStream>();
  s->alpha = Eigen::VectorXf::Zero(initial_f_.size());
  return s;
}

double HmmModel::Step(StreamState* state, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  auto* s = static_cast<HmmStream*>(state);
  auto& w = s->Own(initial_f_.size(), p_.num_states(), dims());
  LogEmissionsRow(x, &w.terms, &w.log_b);
  const double lc = ScoreStep(s->started ? &s->alpha : nullptr, w.log_b, &w.next, &w.b, &w.scratch, &s->gain);
  std::swap(s->alpha, w.next);
  s->started = true;
  return lc;
}

double HmmModel::LastGain(const StreamState& state) const { return static_cast<const HmmStream&>(state).gain; }

namespace {
// One next state's sparse part of the transitions: the previous states `from[0..n)` with
// their values above the floor.
struct SparseColumn {
  const int* from;
  const float* value;
  int n;
};

// to[0 .. 8P) = base + sum_e value_e * prev[from_e * rows + (0 .. 8P)]: P packets of
// streams, each an independent sum in a register, so one entry's index and value serve P
// multiply-adds (one packet at a time, the loop waited on each add's latency).
// Measured (BM_HmmEnsembleManyStreams/250/250/1, in turn): +5-9% frames/s; no change
// at 8 streams a batch.
template <int P>
void AddSparseColumn(const SparseColumn& col, const float* prev, Eigen::Index rows, const float* base, float* to) {
  using Packet = Eigen::Array<float, 8, 1>;
  Packet acc[P];
  for (int q = 0; q < P; ++q) acc[q] = Eigen::Map<const Packet>(base + 8 * q);
  for (int e = 0; e < col.n; ++e) {
    const float v = col.value[e];
    const float* src = prev + static_cast<Eigen::Index>(col.from[e]) * rows;
    for (int q = 0; q < P; ++q) acc[q] += v * Eigen::Map<const Packet>(src + 8 * q);
  }
  for (int q = 0; q < P; ++q) Eigen::Map<Packet>(to + 8 * q) = acc[q];
}

// dst[a * dst_stride + b] = src[b * src_stride + a] for a, b < 8: one 8 x 8 block of
// floats between StepBatch's layouts (a stream's filter is a column of states, the batch
// steps packets of 8 streams per state). Element by element, these copies had been an
// eighth of StepBatch's time; with AVX the block goes through registers (exact: no
// arithmetic, the same bits).
inline void Transpose8x8(const float* src, Eigen::Index src_stride, float* dst, Eigen::Index dst_stride) {
#if defined(__AVX__)
  __m256 r[8], t[8];
  for (int b = 0; b < 8; ++b) r[b] = _mm256_loadu_ps(src + b * src_stride);
  for (int b = 0; b < 8; b += 2) {
    t[b] = _mm256_unpacklo_ps(r[b], r[b + 1]);
    t[b + 1] = _mm256_unpackhi_ps(r[b], r[b + 1]);
  }
  // Pairs of rows interleaved; now groups of four (within each 128-bit half).
  for (int g = 0; g < 8; g += 4) {
    r[g] = _mm256_shuffle_ps(t[g], t[g + 2], _MM_SHUFFLE(1, 0, 1, 0));
    r[g + 1] = _mm256_shuffle_ps(t[g], t[g + 2], _MM_SHUFFLE(3, 2, 3, 2));
    r[g + 2] = _mm256_shuffle_ps(t[g + 1], t[g + 3], _MM_SHUFFLE(1, 0, 1, 0));
    r[g + 3] = _mm256_shuffle_ps(t[g + 1], t[g + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  // Halves: output a < 4 takes the low halves of rows 0-3 and 4-7, a >= 4 the high ones.
  for (int a = 0; a < 4; ++a) {
    _mm256_storeu_ps(dst + a * dst_stride, _mm256_permute2f128_ps(r[a], r[a + 4], 0x20));
    _mm256_storeu_ps(dst + (a + 4) * dst_stride, _mm256_permute2f128_ps(r[a], r[a + 4], 0x31));
  }
#else
  for (int a = 0; a < 8; ++a)
    for (int b = 0; b < 8; ++b) dst[a * dst_stride + b] = src[b * src_stride + a];
#endif
}

// dst[a * dst_stride + b] = src[b * src_stride + a] for a < na, b < nb: 8 x 8 blocks by
// Transpose8x8, the edges element by element.
void Transpose(const float* src, Eigen::Index src_stride, float* dst, Eigen::Index dst_stride, Eigen::Index na,
               Eigen::Index nb) {
  Eigen::Index a0 = 0;
  for (; a0 + 8 <= na; a0 += 8) {
    Eigen::Index b0 = 0;
    for (; b0 + 8 <= nb; b0 += 8) Transpose8x8(src + b0 * src_stride + a0, src_stride, dst + a0 * dst_stride + b0, dst_stride);
    for (Eigen::Index a = a0; a < a0 + 8; ++a)
      for (Eigen::Index b = b0; b < nb; ++b) dst[a * dst_stride + b] = src[b * src_stride + a];
  }
  for (Eigen::Index a = a0; a < na; ++a)
    for (Eigen::Index b = 0; b < nb; ++b) dst[a * dst_stride + b] = src[b * src_stride + a];
}

// A scoring thread's buffers for StepBatch, grown to the largest batch and kept: a batch
// allocates nothing once they fit (Eigen matrices would reallocate at every new size).
struct BatchScratch {
  ScratchVector<double> x2, log_b, max_log_b;
  ScratchVector<float> prev, next, b, floor_mass, group, sums, stationary_dots;
};
}  // namespace

void HmmModel::StepBatch(StreamState* const* states, const Eigen::Ref<const Eigen::MatrixXd>& x, double* ll) const {
  // The batch's streams as the rows of B x K matrices: emissions by one product, the
  // transitions by another (dense GEMM, or the sparse part's columns added, each over all
  // streams at once, plus the floor), and the filter step over the whole matrix. The
  // products sum in another order than Step's, so a frame agrees with Step to float
  // rounding (~1e-7 relative), as the header says scoring does anyway.
  using MatD = Eigen::Map<Eigen::MatrixXd>;
  using MatF = Eigen::Map<Eigen::MatrixXf>;
  thread_local BatchScratch w;
  const Eigen::Index batch = x.rows(), k = p_.num_states(), d = dims();
  const Eigen::Index rows = (batch + 7) / 8 * 8;  // the products' rows padded to packets of 8
  MatD x2(GrowTo(&w.x2, static_cast<size_t>(batch * (2 * d + 1))), batch, 2 * d + 1);
  MatD log_b(GrowTo(&w.log_b, static_cast<size_t>(batch * k)), batch, k);
  Eigen::Map<Eigen::VectorXd> max_log_b(GrowTo(&w.max_log_b, static_cast<size_t>(batch)), batch);
  MatF prev(GrowTo(&w.prev, static_cast<size_t>(rows * k)), rows, k);
  MatF next_padded(GrowTo(&w.next, static_cast<size_t>(rows * k)), rows, k);
  MatF b(GrowTo(&w.b, static_cast<size_t>(batch * k)), batch, k);
  // One product for the three terms: [x^2 x 1] (B x 2d+1) times [quad lin const]^T.
  FillEmissionTerms(x, x2);
  log_b.noalias() = x2 * emit_t_;
  max_log_b = log_b.rowwise().maxCoeff();
  // Gathering the streams' filters is where a batch waits for memory (each stream's state
  // is its own allocation, 1,000 streams' states far outgrow the cache): fetch ahead. A
  // group of 8 streams is copied as columns, then transposed into 8 rows (whole packets).
  MatF group(GrowTo(&w.group, static_cast<size_t>(k * 8)), k, 8);
  constexpr Eigen::Index kAhead = 4;
  for (Eigen::Index r0 = 0; r0 < rows; r0 += 8) {
    for (Eigen::Index r = r0; r < r0 + 8; ++r) {
      if (r + kAhead < batch) {
        const float* ahead = static_cast<const HmmStream*>(states[r + kAhead])->alpha.data();
        for (Eigen::Index c = 0; c < k; c += 16) __builtin_prefetch(ahead + c);
      }
      const auto* s = r < batch ? static_cast<const HmmStream*>(states[r]) : nullptr;
      if (s && s->started) group.col(r - r0) = s->alpha.head(k);
      else group.col(r - r0).setZero();
    }
    Transpose(group.data(), k, prev.data() + r0, rows, k, 8);  // prev.middleRows(r0, 8) = group'
  }
  if (sparse_batch_) {
    // Each next state's column for up to 64 streams at a time, summed in registers.
    Eigen::Map<Eigen::VectorXf> floor_mass(GrowTo(&w.floor_mass, static_cast<size_t>(rows)), rows);
    floor_mass.noalias() = prev * floor_f_;
    // Blocks of 64 streams: a block's filters (64 x K floats) stay in L1 across the states,
    // and each sparse entry is applied to all of a block's packets at once.
    constexpr Eigen::Index kBlock = 64;
    for (Eigen::Index b0 = 0; b0 < rows; b0 += kBlock) {
      const Eigen::Index packets = (std::min(rows, b0 + kBlock) - b0) / 8;
      for (Eigen::Index i = 0; i < k; ++i) {
        const SparseColumn col{sparse_from_.data() + sparse_start_[i], sparse_value_.data() + sparse_start_[i],
                               sparse_start_[i + 1] - sparse_start_[i]};
        const float* from = prev.data() + b0;
        float* to = next_padded.data() + i * rows + b0;
        const float* base = floor_mass.data() + b0;
        switch (packets) {
          case 8: AddSparseColumn<8>(col, from, rows, base, to); break;
          case 7: AddSparseColumn<7>(col, from, rows, base, to); break;
          case 6: AddSparseColumn<6>(col, from, rows, base, to); break;
          case 5: AddSparseColumn<5>(col, from, rows, base, to); break;
          case 4: AddSparseColumn<4>(col, from, rows, base, to); break;
          case 3: AddSparseColumn<3>(col, from, rows, base, to); break;
          case 2: AddSparseColumn<2>(col, from, rows, base, to); break;
          default: AddSparseColumn<1>(col, from, rows, base, to); break;
        }
      }
    }
  } else {
    next_padded.noalias() = prev * transition_f_;
  }
  auto next = next_padded.topRows(batch);
  for (Eigen::Index r = 0; r < batch; ++r)
    if (!static_cast<const HmmStream*>(states[r])->started) next.row(r) = initial_f_.head(k).transpose();
  // Relative emissions in (0, 1], as ScoreStep computes them (a stream whose maximum is
  // not finite takes ScoreStep below).
  b = (log_b.colwise() - max_log_b).cast<float>();
  ClampedExp(b.data(), b.data(), b.size());
  next.array() *= b.array();
  // Each stream's normalizer, then its filter back as a column of a group of 8.
  Eigen::Map<Eigen::VectorXf> sums(GrowTo(&w.sums, static_cast<size_t>(batch)), batch);
  sums = next.rowwise().sum();
  // The dynamics gains' stationary mixtures, all streams in one product (a row of b at a
  // time strides across the batch).
  Eigen::Map<Eigen::VectorXf> stationary_dots(GrowTo(&w.stationary_dots, static_cast<size_t>(batch)), batch);
  stationary_dots.noalias() = b * stationary_f_.head(k);
  for (Eigen::Index r0 = 0; r0 < batch; r0 += 8) {
    const Eigen::Index n = std::min<Eigen::Index>(8, batch - r0);
    // group = next_padded.middleRows(r0, 8)': all 8 rows of the padded product (rows past
    // the batch hold zeros); n are used.
    Transpose(next_padded.data() + r0, rows, group.data(), k, 8, k);
    for (Eigen::Index r = r0; r < r0 + n; ++r) {
      auto* s = static_cast<HmmStream*>(states[r]);
      const double m = max_log_b[r], c = sums[r];
      if (std::isfinite(m) && c > 1e-30 && std::isfinite(c)) {
        s->alpha.head(k) = group.col(r - r0) * static_cast<float>(1.0 / c);
        ll[r] = std::log(c) + m;
        s->gain = GainOf(ll[r], m, stationary_dots[r], log_b.row(r).transpose());
      } else {  // underflow or an infinite emission: this stream alone, as Step runs it
        auto& own = s->Own(initial_f_.size(), k, d);
        own.log_b = log_b.row(r).transpose();
        ll[r] = ScoreStep(s->started ? &s->alpha : nullptr, own.log_b, &own.next, &own.b, &own.scratch, &s->gain);
        std::swap(s->alpha, own.next);
      }
      s->started = true;
    }
  }
}

}  // namespace natmo
