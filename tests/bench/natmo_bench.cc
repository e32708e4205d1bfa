// Google Benchmark targets (built as their own executable, never run as tests):
//   build/tests/natmo_bench --benchmark_counters_tabular=true
// Frames/s are reported as items_per_second. "gflops" is the counted floating-point work
// of the dense kernels per second; peak_fraction divides it by this core's peak: 2 FMA
// pipes x 256 bits x 2 flops = 16 double or 32 single flops/cycle (AVX2 + FMA; Zen 4's
// AVX-512 issues through the same 256-bit pipes) times the clock in NATMO_BENCH_GHZ, else
// /proc/cpuinfo's "cpu MHz" (the base clock: with turbo the fraction can read above 1).
// The HMM scoring recursion is float (hmm.h), so its fraction is of the single peak.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <random>

#include "core/bundle/bundle_io.h"
#include "core/common/fork_join.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/burst.h"
#include "core/features/pop.h"
#include "core/features/features.h"
#include "core/features/groups.h"
#include "core/motion/bvh.h"
#include "core/motion/motion_file.h"
#include "core/train/fit.h"
#include "core/train/trainer.h"
#include "tests/fixtures.h"
#include "tests/motion/scene_fixtures.h"

namespace natmo {
namespace {

double ClockGhz() {
  if (const char* ghz = std::getenv("NATMO_BENCH_GHZ")) return std::atof(ghz);
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("cpu MHz", 0) == 0) return std::atof(line.substr(line.find(':') + 1).c_str()) / 1000.0;
  return 2.0;
}
double PeakGflops(bool single) { return (single ? 32.0 : 16.0) * ClockGhz(); }

// "gflops" and "peak_fraction" for `flops` counted per benchmark iteration.
void SetFlopCounters(benchmark::State& state, double flops, bool single) {
  const double gflop = flops * static_cast<double>(state.iterations()) / 1e9;
  state.counters["gflops"] = benchmark::Counter(gflop, benchmark::Counter::kIsRate);
  state.counters["peak_fraction"] = benchmark::Counter(gflop / PeakGflops(single), benchmark::Counter::kIsRate);
}

Eigen::MatrixXd RandomData(int t, int d, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n;
  Eigen::MatrixXd x(t, d);
  for (int i = 0; i < t; ++i)
    for (int j = 0; j < d; ++j) x(i, j) = n(g) + 0.01 * i * (j % 3);
  return x;
}

HmmParams RandomHmm(int k, int d) {
  FitOptions o;
  o.max_iterations = 1;
  FitReport r;
  return *FitHmm({RandomData(4000, d, 1)}, k, o, &r);
}

void BM_HmmForward(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0)), d = static_cast<int>(state.range(1));
  const HmmModel model(RandomHmm(k, d));
  const Eigen::MatrixXd x = RandomData(3000, d, 2);
  Eigen::VectorXd pf;
  for (auto _ : state) benchmark::DoNotOptimize(model.LogLikelihood(x, &pf));
  state.SetItemsProcessed(state.iterations() * x.rows());
  const double flops = (2.0 * k * k + 4.0 * k * d) * x.rows();
  SetFlopCounters(state, flops, /*single=*/true);
}
BENCHMARK(BM_HmmForward)->Args({60, 8})->Args({60, 20})->Args({180, 34})->Unit(benchmark::kMillisecond);

void BM_HmmStreamingStep(benchmark::State& state) {
  const HmmModel model(RandomHmm(60, 8));
  const Eigen::MatrixXd x = RandomData(1000, 8, 3);
  auto s = model.NewStream();
  Eigen::Index t = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(model.Step(s.get(), x.row(t).transpose()));
    t = (t + 1) % x.rows();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HmmStreamingStep);

