// Example: how a motion-graph builder uses natmo. Given clips, it proposes candidate
// transitions (every pair of clips, a few cut points each), asks the daemon to score them
// all in one ScoreTransitions call, and keeps the natural ones, best first.
//
//   natmo-example-motion-graph --server 127.0.0.1:50051 a.bvh b.bvh c.bvh
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>

#include "client/lib/natmo_client.h"

int main(int argc, char** argv) {
  CLI::App app{"Rank candidate motion-graph transitions with natmo"};
  natmo::client::ClientOptions options;
  std::vector<std::string> files;
  int cuts = 4, blend = 10;
  app.add_option("--server", options.address, "natmo-server address")->capture_default_str();
  app.add_option("--cuts", cuts, "Cut points tried per clip")->capture_default_str();
  app.add_option("--blend", blend, "Blend length in frames (30 Hz)")->capture_default_str();
  app.add_option("clips", files, "Motion files (.bvh or .amc)")->required()->expected(2, -1);
  CLI11_PARSE(app, argc, argv);

  auto client = natmo::client::Client::Connect(options);
  if (!client.ok()) return std::fprintf(stderr, "%s\n", client.status().ToString().c_str()), 2;
  natmo::v1::ScoreTransitionsRequest req;
  std::vector<int> frames;  // each clip's length at 30 Hz, from a quick score call
  for (const auto& f : files) {
    auto clip = natmo::client::ClipFromFile(f);
    if (!clip.ok()) return std::fprintf(stderr, "%s\n", clip.status().ToString().c_str()), 2;
    natmo::v1::ScoreSequenceRequest probe;
    *probe.mutable_clip() = *clip;
    probe.mutable_options()->set_omit_frames(true);
    auto r = (*client)->Score(probe);
    if (!r.ok()) return std::fprintf(stderr, "%s: %s\n", f.c_str(), r.status().ToString().c_str()), 2;
    frames.push_back(r->frames_scored());
    *req.add_clips() = *clip;
  }
  // Candidates: leave clip a at one of `cuts` points, enter clip b at one of `cuts` points.
  for (int a = 0; a < static_cast<int>(files.size()); ++a)
    for (int b = 0; b < static_cast<int>(files.size()); ++b) {
      if (a == b) continue;
      for (int i = 1; i <= cuts; ++i)
        for (int j = 1; j <= cuts; ++j) {
          auto* t = req.add_transitions();
          t->set_from_clip(a);
          t->set_from_frame(std::max(0, frames[a] * i / (cuts + 1) - blend));
          t->set_to_clip(b);
          t->set_to_frame(std::min(frames[b] - 1, frames[b] * j / (cuts + 1) + blend));
          t->set_blend_frames(blend);
        }
    }
  auto r = (*client)->ScoreTransitions(req);
  if (!r.ok()) return std::fprintf(stderr, "%s\n", r.status().ToString().c_str()), 2;
  std::vector<natmo::v1::TransitionScore> ok;
  for (const auto& t : r->results())
    if (t.error().empty()) ok.push_back(t);
  std::sort(ok.begin(), ok.end(), [](const auto& x, const auto& y) { return x.score() > y.score(); });
  std::printf("%zu candidates scored by %s v%lld (threshold %.2f); natural ones, best first:\n", ok.size(),
              r->model_name().c_str(), static_cast<long long>(r->model_version()), r->threshold());
  for (const auto& t : ok) {
    if (!t.natural()) continue;
    const auto& tr = req.transitions(t.index());
    std::printf("  %s@%d -> %s@%d  score %.2f  (worst %s)\n", files[tr.from_clip()].c_str(), tr.from_frame(),
                files[tr.to_clip()].c_str(), tr.to_frame(), t.score(), t.worst_member().c_str());
  }
  return 0;
}
