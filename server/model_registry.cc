#include "server/model_registry.h"

#include <spdlog/spdlog.h>
#include <sys/stat.h>

#include <chrono>
#include <ctime>
#include <filesystem>

#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "core/features/groups.h"

namespace natmo::server {
namespace fs = std::filesystem;

namespace {
std::string NowUtc() {
  const std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}
}  // namespace

v1::ModelInfo DescribeModel(const Ensemble& e, const v1::ModelBundle& b, const std::string& source) {
  v1::ModelInfo info;
  info.set_name(e.info().name);
  info.set_version(e.info().version);
  info.set_method(e.info().method);
  info.set_ensemble(e.info().ensemble);
  info.set_profile(e.canonical_body() ? "canonical" : e.profile().name);
  info.set_feature_layout(e.info().feature_layout);
  info.set_threshold(e.info().threshold);
  info.set_threshold_source(e.info().threshold_source);
  for (const Member& m : e.members()) {
    auto* mi = info.add_members();
    mi->set_name(m.name);
    mi->set_kind(m.group_id >= 0 ? std::string(GroupKindName(FeatureGroups()[m.group_id].kind)) : "all");
    mi->set_active(m.active);
    if (m.model) {
      mi->set_parameters(m.model->num_parameters());
      mi->set_input_dims(m.model->dims());
    }
    mi->set_mean(m.norm.mean);
    mi->set_stddev(m.norm.stddev);
  }
  info.set_parameters(e.num_parameters());
  info.set_source(source);
  info.set_loaded_at(NowUtc());
  const auto& p = b.provenance();
  info.set_data_digest(p.data_digest());
  info.set_training_frames(p.frames());
  info.set_training_files(p.files());
  info.set_seed(p.seed());
  info.set_training_seconds(p.wall_seconds());
  info.set_code_version(p.code_version());
  for (const auto& r : p.data_roots()) info.add_data_roots(r);
  info.set_command_line(p.command_line());
  info.set_training_performers(p.performers());
  info.set_calibration_files(p.calibration_files());
  info.set_calibration_performers(p.calibration_performers());
  info.set_calibration_by_performer(p.calibration_by_performer());
  const double rate = b.frame_rate() > 0 ? b.frame_rate() : 30.0;
  info.set_training_minutes(static_cast<double>(p.frames()) / rate / 60.0);
  info.set_calibration_minutes(static_cast<double>(p.calibration_frames()) / rate / 60.0);
  info.set_data_description(p.description());
  return info;
}

ModelRegistry::ModelRegistry(Options options)
    : options_(std::move(options)), snapshot_(std::make_shared<Snapshot>()) {}

Result<std::shared_ptr<const LoadedModel>> ModelRegistry::LoadBytes(const std::string& bytes,
                                                                    const std::string& source) const {
  NATMO_ASSIGN_OR_RETURN(v1::ModelBundle bundle, ParseBundle(bytes, source));
  NATMO_ASSIGN_OR_RETURN(std::shared_ptr<const Ensemble> e, BuildEnsemble(bundle, source));
  auto lm = std::make_shared<LoadedModel>();
  lm->ensemble = e;
  lm->info = DescribeModel(*e, bundle, source);
  return std::shared_ptr<const LoadedModel>(lm);
}

ReloadReport ModelRegistry::Reload() {
  std::lock_guard<std::mutex> reload_lock(reload_mu_);
  ReloadReport report;
  std::shared_ptr<const Snapshot> current;
  {
    std::lock_guard<std::mutex> lock(mu_);
    current = snapshot_;
  }
  auto next = std::make_shared<Snapshot>(*current);
  if (current->empty() && !options_.embedded_bytes.empty()) {
    auto lm = LoadBytes(options_.embedded_bytes, "embedded");
    if (lm.ok()) {
      (*next)[(*lm)->info.name()][(*lm)->info.version()] = *lm;
      std::lock_guard<std::mutex> lock(mu_);
      if (default_name_.empty()) default_name_ = (*lm)->info.name();
      ++report.loaded;
    } else {
      report.errors.push_back(lm.status().ToString());
      ++report.failed;
    }
  }
  std::map<std::string, FileState> seen;
  if (!options_.model_dir.empty()) {
    std::error_code ec;
    std::vector<std::string> paths;
    for (auto it = fs::recursive_directory_iterator(options_.model_dir, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec))
      if (it->is_regular_file() && it->path().extension() == ".natmo") paths.push_back(it->path().string());
    if (ec) {
      report.errors.push_back(options_.model_dir + ": " + ec.message());
      ++report.failed;
    }
    std::sort(paths.begin(), paths.end());
    for (const auto& path : paths) {
      struct stat st {};
      if (::stat(path.c_str(), &st) != 0) continue;
      FileState fsx;
      fsx.mtime_ns = static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
      fsx.size = static_cast<uint64_t>(st.st_size);
      auto old = files_.find(path);
      if (old != files_.end() && old->second.mtime_ns == fsx.mtime_ns && old->second.size == fsx.size) {
        seen[path] = old->second;
        continue;
      }
      auto bytes = ReadFile(path);
      Result<std::shared_ptr<const LoadedModel>> lm =
          bytes.ok() ? LoadBytes(*bytes, path) : Result<std::shared_ptr<const LoadedModel>>(bytes.status());
      if (!lm.ok()) {
        // A failed load changes nothing: the previous contents of this path keep serving.
        spdlog::error("model load failed, keeping what was serving: {}", lm.status().ToString());
        report.errors.push_back(lm.status().ToString());
        ++report.failed;
        if (old != files_.end()) seen[path] = old->second;
        continue;
      }
      if (old != files_.end() && (old->second.name != (*lm)->info.name() || old->second.version != (*lm)->info.version())) {
        auto& versions = (*next)[old->second.name];
        versions.erase(old->second.version);
        if (versions.empty()) next->erase(old->second.name);
      }
      fsx.name = (*lm)->info.name();
      fsx.version = (*lm)->info.version();
      (*next)[fsx.name][fsx.version] = *lm;
      seen[path] = fsx;
      ++report.loaded;
      spdlog::info("loaded model {} version {} from {} ({} members, threshold {:.3f})", fsx.name, fsx.version, path,
                   (*lm)->info.members_size(), (*lm)->info.threshold());
    }
  }
  // Files that disappeared retire their model (the embedded one stays).
  for (const auto& [path, st] : files_) {
    if (seen.count(path)) continue;
    auto it = next->find(st.name);
    if (it != next->end() && it->second.count(st.version) && it->second.at(st.version)->info.source() == path) {
      it->second.erase(st.version);
      if (it->second.empty()) next->erase(it);
      ++report.removed;
      spdlog::info("retired model {} version {} ({} is gone)", st.name, st.version, path);
    }
  }
  files_ = std::move(seen);
  {
    // Get() reads the default name and the snapshot under mu_: publish both together.
    std::lock_guard<std::mutex> lock(mu_);
    if (default_name_.empty()) default_name_ = options_.default_name;
    if (default_name_.empty() && !next->empty()) default_name_ = next->begin()->first;
    snapshot_ = std::move(next);
  }
  return report;
}

Result<std::shared_ptr<const LoadedModel>> ModelRegistry::Get(const v1::ModelSpec& spec) const {
  std::shared_ptr<const Snapshot> snap;
  std::string def;
  {
    std::lock_guard<std::mutex> lock(mu_);
    snap = snapshot_;
    def = options_.default_name.empty() ? default_name_ : options_.default_name;
  }
  const std::string name = spec.name().empty() ? def : spec.name();
  auto it = snap->find(name);
  if (it == snap->end() || it->second.empty()) {
    std::string names;
    for (const auto& [n, v] : *snap) names += (names.empty() ? "" : ", ") + n;
    return NotFound("no model '" + name + "' is loaded (loaded: " + (names.empty() ? "none" : names) + ")");
  }
  if (spec.version() == 0) return it->second.rbegin()->second;
  auto v = it->second.find(spec.version());
  if (v == it->second.end())
    return NotFound("model '" + name + "' has no version " + std::to_string(spec.version()) + " (newest " +
                    std::to_string(it->second.rbegin()->first) + ")");
  return v->second;
}

std::vector<std::shared_ptr<const LoadedModel>> ModelRegistry::List() const {
  std::shared_ptr<const Snapshot> snap;
  {
    std::lock_guard<std::mutex> lock(mu_);
    snap = snapshot_;
  }
  std::vector<std::shared_ptr<const LoadedModel>> out;
  for (const auto& [n, versions] : *snap)
    for (const auto& [v, m] : versions) out.push_back(m);
  return out;
}

size_t ModelRegistry::size() const { return List().size(); }

}  // namespace natmo::server
