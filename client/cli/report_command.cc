// natmo report: HTML pages that play each clip and paint what looks wrong (issue 8).
// Offline with a model file, or through a daemon with --server; both render the page
// from the same ScoreSequenceResponse + ModelInfo, so the pages agree.
#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "client/cli/commands.h"
#include "client/cli/remote.h"
#include "client/report/clip_report.h"
#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "core/motion/motion_file.h"
#include "core/motion/reader.h"
#include "server/conversions.h"
#include "server/model_registry.h"

namespace natmo::cli {
namespace {

struct ReportOptions {
  RemoteOptions remote;
  std::vector<std::string> files;
  std::string model_file, out_dir, title = "natmo report";
  MotionFileOptions motion;
  bool json = false;
  bool server_given = false;
};

// Scores one clip and returns what the page needs, offline or remotely.
class Scorer {
 public:
  virtual ~Scorer() = default;
  virtual const v1::ModelInfo& model() const = 0;
  virtual Result<v1::ScoreSequenceResponse> Score(const std::string& path, const Motion& motion) = 0;
};

class OfflineScorer : public Scorer {
 public:
  static Result<std::unique_ptr<Scorer>> Open(const std::string& path) {
    NATMO_ASSIGN_OR_RETURN(v1::ModelBundle bundle, ReadBundleFile(path));
    NATMO_ASSIGN_OR_RETURN(std::shared_ptr<const Ensemble> e, BuildEnsemble(bundle, path));
    auto s = std::make_unique<OfflineScorer>();
    s->info_ = server::DescribeModel(*e, bundle, path);
    s->ensemble_ = std::move(e);
    return std::unique_ptr<Scorer>(std::move(s));
  }
  const v1::ModelInfo& model() const override { return info_; }
  Result<v1::ScoreSequenceResponse> Score(const std::string&, const Motion& motion) override {
    v1::ScoreOptions so;
    so.set_member_frames(true);
    return server::ScoreMotionResponse(*ensemble_, motion, so);
  }

 private:
  std::shared_ptr<const Ensemble> ensemble_;
  v1::ModelInfo info_;
};

class RemoteScorer : public Scorer {
 public:
  static Result<std::unique_ptr<Scorer>> Open(const ReportOptions& o) {
    auto s = std::make_unique<RemoteScorer>();
    NATMO_ASSIGN_OR_RETURN(s->client_, client::Client::Connect(o.remote.client));
    NATMO_ASSIGN_OR_RETURN(s->info_, s->client_->GetModel(o.remote.spec()));
    s->options_ = o;
    return std::unique_ptr<Scorer>(std::move(s));
  }
  const v1::ModelInfo& model() const override { return info_; }
  Result<v1::ScoreSequenceResponse> Score(const std::string& path, const Motion&) override {
    v1::ScoreSequenceRequest req;
    NATMO_ASSIGN_OR_RETURN(*req.mutable_clip(), client::ClipFromFile(path, options_.motion));
    // Pin the version GetModel described, so a reload between clips cannot mix models.
    req.mutable_model()->set_name(info_.name());
    req.mutable_model()->set_version(info_.version());
    req.mutable_options()->set_member_frames(true);
    return client_->Score(req);
  }

 private:
  std::unique_ptr<client::Client> client_;
  v1::ModelInfo info_;
  ReportOptions options_;
};

int RunReport(ReportOptions o) {
  if (o.model_file.empty() && !o.server_given && !o.remote.model.empty()) std::swap(o.model_file, o.remote.model);
  auto scorer = o.model_file.empty() ? RemoteScorer::Open(o) : OfflineScorer::Open(o.model_file);
  if (!scorer.ok()) {
    std::cerr << "natmo report: " << scorer.status().ToString() << "\n";
    return kExitError;
  }
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(o.out_dir) / "clips", ec);
  if (ec) {
    std::cerr << "natmo report: cannot create " << o.out_dir << "/clips: " << ec.message() << "\n";
    return kExitError;
  }
  const v1::ModelInfo& model = (*scorer)->model();
  std::vector<report::IndexEntry> index;
  std::vector<std::string> taken;
  nlohmann::json out = nlohmann::json::array();
  int rc = kExitOk;
  for (const auto& path : o.files) {
    report::IndexEntry entry;
    entry.title = path;
    Status status = [&]() -> Status {
      NATMO_ASSIGN_OR_RETURN(Motion motion, LoadMotionFile(path, o.motion));
      NATMO_ASSIGN_OR_RETURN(v1::ScoreSequenceResponse r, (*scorer)->Score(path, motion));
      return report::WriteClipPage({path, &motion, &r, &model, "../index.html"},
                                   (std::filesystem::path(o.out_dir) / "clips").string(),
                                   report::PageFileName(path, &taken), "clips/", &entry);
    }();
    if (!status.ok()) {
      entry.error = status.ToString();
      rc = kExitError;
      std::cerr << "natmo report: " << entry.error << "\n";
    } else if (!entry.natural && rc == kExitOk) {
      rc = kExitUnnatural;
    }
    nlohmann::json j = {{"file", path}};
    if (!entry.error.empty()) j["error"] = entry.error;
    else j.update({{"page", (std::filesystem::path(o.out_dir) / entry.href).string()}, {"score", entry.score},
                   {"natural", entry.natural}, {"flagged", entry.flagged}});
    out.push_back(j);
    if (!o.json && entry.error.empty())
      fmt::print("{:<9} {:8.2f}  {}  -> {}\n", entry.natural ? "natural" : "UNNATURAL", entry.score, path,
                 (std::filesystem::path(o.out_dir) / entry.href).string());
    index.push_back(std::move(entry));
  }
  const std::string index_path = (std::filesystem::path(o.out_dir) / "index.html").string();
  if (Status s = WriteFileAtomic(index_path, report::RenderIndexPage(o.title, model, index)); !s.ok()) {
    std::cerr << "natmo report: " << s.ToString() << "\n";
    return kExitError;
  }
  if (o.json) std::cout << nlohmann::json({{"index", index_path}, {"clips", out}}).dump(2) << "\n";
  else fmt::print("index: {}\n", index_path);
  return rc;
}

}  // namespace

void AddReportCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<ReportOptions>();
  CLI::App* cmd = app.add_subcommand(
      "report", "HTML pages that play each clip in 3-D with its joints coloured by score, plus an index "
                "(exit 0 all natural, 1 some unnatural, 2 error)");
  cmd->add_option("files", o->files, "Motion files (" + ReaderExtensions() + ")")->required();
  AddRemoteOptions(cmd, &o->remote);
  cmd->get_option("--model")->description(
      "Offline: a model bundle file. With --server: the served model's name (default: the server's default)");
  cmd->add_option("--model-file", o->model_file, "Score offline with this model bundle (same as --model FILE)");
  cmd->add_option("-o,--out", o->out_dir, "Output directory (index.html, clips/*.html)")->required();
  cmd->add_option("--title", o->title, "Index page heading")->capture_default_str();
  AddMotionFileOptions(cmd, &o->motion);
  cmd->add_flag("--json", o->json, "Print the pages written and their scores as JSON");
  cmd->callback([o, cmd, exit_code] {
    o->server_given = cmd->get_option("--server")->count() > 0;
    *exit_code = RunReport(*o);
  });
}

}  // namespace natmo::cli
