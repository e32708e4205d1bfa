// natmo-train: the offline training job. Reads natural motion, fits an ensemble (or a
// single full-feature model) of one family and writes a model bundle atomically.
//   natmo-train --data DIR... --method hmm --out model.natmo
//   natmo-train --data DIR... --method hmm --member 7 --out part-7.natmo   (one member)
//   natmo-train merge --data DIR... --out model.natmo part-*.natmo
//   natmo-train combine --data DIR... --out mixed.natmo slds-single.natmo hmm-ensemble.natmo
//   natmo-train recalibrate --data DIR... --out new.natmo old.natmo   (the members kept)
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <unistd.h>

#include <chrono>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/bundle/bundle_io.h"
#include "core/features/groups.h"
#include "core/motion/reader.h"
#include "core/train/trainer.h"

namespace {

constexpr int kExitOk = 0;
constexpr int kExitError = 2;

int Fail(const natmo::Status& s) {
  spdlog::error("{}", s.ToString());
  return kExitError;
}

nlohmann::json Summary(const natmo::v1::ModelBundle& b, const std::string& out) {
  nlohmann::json j;
  j["out"] = out;
  j["name"] = b.name();
  j["version"] = b.version();
  j["method"] = b.method();
  j["ensemble"] = b.ensemble();
  j["threshold"] = b.threshold();
  j["frames"] = b.provenance().frames();
  j["files"] = b.provenance().files();
  j["wall_seconds"] = b.provenance().wall_seconds();
  j["data_digest"] = b.provenance().data_digest();
  nlohmann::json members = nlohmann::json::array();
  for (const auto& m : b.members())
    members.push_back({{"group", m.group_name()},
                       {"active", m.active()},
                       {"iterations", m.training().iterations()},
                       {"converged", m.training().converged()},
                       {"log_likelihood_per_frame", m.training().final_log_likelihood_per_frame()},
                       {"seconds", m.training().seconds()},
                       {"parameters", m.num_parameters()},
                       {"pca_dims", m.pca().components().cols()}});
  j["members"] = members;
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  natmo::FixEigenBlockingForReproducibleModels();  // the same model file on every host
  CLI::App app{"natmo-train - fit naturalness models on natural motion capture (offline job)"};
  std::vector<std::string> data;
  natmo::LoadOptions load;
  natmo::TrainOptions train;
  std::string out;
  int member = -2;
  bool single = false, json = false, quiet = false;
  app.add_option("--data", data, "Directories or files of natural motion (recursive: " + natmo::ReaderExtensions() + ")")->required();
  app.add_option("--data-description", train.data_description,
                 "What the data is (recorded in the model's provenance; shown by 'natmo models')");
  app.add_option("--profile", load.profile, "Skeleton profile name or file (default: detect from the first file)");
  app.add_option("--asf", load.motion.asf_path, "Skeleton for .amc files (default: the .asf beside each)");
  app.add_option("--amc-rate", load.motion.amc_frame_rate, "Capture rate of .amc files in Hz")->capture_default_str();
  app.add_option("--method", train.method, "Model family")->check(CLI::IsMember({"nb", "mog", "hmm", "slds"}))->capture_default_str();
  app.add_flag("--single", single, "One full-feature (151-D) model instead of the 26-member ensemble");
  app.add_option("--states", train.states, "HMM/SLDS states for every member (default: paper's 180/60, 50/5)");
  app.add_option("--components", train.components, "MoG components (default 500)");
  app.add_option("--buckets", train.buckets, "Naive Bayes buckets")->capture_default_str();
  app.add_option("--threads", train.threads, "Members trained in parallel")->capture_default_str();
  app.add_option("--seed", train.seed, "Random seed; equal seeds give equal models")->capture_default_str();
  app.add_option("--max-iterations", train.fit.max_iterations, "EM iterations at most")->capture_default_str();
  app.add_option("--tolerance", train.fit.tolerance, "Stop when log-likelihood/frame gains less")->capture_default_str();
  app.add_option("--feature-noise", train.feature_noise,
                 "Feature noise (std, ~0.3 deg at 0.003) every state/component must allow; 0 disables")
      ->capture_default_str();
  app.add_option("--window-frames", train.window_frames, "Frames (30 Hz) of the windowed per-frame score")
      ->capture_default_str();
  app.add_option("--trim", train.trim_fraction, "Fraction of each tail trimmed for the normalization statistics")
      ->capture_default_str();
  app.add_option("--calibration-fraction", load.calibration_fraction,
                 "Natural clips held out of fitting to set normalization, calibration and threshold (0 = use "
                 "the training clips, as the paper; applies from " +
                     std::to_string(natmo::kMinClipsToHoldOut) + " clips)")
      ->check(CLI::Range(0.0, 0.5))
      ->capture_default_str();
  app.add_flag("--normalize-on-training", train.normalize_members_on_training,
               "Normalize each member on the fitted clips' scores (the paper); held-out clips then set only the "
               "threshold and natmo's extra scores");
  bool refit_on_all = false;
  app.add_flag("--refit-on-all", refit_on_all,
               "After calibrating on the held-out performers, refit the members on every clip (they included) and "
               "keep that threshold and calibration (implies --normalize-on-training; training takes twice as long)");
  bool raw_pca = false;
  app.add_flag("--raw-pca", raw_pca, "PCA on raw features as in the paper (default: standardized features)");
  app.add_option("--checkpoint-dir", train.checkpoint_dir, "Save each finished member here; a rerun resumes");
  app.add_option("--member", member, "Train only this member (0-25, or -1 for the single model) into --out");
  app.add_option("--name", train.name, "Bundle name (default <profile>-<method>-<ensemble|single>)");
  app.add_option("--model-version", train.version, "Bundle version (default: training start, UTC seconds)");
  app.add_option("--out", out, "Model file to write (atomically)")->required();
  bool reproducible = false;
  app.add_flag("--reproducible", reproducible,
               "Zero the wall-clock fields so that the same data, seed and flags give byte-identical files");
  app.add_flag("--json", json, "Print a JSON summary on stdout");
  app.add_flag("-q,--quiet", quiet, "Only warnings and errors on stderr");
  std::vector<std::string> parts;
  CLI::App* merge = app.add_subcommand("merge", "Assemble a bundle from member files trained separately");
  merge->add_option("parts", parts, "Member files written with --member")->required();
  std::vector<std::string> combined;
  CLI::App* combine = app.add_subcommand(
      "combine", "One ensemble from whole model files of different families trained on the same data (min rule over all "
                 "their members), recalibrated on that data");
  combine->add_option("models", combined, "Model files to combine (two or more)")->required();
  std::string recalibrated;
  CLI::App* recalibrate = app.add_subcommand(
      "recalibrate", "The same members with this natmo's clip statistics (window, tempo, coordination, smoothness, "
                     "dip, splice) and threshold, recalibrated on the data the model was trained on: older model files "
                     "gain the tests added since, without refitting");
  recalibrate->add_option("model", recalibrated, "Model file trained on --data")->required();
  CLI11_PARSE(app, argc, argv);
  spdlog::set_default_logger(spdlog::stderr_color_mt("natmo-train"));
  if (quiet) spdlog::set_level(spdlog::level::warn);
  for (int i = 0; i < argc; ++i) train.command_line += (i ? " " : "") + std::string(argv[i]);
  train.ensemble = !single;
  train.standardize_pca = !raw_pca;
  load.threads = train.threads;

  auto data_or = natmo::LoadTrainingData(data, load);
  if (!data_or.ok()) return Fail(data_or.status());
  const natmo::TrainingData& td = *data_or;
  spdlog::info("training data: {} clips of {} performers, {} pieces, {} frames at 30 Hz ({:.1f} min), profile {}; {}",
               td.clips.size(), td.performers, td.pieces, td.frames, td.frames / 30.0 / 60.0, td.profile.name,
               td.calibration.empty()
                   ? std::string("normalization and threshold from these clips")
                   : fmt::format("{} more ({:.1f} min, {}) held out for normalization and threshold",
                                 td.calibration.size(), td.calibration_frames / 30.0 / 60.0,
                                 td.calibration_by_performer
                                     ? fmt::format("{} whole performers", td.calibration_performers)
                                     : std::string("single files")));

  if (!td.calibration.empty()) {
    // Which folders were held out, so a user can tell what the threshold was set on.
    std::map<std::string, int> held_out;
    for (const auto& c : td.calibration) ++held_out[std::filesystem::path(c.path).parent_path().string()];
    std::string list;
    for (const auto& [dir, n] : held_out) list += fmt::format("{}{} ({})", list.empty() ? "" : ", ", dir, n);
    spdlog::info("held out for calibration: {}", list);
  }

  natmo::v1::ModelBundle bundle;
  if (merge->parsed() || combine->parsed() || recalibrate->parsed()) {
    std::vector<natmo::v1::ModelBundle> loaded;
    for (const auto& p : merge->parsed() ? parts : combine->parsed() ? combined : std::vector<std::string>{recalibrated}) {
      auto b = natmo::ReadBundleFile(p);
      if (!b.ok()) return Fail(b.status());
      loaded.push_back(std::move(b).value());
    }
    auto assembled = merge->parsed()     ? natmo::MergeMemberBundles(loaded, td)
                     : combine->parsed() ? natmo::CombineBundles(loaded, td)
                                         : natmo::RecalibrationBase(loaded[0], td);
    if (!assembled.ok()) return Fail(assembled.status());
    bundle = std::move(assembled).value();
    if (!train.name.empty()) bundle.set_name(train.name);
    if (!merge->parsed()) {  // a new model: its own version and the command that made it
      bundle.set_version(train.version > 0 ? train.version : static_cast<int64_t>(std::time(nullptr)));
      bundle.mutable_provenance()->set_command_line(train.command_line);
    }
    if (auto s = natmo::SetTrainingThreshold(td, 0.05, &bundle); !s.ok()) return Fail(s);
  } else if (member != -2) {
    const auto ids = natmo::MemberIds(train);
    if (std::find(ids.begin(), ids.end(), member) == ids.end())
      return Fail(natmo::InvalidArgument("--member " + std::to_string(member) + " is not a member of this model (" +
                                         (train.ensemble ? "0-25" : "-1") + ")"));
    const auto start = std::chrono::steady_clock::now();
    auto m = natmo::TrainMember(td, member, train);
    if (!m.ok()) return Fail(m.status());
    bundle = natmo::BundleSkeleton(td, train);
    *bundle.add_members() = std::move(m).value();
    bundle.mutable_provenance()->set_wall_seconds(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  } else {
    if (refit_on_all) train.normalize_members_on_training = true;
    auto b = natmo::TrainBundle(td, train);
    if (!b.ok()) return Fail(b.status());
    bundle = std::move(b).value();
    if (refit_on_all) {
      auto refit = natmo::RefitOnAllClips(std::move(*data_or), train, bundle);  // td is not used after this
      if (!refit.ok()) return Fail(refit.status());
      bundle = std::move(refit).value();
    }
  }
  if (reproducible) {
    // Where the file goes and how much is logged are not part of what it is: drop
    // "--out PATH" and the output flags from the record.
    std::string cmd;
    for (int i = 0; i < argc; ++i) {
      const std::string arg = argv[i];
      if (arg == "--out") {
        ++i;
        continue;
      }
      if (arg == "-q" || arg == "--quiet" || arg == "-v" || arg == "--verbose" || arg == "--json") continue;
      cmd += (cmd.empty() ? "" : " ") + std::string(i == 0 ? "natmo-train" : argv[i]);
    }
    bundle.mutable_provenance()->set_command_line(cmd);
    bundle.mutable_provenance()->set_wall_seconds(0);
    bundle.mutable_provenance()->clear_created_utc();
    bundle.mutable_provenance()->clear_hostname();
    for (auto& m : *bundle.mutable_members()) m.mutable_training()->set_seconds(0);
  } else {
    char host[256] = {0};
    gethostname(host, sizeof host - 1);
    bundle.mutable_provenance()->set_hostname(host);
    const std::time_t now = std::time(nullptr);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
    bundle.mutable_provenance()->set_created_utc(buf);
  }
  if (auto s = natmo::WriteBundleFile(bundle, out); !s.ok()) return Fail(s);
  spdlog::info("wrote {} ({} members, threshold {:.3f}, {:.1f}s)", out, bundle.members_size(), bundle.threshold(),
               bundle.provenance().wall_seconds());
  if (json) std::cout << Summary(bundle, out).dump(2) << "\n";
  return kExitOk;
}
