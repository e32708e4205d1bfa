// natmo's side of scripts/bench-peers (issue 6): on real motion features, times natmo's
// HMM Baum-Welch iteration and log-likelihood and its spherical-MoG fit and scoring on one
// core, and writes the exact data, iteration counts and fitted parameters so that the
// script can run pomegranate and scikit-learn on the same problem and check that the
// log-likelihoods agree.
//   natmo_peer_bench --data ../shared/data/cmu --out /tmp/peers [--hmm-group rhumerus --states 60 ...]
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/features/groups.h"
#include "core/models/hmm.h"
#include "core/models/mixture.h"
#include "core/train/fit.h"
#include "core/train/trainer.h"

namespace {

using natmo::Sequences;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void WriteCsv(const Eigen::MatrixXd& x, const std::string& path) {
  std::ofstream out(path);
  out.precision(17);
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    for (Eigen::Index j = 0; j < x.cols(); ++j) out << (j ? "," : "") << x(i, j);
    out << "\n";
  }
}

nlohmann::json ToJson(const Eigen::MatrixXd& m) {
  nlohmann::json j = nlohmann::json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(i, c));
    j.push_back(row);
  }
  return j;
}

// Each clip piece's features of one group, optionally PCA-projected (as the ensemble does).
Sequences GroupSequences(const natmo::TrainingData& data, const std::string& group, int pca_dims) {
  const int g = natmo::FindGroup(group);
  const auto& cols = natmo::FeatureGroups()[g].columns;
  Sequences raw;
  for (const auto* piece : data.AllPieces())
    if (piece->data.rows() >= 8) raw.push_back(natmo::SelectColumns(piece->data, cols));
  if (pca_dims <= 0) return raw;
  natmo::Pca pca = natmo::FitPca(natmo::Stack(raw), 0.9999, true);
  pca.components.conservativeResize(Eigen::NoChange, std::min<Eigen::Index>(pca_dims, pca.components.cols()));
  Sequences out;
  for (const auto& s : raw) out.push_back(pca.Project(s));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"natmo_peer_bench - natmo's timings and parameters for scripts/bench-peers"};
  std::vector<std::string> data_roots;
  std::string out_dir, hmm_group = "rhumerus", mog_group = "right_arm";
  int states = 60, hmm_dims = 8, iterations = 10, components = 500, max_clips = 0;
  app.add_option("--data", data_roots, "Motion files or directories")->required();
  app.add_option("--out", out_dir, "Where to write data and results")->required();
  app.add_option("--hmm-group", hmm_group, "Feature group for the HMM")->capture_default_str();
  app.add_option("--hmm-dims", hmm_dims, "PCA dimensions of the HMM's input")->capture_default_str();
  app.add_option("--states", states, "HMM states")->capture_default_str();
  app.add_option("--mog-group", mog_group, "Feature group for the MoG (raw features)")->capture_default_str();
  app.add_option("--components", components, "MoG components")->capture_default_str();
  app.add_option("--iterations", iterations, "EM iterations timed")->capture_default_str();
  app.add_option("--max-clips", max_clips, "Use at most this many clips (0: all)");
  CLI11_PARSE(app, argc, argv);
  spdlog::set_level(spdlog::level::warn);
  natmo::LoadOptions lo;
  lo.threads = 1;
  auto data = natmo::LoadTrainingData(data_roots, lo);
  if (!data.ok()) {
    std::fprintf(stderr, "%s\n", data.status().ToString().c_str());
    return 2;
  }
  if (max_clips > 0 && static_cast<int>(data->clips.size()) > max_clips) data->clips.resize(max_clips);
  std::filesystem::create_directories(out_dir);
  nlohmann::json result;
  result["data"] = data_roots;
  result["iterations"] = iterations;

  // ---- HMM: Baum-Welch iteration time = (fit with 1 + N iterations - fit with 1) / N.
  {
    const Sequences seqs = GroupSequences(*data, hmm_group, hmm_dims);
    natmo::FitOptions o;
    o.tolerance = -1;  // never stop early: every run does exactly max_iterations
    natmo::FitReport r0, r1;
    o.max_iterations = 1;
    auto t0 = Clock::now();
    auto init = natmo::FitHmm(seqs, states, o, &r0);
    const double one = Seconds(t0);
    o.max_iterations = 1 + iterations;
    t0 = Clock::now();
    auto fit = natmo::FitHmm(seqs, states, o, &r1);
    const double many = Seconds(t0);
    if (!init.ok() || !fit.ok()) return std::fprintf(stderr, "HMM fit failed\n"), 2;
    const natmo::HmmModel model(*fit);
    Eigen::VectorXd pf;
    double ll = 0;
    int64_t frames = 0;
    t0 = Clock::now();
    int reps = 0;
    do {  // at least 0.5 s of scoring
      ll = 0;
      frames = 0;
      for (const auto& s : seqs) {
        ll += model.LogLikelihood(s, &pf);
        frames += s.rows();
      }
      ++reps;
    } while (Seconds(t0) < 0.5);
    const double score_seconds = Seconds(t0) / reps;
    std::ofstream lengths(out_dir + "/hmm_lengths.csv");
    for (const auto& s : seqs) lengths << s.rows() << "\n";
    WriteCsv(natmo::Stack(seqs), out_dir + "/hmm_x.csv");
    auto params = [](const natmo::HmmParams& p) {
      return nlohmann::json{{"initial", ToJson(p.initial.transpose())[0]}, {"transition", ToJson(p.transition)},
                            {"means", ToJson(p.means)}, {"variances", ToJson(p.variances)}};
    };
    result["hmm"] = {{"group", hmm_group},
                     {"states", states},
                     {"dims", seqs[0].cols()},
                     {"sequences", seqs.size()},
                     {"frames", frames},
                     {"baum_welch_seconds_per_iteration", (many - one) / iterations},
                     {"log_likelihood", ll},
                     {"score_seconds", score_seconds},
                     {"score_frames_per_second", frames / score_seconds},
                     {"start", params(*init)},
                     {"fitted", params(*fit)}};
    std::fprintf(stderr, "natmo HMM: %zu sequences, %lld frames, %d states x %lld dims: %.4f s per Baum-Welch iteration, "
                         "%.0f frames/s scoring\n",
                 seqs.size(), static_cast<long long>(frames), states, static_cast<long long>(seqs[0].cols()),
                 (many - one) / iterations, frames / score_seconds);
  }

  // ---- Spherical MoG: the whole fit (k-means++ seeding + N EM iterations) and scoring.
  {
    const Eigen::MatrixXd x = natmo::Stack(GroupSequences(*data, mog_group, 0));
    natmo::FitOptions o;
    o.tolerance = -1;
    o.max_iterations = iterations;
    natmo::FitReport r;
    auto t0 = Clock::now();
    auto fit = natmo::FitMixture(x, components, o, &r);
    const double fit_seconds = Seconds(t0);
    if (!fit.ok()) return std::fprintf(stderr, "MoG fit failed: %s\n", fit.status().ToString().c_str()), 2;
    const natmo::MixtureModel model(*fit);
    Eigen::VectorXd pf;
    t0 = Clock::now();
    int reps = 0;
    double ll = 0;
    do {
      ll = model.LogLikelihood(x, &pf);
      ++reps;
    } while (Seconds(t0) < 0.5);
    const double score_seconds = Seconds(t0) / reps;
    WriteCsv(x, out_dir + "/mog_x.csv");
    result["mog"] = {{"group", mog_group},
                     {"components", components},
                     {"dims", x.cols()},
                     {"frames", x.rows()},
                     {"fit_seconds", fit_seconds},
                     {"log_likelihood", ll},
                     {"score_seconds", score_seconds},
                     {"weights", ToJson(fit->weights.transpose())[0]},
                     {"means", ToJson(fit->means)},
                     {"variances", ToJson(fit->variances.transpose())[0]}};
    std::fprintf(stderr, "natmo MoG: %lld frames x %lld dims, %d components: fit (%d iterations) %.2f s, score %.4f s\n",
                 static_cast<long long>(x.rows()), static_cast<long long>(x.cols()), components, iterations, fit_seconds,
                 score_seconds);
  }
  std::ofstream(out_dir + "/natmo.json") << result.dump() << "\n";
  return 0;
}