void BM_BaumWelchIteration(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0)), d = static_cast<int>(state.range(1));
  Sequences seqs;
  for (int i = 0; i < 20; ++i) seqs.push_back(RandomData(500, d, 10 + i));
  FitOptions o;
  o.max_iterations = 1;
  o.kmeans_iterations = 1;
  for (auto _ : state) {
    FitReport r;
    benchmark::DoNotOptimize(FitHmm(seqs, k, o, &r));
  }
  state.SetItemsProcessed(state.iterations() * 20 * 500);
}
BENCHMARK(BM_BaumWelchIteration)->Args({60, 8})->Args({180, 34})->Unit(benchmark::kMillisecond);

void BM_MixtureEStep(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0)), d = static_cast<int>(state.range(1));
  FitOptions o;
  o.max_iterations = 1;
  FitReport r;
  const Eigen::MatrixXd x = RandomData(4000, d, 5);
  const MixtureModel model(*FitMixture(x, k, o, &r));
  Eigen::VectorXd pf;
  for (auto _ : state) benchmark::DoNotOptimize(model.LogLikelihood(x, &pf));
  state.SetItemsProcessed(state.iterations() * x.rows());
  const double flops = 2.0 * k * d * x.rows();
  SetFlopCounters(state, flops, /*single=*/false);
}
BENCHMARK(BM_MixtureEStep)->Args({500, 8})->Args({500, 151})->Unit(benchmark::kMillisecond);

void BM_SldsViterbi(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0)), d = static_cast<int>(state.range(1));
  FitOptions o;
  o.max_iterations = 1;
  FitReport r;
  const SldsModel model(*FitSlds({RandomData(3000, d, 6)}, k, o, &r));
  const Eigen::MatrixXd x = RandomData(2000, d, 7);
  Eigen::VectorXd pf;
  for (auto _ : state) benchmark::DoNotOptimize(model.LogLikelihood(x, &pf));
  state.SetItemsProcessed(state.iterations() * x.rows());
}
BENCHMARK(BM_SldsViterbi)->Args({5, 8})->Args({50, 20})->Unit(benchmark::kMillisecond);

void BM_FeatureExtraction(benchmark::State& state) {
  const Motion m = natmo::testing::SyntheticWalk(1, 3000);
  const Retargeter rig = *Retargeter::Create(m.skeleton);
  for (auto _ : state) benchmark::DoNotOptimize(ExtractFeatures(m, rig));
  state.SetItemsProcessed(state.iterations() * m.num_frames);
}
BENCHMARK(BM_FeatureExtraction)->Unit(benchmark::kMillisecond);

// The retargeting stage alone: a rig's frames onto the canonical body (FK of the joints it
// reads, 18 segment frames). Arg 0: the tests' 19-joint rig; 1: a real CMU ASF clip (31
// joints; skipped without ../shared/data).
void BM_RetargetFrames(benchmark::State& state) {
  Motion m = natmo::testing::SyntheticWalk(1, 3000);
  if (state.range(0) == 1) {
    auto real = LoadMotionFile(std::string(NATMO_SHARED_DATA_DIR) + "/cmu/09/09_06-run.amc");
    if (!real.ok()) {
      state.SkipWithError("../shared/data is absent");
      return;
    }
    m = std::move(real).value();
  }
  const Retargeter rig = *Retargeter::Create(m.skeleton, {}, &m);
  for (auto _ : state) benchmark::DoNotOptimize(rig.Frames(m));
  state.SetItemsProcessed(state.iterations() * m.num_frames);
}
BENCHMARK(BM_RetargetFrames)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_ParseBvh(benchmark::State& state) {
  const std::string text = WriteBvh(natmo::testing::SyntheticWalk(2, 3000));
  for (auto _ : state) benchmark::DoNotOptimize(ParseBvh(text, "bench.bvh"));
  state.SetItemsProcessed(state.iterations() * 3000);
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(text.size()));
}
BENCHMARK(BM_ParseBvh)->Unit(benchmark::kMillisecond);

