// natmo-eval: scores a labeled manifest with one or more model bundles and writes a
// report directory (the paper's §5): per method the ROC, AUC and equal-error point (the
// Figure 3 layout), one ROC per ensemble member (Figure 4), the members x clips response
// (Figure 5), the Table 1 layout (fraction correct per category at the EER threshold, AUC,
// parameters), every clip's scores (JSON and CSV) and localization for the worst clips.
// Each bundle is reported twice: natmo's score and the paper's sequence score alone.
// The worst clips per category get `natmo report` pages (clips/*.html), linked from report.md.
//   natmo-eval --manifest testset/manifest.csv --model hmm.natmo --model mog.natmo --out report/
#include <fmt/format.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "core/common/text_scanner.h"
#include "core/ensemble/clip_scoring.h"
#include "core/eval/roc.h"
#include "core/motion/motion_file.h"
#include "client/report/clip_report.h"
#include "server/conversions.h"
#include "server/model_registry.h"

namespace fs = std::filesystem;

namespace {

struct Entry {
  std::string path, category, source, parameters;
  bool natural = true;
};

natmo::Result<std::vector<Entry>> ReadManifest(const std::string& path) {
  NATMO_ASSIGN_OR_RETURN(std::string text, natmo::ReadFile(path, 1 << 28));
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  std::vector<std::string> header;
  {
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) header.push_back(natmo::ToLower(std::string(natmo::Trim(c))));
  }
  auto col = [&](const std::string& n) {
    auto it = std::find(header.begin(), header.end(), n);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  };
  const int ip = col("path"), il = col("label"), ic = col("category"), is = col("source"), ipar = col("parameters");
  if (ip < 0 || il < 0) return natmo::InvalidArgument(path + ":1: the manifest needs 'path' and 'label' columns");
  std::vector<Entry> out;
  int n = 1;
  const fs::path base = fs::path(path).parent_path();
  while (std::getline(in, line)) {
    ++n;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (natmo::Trim(line).empty()) continue;
    std::vector<std::string> cols;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cols.push_back(c);
    if (static_cast<int>(cols.size()) <= std::max(ip, il))
      return natmo::InvalidArgument(path + ":" + std::to_string(n) + ": too few columns");
    Entry e;
    e.path = fs::path(cols[ip]).is_absolute() ? cols[ip] : (base / cols[ip]).string();
    const std::string label = natmo::ToLower(cols[il]);
    if (label == "natural" || label == "1" || label == "positive") e.natural = true;
    else if (label == "unnatural" || label == "0" || label == "negative") e.natural = false;
    else return natmo::InvalidArgument(path + ":" + std::to_string(n) + ": label '" + cols[il] + "' is not natural/unnatural");
    e.category = ic >= 0 && ic < static_cast<int>(cols.size()) ? cols[ic] : (e.natural ? "natural" : "unnatural");
    e.source = is >= 0 && is < static_cast<int>(cols.size()) ? cols[is] : "";
    e.parameters = ipar >= 0 && ipar < static_cast<int>(cols.size()) ? cols[ipar] : "";
    out.push_back(e);
  }
  return out;
}

struct ClipResult {
  bool ok = false;
  std::string error;
  double score = 0, sequence = 0, window_z = 0, tempo_z = 0, coordination_z = 0, smoothness_z = 0, dip_z = 0;
  double burst_z = 0, splice_z = 0, pop_z = 0, dynamics_z = 0;
  double tempo = 0, smoothness = 0, burst = 0, pop = 0;  // the raw statistics behind tempo_z, smoothness_z, burst_z, pop_z
  std::string dip_member, burst_joint, pop_joint, dynamics_member, decided_by, place;
  int place_frame = -1;
  int dip_frame = -1, burst_frame = -1, pop_frame = -1, pop_frames = 0, dynamics_frame = -1;
  std::string coordination_joint;
  int coordination_frame = -1;
  std::vector<double> members;
  std::vector<std::string> flagged;  // at the EER threshold, filled later
  int worst_frame = -1;
  std::string worst_frame_member;
};