// Reading, per format (issue 32: reading must not be the bottleneck): frames a second out
// of LoadMotionFile, file bytes to the motion record. 0 BVH and 1 AMASS npz (natmo's
// writers, 3,000 frames); 2 a CMU ASF/AMC run; 3 FBX (MotionBuilder), 4 Collada, 5 glb
// (COLLADA2GLTF) from ../shared/data/real-world (skipped without it).
void BM_ReadFormat(benchmark::State& state) {
  static natmo::testing::TempDir dir;
  static const std::vector<std::string> paths = [] {
    const Motion walk = natmo::testing::SyntheticWalk(2, 3000);
    std::vector<double> poses(3000 * 52 * 3, 0.0), trans(3000 * 3, 0.0);
    std::mt19937 rng(5);
    std::normal_distribution<double> n(0, 0.2);
    for (auto& v : poses) v = n(rng);
    const std::string shared = NATMO_SHARED_DATA_DIR;
    return std::vector<std::string>{dir.Write("walk.bvh", WriteBvh(walk)),
                                    natmo::testing::WriteAmassNpz(dir, "walk.npz", poses, 52, trans, 120),
                                    shared + "/cmu/09/09_06-run.amc",
                                    shared + "/real-world/fbx/pab_walk_mobu2015.fbx",
                                    shared + "/real-world/collada/pab_walk_fbxcollada.dae",
                                    shared + "/real-world/gltf/cesium_rigged_figure.glb",
                                    natmo::testing::WriteAmassNpz(dir, "walk_stored.npz", poses, 52, trans, 120,
                                                                  "mocap_framerate", /*compressed=*/false)};
  }();
  const std::string& path = paths[static_cast<size_t>(state.range(0))];
  if (!std::filesystem::exists(path)) {
    state.SkipWithError("../shared/data is absent");
    return;
  }
  int64_t frames = 0;
  for (auto _ : state) {
    auto m = LoadMotionFile(path);
    if (!m.ok()) {
      state.SkipWithError(m.status().ToString().c_str());
      return;
    }
    frames += m->num_frames;
  }
  state.SetItemsProcessed(frames);
  state.SetLabel(std::filesystem::path(path).filename().string());
}
BENCHMARK(BM_ReadFormat)->DenseRange(0, 6)->Unit(benchmark::kMillisecond);

// The 26-member HMM ensemble at the paper's sizes (180 / 60 states), trained once.
std::shared_ptr<const Ensemble> PaperSizeHmmEnsemble() {
  static std::shared_ptr<const Ensemble> ensemble = [] {
    natmo::testing::TempDir dir;
    auto d = LoadTrainingData({natmo::testing::WriteSyntheticClips(dir, "t", 8, 600, 3)}, LoadOptions{});
    TrainOptions o;
    o.method = "hmm";
    o.fit.max_iterations = 2;
    auto b = TrainBundle(*d, o);
    return *BuildEnsemble(*b, "bench");
  }();
  return ensemble;
}

// The daemon's embedded default model (the HMM ensemble scripts/train-default-model trains on CMU data
// to convergence): its transitions are mostly at the trainer's floor, which the
// synthetic two-iteration ensemble above does not show.
// Loading the default model as the daemon does at start and on reload: the file's bytes
// parsed, validated and built into the runtime ensemble (issue 31: under a second).
void BM_LoadDefaultModel(benchmark::State& state) {
  const std::string path = std::string(NATMO_SOURCE_DIR) + "/server/default_model/cmu-hmm-ensemble.natmo";
  for (auto _ : state) {
    auto e = LoadEnsembleFile(path);
    if (!e.ok()) {
      state.SkipWithError(e.status().ToString().c_str());
      return;
    }
    benchmark::DoNotOptimize(e);
  }
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(std::filesystem::file_size(path)));
}
BENCHMARK(BM_LoadDefaultModel)->Unit(benchmark::kMillisecond);

std::shared_ptr<const Ensemble> EmbeddedCmuEnsemble() {
  static std::shared_ptr<const Ensemble> ensemble = [] {
    auto e = LoadEnsembleFile(std::string(NATMO_SOURCE_DIR) + "/server/default_model/cmu-hmm-ensemble.natmo");
    if (!e.ok()) {
      std::fprintf(stderr, "%s\n", e.status().ToString().c_str());
      std::exit(2);
    }
    return *e;
  }();
  return ensemble;
}

// Which trained ensemble a benchmark runs: arg 0 the synthetic paper-size one, 1 the embedded CMU model.
std::shared_ptr<const Ensemble> BenchEnsemble(int64_t which) {
  return which == 0 ? PaperSizeHmmEnsemble() : EmbeddedCmuEnsemble();
}

// A 3,000-frame clip scored offline on one core by `score(ensemble, features)`.
template <class Score>
void OfflineClip(benchmark::State& state, Score score) {
  const std::shared_ptr<const Ensemble> ensemble = BenchEnsemble(state.range(0));
  const Motion m = natmo::testing::SyntheticWalk(99, 3000);
  auto fs = ExtractFeatures(m, *Retargeter::Create(m.skeleton));
  for (auto _ : state) benchmark::DoNotOptimize(score(*ensemble, *fs));
  state.SetItemsProcessed(state.iterations() * m.num_frames);
}