// Pages (natmo report's) for the worst clips listed in `worst` (category -> list), written
// to out/clips/ with an index; each list entry gains "page" (relative to `out`).
void WriteWorstClipPages(const std::string& model_path, const natmo::v1::ModelBundle& bundle, const natmo::Ensemble& ens,
                         double amc_rate, const std::string& out, nlohmann::json* worst) {
  const natmo::v1::ModelInfo info = natmo::server::DescribeModel(ens, bundle, model_path);
  std::vector<natmo::report::IndexEntry> index;
  std::vector<std::string> taken;
  natmo::MotionFileOptions mo;
  mo.amc_frame_rate = amc_rate;
  for (auto& [category, list] : worst->items()) {
    for (auto& w : list) {
      const std::string path = w["path"];
      natmo::report::IndexEntry entry;
      entry.title = path;
      entry.category = category;
      natmo::Status st = [&]() -> natmo::Status {
        NATMO_ASSIGN_OR_RETURN(natmo::Motion m, natmo::LoadMotionFile(path, mo));
        natmo::v1::ScoreOptions so;
        so.set_member_frames(true);
        NATMO_ASSIGN_OR_RETURN(natmo::v1::ScoreSequenceResponse r, natmo::server::ScoreMotionResponse(ens, m, so));
        const std::string file = fs::path(path).filename().string();
        const std::string name =  // test-set files already start with their category
            natmo::report::PageFileName(file.rfind(entry.category, 0) == 0 ? file : entry.category + "-" + file, &taken);
        NATMO_RETURN_IF_ERROR(natmo::report::WriteClipPage({path, &m, &r, &info, "index.html"},
                                                           (fs::path(out) / "clips").string(), name, "", &entry));
        w["page"] = "clips/" + name;
        return natmo::Status::Ok();
      }();
      if (!st.ok()) entry.error = st.ToString();
      index.push_back(std::move(entry));
    }
  }
  const natmo::Status st = natmo::WriteFileAtomic((fs::path(out) / "clips" / "index.html").string(),
                                                  natmo::report::RenderIndexPage("natmo-eval: worst clips per category", info, index));
  if (!st.ok()) spdlog::warn("clip pages: {}", st.ToString());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"natmo-eval - ROC, AUC, EER and per-category accuracy of naturalness models on a labeled manifest"};
  std::string manifest_path, out;
  std::vector<std::string> models;
  int threads = 2;
  bool plot = true;
  double amc_rate = 120.0;
  int clip_pages = 3;
  app.add_option("--manifest", manifest_path, "CSV with path,label[,category,source,parameters]")->required();
  app.add_option("--model", models, "Model bundle(s); each is one method")->required();
  app.add_option("--out", out, "Report directory")->required();
  app.add_option("--threads", threads, "Clips scored in parallel")->capture_default_str();
  app.add_option("--amc-rate", amc_rate, "Capture rate of .amc files")->capture_default_str();
  app.add_flag("!--no-plots", plot, "Skip the PNG/SVG plots (scripts/plot-eval, matplotlib)");
  app.add_option("--clip-pages", clip_pages, "Worst clips per category given an HTML page (first model; 0 = none)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  spdlog::set_default_logger(spdlog::stderr_color_mt("natmo-eval"));
  auto manifest = ReadManifest(manifest_path);
  if (!manifest.ok()) return spdlog::error("{}", manifest.status().ToString()), 2;
  const auto& entries = *manifest;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (ec) return spdlog::error("output directory {}: {}", out, ec.message()), 2;
  std::vector<std::string> categories;
  for (const auto& e : entries)
    if (std::find(categories.begin(), categories.end(), e.category) == categories.end()) categories.push_back(e.category);
  std::vector<bool> labels;
  for (const auto& e : entries) labels.push_back(e.natural);

  nlohmann::json report;
  report["manifest"] = manifest_path;
  report["clips"] = entries.size();
  report["categories"] = categories;
  nlohmann::json methods = nlohmann::json::array();
  std::ofstream csv(fs::path(out) / "scores.csv");
  csv << "method,path,label,category,score,sequence_score,window_z,tempo_z,coordination_z,smoothness_z,dip_z,burst_z,splice_z,pop,pop_z,coordination_joint,coordination_frame,dip_member,dip_frame,burst_joint,burst_frame,pop_joint,pop_frame,natural_at_eer,flagged,dynamics_z,dynamics_member,dynamics_frame,decided_by\n";
  nlohmann::json clips_json = nlohmann::json::array();

  for (const auto& model_path : models) {
    auto bundle = natmo::ReadBundleFile(model_path);  // read once: scoring and the clip pages' provenance
    if (!bundle.ok()) return spdlog::error("{}", bundle.status().ToString()), 2;
    auto e = natmo::BuildEnsemble(*bundle, model_path);
    if (!e.ok()) return spdlog::error("{}", e.status().ToString()), 2;
    const natmo::Ensemble& ens = **e;
    std::vector<ClipResult> results(entries.size());
    std::atomic<size_t> next{0}, done{0};
    const auto t0 = std::chrono::steady_clock::now();
    std::mutex log_mu;
    auto worker = [&] {
      natmo::MotionFileOptions mo;
      mo.amc_frame_rate = amc_rate;
      for (size_t i = next++; i < entries.size(); i = next++) {
        ClipResult& r = results[i];
        auto m = natmo::LoadMotionFile(entries[i].path, mo);
        auto s = m.ok() ? natmo::ScoreMotion(ens, *m) : natmo::Result<natmo::ClipScore>(m.status());
        if (!s.ok()) {
          r.error = s.status().ToString();
        } else {
          r.ok = true;
          r.score = s->score;
          r.sequence = s->sequence.score;
          r.window_z = s->window_z;
          r.tempo_z = s->tempo_z;
          r.coordination_z = s->coordination_z;
          r.smoothness_z = s->smoothness_z;
          r.dip_z = s->dip_z;
          if (s->dip_member >= 0) r.dip_member = ens.members()[s->dip_member].name;
          r.dip_frame = s->dip_frame;
          r.tempo = s->tempo;
          r.smoothness = s->smoothness;
          r.burst = s->burst;
          r.burst_z = s->burst_z;
          r.splice_z = s->splice_z;
          if (s->burst_joint >= 0) r.burst_joint = std::string(natmo::CanonicalJointName(s->burst_joint));
          r.burst_frame = s->burst_frame;
          r.pop = s->pop;
          r.pop_z = s->pop_z;
          if (s->pop_joint >= 0) r.pop_joint = std::string(natmo::CanonicalJointName(s->pop_joint));
          r.pop_frame = s->pop_frame;
          r.pop_frames = s->pop_frames;
          r.dynamics_z = s->dynamics_z;
          if (s->dynamics_member >= 0) r.dynamics_member = ens.members()[s->dynamics_member].name;
          r.dynamics_frame = s->dynamics_frame;
          r.decided_by = s->decided_by;
          r.place = s->place;
          r.place_frame = s->place_frame;
          if (s->coordination_joint >= 0) r.coordination_joint = std::string(natmo::CanonicalJointName(s->coordination_joint));
          r.coordination_frame = s->coordination_frame;
          for (const auto& ms : s->sequence.members) r.members.push_back(ms.normalized);
          const auto it = std::min_element(s->frame_score.begin(), s->frame_score.end());
          r.worst_frame = static_cast<int>(it - s->frame_score.begin());
          r.worst_frame_member = ens.members()[s->frame_worst[r.worst_frame]].name;
        }
        const size_t d = ++done;
        if (d % 200 == 0 || d == entries.size()) {
          std::lock_guard<std::mutex> lock(log_mu);
          const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          spdlog::info("{}: {}/{} clips, ETA {:.0f}s", ens.info().name, d, entries.size(), el / d * (entries.size() - d));
        }
      }
    };
    std::vector<std::thread> pool;
    for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
    for (size_t i = 0; i < entries.size(); ++i)
      if (!results[i].ok) spdlog::warn("{}: {}", entries[i].path, results[i].error);

    // Two readings of the same model: natmo's combined score and the paper's sequence score.
    for (int variant = 0; variant < 2; ++variant) {
      const std::string name = ens.info().name + (variant == 0 ? "" : " (paper score)");
      std::vector<double> scores;
      std::vector<bool> lab;
      std::vector<size_t> index;
      for (size_t i = 0; i < entries.size(); ++i) {
        if (!results[i].ok) continue;
        scores.push_back(variant == 0 ? results[i].score : results[i].sequence);
        lab.push_back(labels[i]);
        index.push_back(i);
      }
      const natmo::RocResult roc = natmo::ComputeRoc(scores, lab);
      nlohmann::json m;
      m["name"] = name;
      m["model"] = model_path;
      m["method"] = ens.info().method;
      m["ensemble"] = ens.info().ensemble;
      m["parameters"] = ens.num_parameters();
      m["auc"] = roc.auc;
      m["eer"] = roc.eer;
      m["eer_threshold"] = roc.eer_threshold;
      m["model_threshold"] = ens.info().threshold;
      m["scored"] = scores.size();
      m["failed"] = entries.size() - scores.size();
      nlohmann::json curve = nlohmann::json::array();
      for (const auto& p : roc.curve) curve.push_back({p.false_positive_rate, p.true_positive_rate});
      m["roc"] = curve;
      nlohmann::json per_cat;
      for (const auto& c : categories) {
        std::vector<double> s;
        std::vector<bool> l;
        for (size_t k = 0; k < index.size(); ++k)
          if (entries[index[k]].category == c) {
            s.push_back(scores[k]);
            l.push_back(lab[k]);
          }
        per_cat[c] = {{"clips", s.size()}, {"correct", natmo::FractionCorrect(s, l, roc.eer_threshold)}};
      }
      m["categories"] = per_cat;
      if (variant == 0) {
        // Figure 4: each member's own ROC; localization at the ensemble's EER threshold.
        nlohmann::json members = nlohmann::json::array();
        for (size_t j = 0; j < ens.members().size(); ++j) {
          if (!ens.members()[j].active) continue;
          std::vector<double> ms;
          for (size_t i : index) ms.push_back(results[i].members[j]);
          const auto mroc = natmo::ComputeRoc(ms, lab);
          nlohmann::json mc = nlohmann::json::array();
          for (const auto& p : mroc.curve) mc.push_back({p.false_positive_rate, p.true_positive_rate});
          members.push_back({{"name", ens.members()[j].name}, {"auc", mroc.auc}, {"roc", mc}});
        }
        m["members"] = members;
        for (size_t i : index)
          for (size_t j = 0; j < ens.members().size(); ++j)
            if (ens.members()[j].active && results[i].members[j] < roc.eer_threshold)
              results[i].flagged.push_back(ens.members()[j].name);
        // Heat map data (Figure 5): members x clips.
        std::ofstream heat(fs::path(out) / fmt::format("heatmap_{}.csv", methods.size()));
        heat << "path,category";
        for (const auto& mem : ens.members()) heat << "," << mem.name;
        heat << "\n";
        for (size_t i : index) {
          heat << entries[i].path << "," << entries[i].category;
          for (double v : results[i].members) heat << "," << (std::isfinite(v) ? v : 0.0);
          heat << "\n";
        }
        // Worst clips per category with their localization.
        nlohmann::json worst;
        for (const auto& c : categories) {
          std::vector<size_t> in_cat;
          for (size_t i : index)
            if (entries[i].category == c) in_cat.push_back(i);
          std::sort(in_cat.begin(), in_cat.end(), [&](size_t a, size_t b) { return results[a].score < results[b].score; });
          nlohmann::json list = nlohmann::json::array();
          for (size_t k = 0; k < std::min<size_t>(std::max(3, clip_pages), in_cat.size()); ++k) {
            const auto& r = results[in_cat[k]];
            list.push_back({{"path", entries[in_cat[k]].path}, {"score", r.score}, {"flagged", r.flagged},
                            {"worst_frame", r.worst_frame}, {"worst_frame_member", r.worst_frame_member},
                            {"parameters", entries[in_cat[k]].parameters}});
          }
          worst[c] = list;
        }
        if (methods.empty() && clip_pages > 0) {
          for (auto& [c, list] : worst.items())
            if (list.size() > static_cast<size_t>(clip_pages)) list.erase(list.begin() + clip_pages, list.end());
          fs::create_directories(fs::path(out) / "clips");
          WriteWorstClipPages(model_path, *bundle, ens, amc_rate, out, &worst);
        }
        m["worst_clips"] = worst;
      }
      for (size_t k = 0; k < index.size(); ++k) {
        const size_t i = index[k];
        std::string flagged;
        for (const auto& f : results[i].flagged) flagged += (flagged.empty() ? "" : ";") + f;
        csv << fmt::format("{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{},{},{},{},{},{},{},{},{},{},{:.6f},{},{},{}\n",
                           name, entries[i].path, entries[i].natural ? "natural" : "unnatural", entries[i].category,
                           scores[k], results[i].sequence, results[i].window_z, results[i].tempo_z,
                           results[i].coordination_z, results[i].smoothness_z, results[i].dip_z, results[i].burst_z,
                           results[i].splice_z, results[i].pop, results[i].pop_z, results[i].coordination_joint,
                           results[i].coordination_frame, results[i].dip_member, results[i].dip_frame,
                           results[i].burst_joint, results[i].burst_frame, results[i].pop_joint, results[i].pop_frame,
                           scores[k] >= roc.eer_threshold ? 1 : 0, variant == 0 ? flagged : "", results[i].dynamics_z,
                           results[i].dynamics_member, results[i].dynamics_frame, results[i].decided_by);
        if (variant == 0)
          clips_json.push_back({{"method", name}, {"path", entries[i].path}, {"label", entries[i].natural ? "natural" : "unnatural"},
                                {"category", entries[i].category}, {"score", results[i].score},
                                {"sequence_score", results[i].sequence}, {"window_z", results[i].window_z},
                                {"tempo_z", results[i].tempo_z}, {"coordination_z", results[i].coordination_z},
                                {"smoothness_z", results[i].smoothness_z}, {"dip_z", results[i].dip_z},
                                {"dip_member", results[i].dip_member}, {"dip_frame", results[i].dip_frame},
                                {"tempo", results[i].tempo}, {"smoothness", results[i].smoothness},
                                {"burst", results[i].burst},
                                {"burst_z", results[i].burst_z}, {"splice_z", results[i].splice_z},
                                {"burst_joint", results[i].burst_joint}, {"burst_frame", results[i].burst_frame},
                                {"pop", results[i].pop}, {"pop_z", results[i].pop_z},
                                {"pop_joint", results[i].pop_joint}, {"pop_frame", results[i].pop_frame},
                                {"pop_frames", results[i].pop_frames},
                                {"dynamics_z", results[i].dynamics_z}, {"dynamics_member", results[i].dynamics_member},
                                {"dynamics_frame", results[i].dynamics_frame},
                                {"decided_by", results[i].decided_by}, {"place", results[i].place},
                                {"place_frame", results[i].place_frame},
                                {"worst_frame", results[i].worst_frame},
                                {"worst_frame_member", results[i].worst_frame_member},
                                {"coordination_joint", results[i].coordination_joint},
                                {"coordination_frame", results[i].coordination_frame},
                                {"members", results[i].members},
                                {"verdict", scores[k] >= roc.eer_threshold ? "natural" : "unnatural"},
                                {"flagged", results[i].flagged}});
      }
      spdlog::info("{}: AUC {:.3f}, EER {:.3f} at threshold {:.3f}", name, roc.auc, roc.eer, roc.eer_threshold);
      methods.push_back(m);
    }
  }
  report["methods"] = methods;
  std::ofstream(fs::path(out) / "report.json") << report.dump(1) << "\n";
  std::ofstream(fs::path(out) / "scores.json") << clips_json.dump(1) << "\n";
  // Table 1 layout in Markdown.
  std::ofstream md(fs::path(out) / "report.md");
  md << "# natmo evaluation\n\nManifest `" << manifest_path << "`, " << entries.size()
     << " clips. Fraction classified correctly at each method's equal-error threshold.\n\n| Method |";
  for (const auto& c : categories) md << " " << c << " |";
  md << " AUC | EER | Parameters |\n|---|";
  for (size_t i = 0; i < categories.size() + 3; ++i) md << "---|";
  md << "\n";
  for (const auto& m : methods) {
    md << "| " << m["name"].get<std::string>() << " |";
    for (const auto& c : categories) {
      const auto& pc = m["categories"][c];
      md << fmt::format(" {:.2f} ({}) |", pc["correct"].get<double>(), pc["clips"].get<size_t>());
    }
    md << fmt::format(" {:.3f} | {:.3f} | {} |\n", m["auc"].get<double>(), m["eer"].get<double>(), m["parameters"].get<int64_t>());
  }
  md << "\n## Worst clips per category (first method)\n\nEach name opens the clip's page (3-D playback coloured by "
        "score, timeline, heat map); all of them: [clips/index.html](clips/index.html).\n\n";
  if (!methods.empty() && methods[0].contains("worst_clips"))
    for (const auto& [c, list] : methods[0]["worst_clips"].items())
      for (const auto& w : list)
        md << fmt::format("- {} {}: score {:.2f}, flagged {}, worst window ends at frame {} ({})\n", c,
                          w.contains("page") ? fmt::format("[`{}`]({})", fs::path(w["path"].get<std::string>()).filename().string(),
                                                           w["page"].get<std::string>())
                                             : fmt::format("`{}`", fs::path(w["path"].get<std::string>()).filename().string()),
                          w["score"].get<double>(),
                          w["flagged"].dump(), w["worst_frame"].get<int>(), w["worst_frame_member"].get<std::string>());
  md.close();
  if (plot) {
    const fs::path script = fs::path(NATMO_SOURCE_DIR) / "scripts" / "plot-eval";
    const std::string cmd = "/usr/bin/python3 " + script.string() + " " + out;
    if (std::system(cmd.c_str()) != 0) spdlog::warn("plots were not drawn ({} failed)", cmd);
  }
  spdlog::info("report in {}/report.md", out);
  return 0;
}