// The 26 members' sequence and per-frame scores: the 100,000 frames/s bar.
void BM_HmmEnsembleOffline(benchmark::State& state) {
  OfflineClip(state, [](const Ensemble& e, const FeatureSequence& f) { return ScoreFeatures(e, f); });
}
BENCHMARK(BM_HmmEnsembleOffline)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The whole verdict: members plus the windowed, tempo and coordination statistics.
void BM_HmmEnsembleOfflineVerdict(benchmark::State& state) {
  OfflineClip(state, [](const Ensemble& e, const FeatureSequence& f) { return ScoreCanonicalFramesFromFeatures(e, f); });
}
BENCHMARK(BM_HmmEnsembleOfflineVerdict)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// The clip statistics that read joints, not members, one at a time over a 3,000-frame
// walk's features: arg 0 the burst and jitter (splice test), 1 the pop test. Their share
// of BM_HmmEnsembleOfflineVerdict's per-frame cost, measured in the same run.
void BM_ClipStatistic(benchmark::State& state) {
  const Motion m = natmo::testing::SyntheticWalk(99, 3000);
  auto fs = ExtractFeatures(m, *Retargeter::Create(m.skeleton));
  for (auto _ : state) {
    if (state.range(0) == 0) {
      BurstAccumulator b;
      b.Add(*fs);
      benchmark::DoNotOptimize(b.Get());
    } else {
      PopAccumulator p;
      p.Add(*fs);
      benchmark::DoNotOptimize(p.Get());
    }
  }
  state.SetItemsProcessed(state.iterations() * m.num_frames);
}
BENCHMARK(BM_ClipStatistic)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// A 120-Hz clip (100 s, a file's frames) scored whole by the embedded CMU model:
// binding, resampling to 30 Hz, the members and every clip statistic. Arg 0 as the model
// file says (the pop test at the source rate too: the retargeter runs over every 120-Hz
// frame, which are then resampled, and the pop test reads them), 1 with the source-rate pop
// test off (the motion resampled, then 30-Hz frames retargeted): what it costs, measured in
// the same run. Items: 120-Hz frames.
void BM_ScoreMotionAt120Hz(benchmark::State& state) {
  std::shared_ptr<const Ensemble> ensemble = EmbeddedCmuEnsemble();
  if (state.range(0) == 1) {
    EnsembleInfo info = ensemble->info();
    info.calibration.pop.source_rate = false;
    ensemble = std::make_shared<Ensemble>(std::move(info), ensemble->profile(), ensemble->members());
  }
  const Motion m = natmo::testing::SyntheticWalk(99, 12000, 120.0);
  for (auto _ : state) benchmark::DoNotOptimize(ScoreMotion(*ensemble, m));
  state.SetItemsProcessed(state.iterations() * m.num_frames);
}
BENCHMARK(BM_ScoreMotionAt120Hz)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// One stream's per-frame cost in the daemon: StreamScorer over the whole ensemble, frame by
// frame (every member's transition matrix is touched once per frame).
void BM_HmmEnsembleStreaming(benchmark::State& state) {
  const std::shared_ptr<const Ensemble> ensemble = PaperSizeHmmEnsemble();
  const Motion m = natmo::testing::SyntheticWalk(99, 3000);
  const std::vector<CanonicalFrame> frames = natmo::testing::CanonicalFramesOf(m);
  std::vector<StreamScorer::FrameResult> ready;
  for (auto _ : state) {
    StreamScorer scorer(ensemble, m.frame_rate);
    for (const auto& f : frames) {
      ready.clear();
      benchmark::DoNotOptimize(scorer.Push(f, &ready));
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(frames.size()));
}
BENCHMARK(BM_HmmEnsembleStreaming)->Unit(benchmark::kMillisecond);

// The daemon under many streams: N streams advance one frame per round, round robin, each
// frame scored alone (StreamScore: arg 1 = 0) or arg 1 frames at a time in one StreamBatch,
// member by member (StreamScoreMany). A daemon message carries a few frames per call (250
// streams at 30 fps and a 1 ms tick: ~8), a client that sends every stream at once all of
// them. Frames per second over all streams.
// Arg 2 picks the ensemble (BenchEnsemble); arg 3 > 0 hands each batch's members to that
// many pool workers besides the caller (natmo-server --scoring-threads), timed by the wall
// clock: frames per second of elapsed time, which is what a burst's latency sees.
void BM_HmmEnsembleManyStreams(benchmark::State& state) {
  const std::shared_ptr<const Ensemble> ensemble = BenchEnsemble(state.range(2));
  ForkJoinPool pool(static_cast<int>(state.range(3)));
  const int streams = static_cast<int>(state.range(0));
  const int batch_size = static_cast<int>(state.range(1));
  const Motion m = natmo::testing::SyntheticWalk(99, 300);
  const std::vector<CanonicalFrame> frames = natmo::testing::CanonicalFramesOf(m);
  std::vector<std::vector<StreamScorer::FrameResult>> ready(streams);
  for (auto _ : state) {
    std::vector<std::unique_ptr<StreamScorer>> scorers;
    for (int s = 0; s < streams; ++s) scorers.push_back(std::make_unique<StreamScorer>(ensemble, m.frame_rate));
    for (size_t t = 0; t < frames.size(); ++t) {
      StreamBatch batch(ensemble);
      for (int s = 0; s < streams; ++s) {
        ready[s].clear();
        benchmark::DoNotOptimize(
            scorers[s]->Push(frames[(t + 7 * s) % frames.size()], &ready[s], batch_size > 0 ? &batch : nullptr));
        if (batch_size > 0 && static_cast<int>(batch.size()) >= batch_size) batch.Run(&pool);
      }
      batch.Run(&pool);
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(frames.size()) * streams);
}
BENCHMARK(BM_HmmEnsembleManyStreams)
    ->Args({1, 0, 0, 0})
    ->Args({250, 0, 0, 0})
    ->Args({250, 8, 0, 0})
    ->Args({250, 250, 0, 0})
    ->Args({250, 0, 1, 0})
    ->Args({250, 8, 1, 0})
    ->Args({32, 32, 1, 0})
    ->Args({250, 32, 1, 0})
    ->Args({1000, 32, 1, 0})
    ->Args({250, 32, 1, 1})
    ->Args({250, 250, 1, 0})
    ->Args({250, 250, 1, 1})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace natmo

BENCHMARK_MAIN();
