// The daemon's models: every bundle under a directory (models/<name>/<version>/*.natmo
// or any *.natmo; name and version come from the bundle) plus an optional embedded
// default. Reload follows TF Serving's availability-preserving policy: a new version is
// loaded before the old one is retired, a failed load changes nothing, and a request
// holds a shared_ptr<const LoadedModel> for the length of one call.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/ensemble/ensemble.h"
#include "natmo/v1/model_bundle.pb.h"
#include "natmo/v1/naturalness.pb.h"

namespace natmo::server {

struct LoadedModel {
  std::shared_ptr<const Ensemble> ensemble;
  v1::ModelInfo info;
};

struct ReloadReport {
  int loaded = 0;
  int failed = 0;
  int removed = 0;
  std::vector<std::string> errors;
};

class ModelRegistry {
 public:
  struct Options {
    std::string model_dir;         // empty: only the embedded model
    std::string default_name;      // empty: the embedded model's, else the first name
    std::string embedded_bytes;    // a bundle compiled into the binary; empty = none
  };
  explicit ModelRegistry(Options options);

  // (Re)scans the directory. Thread-safe; concurrent Get() calls see either the old or
  // the new set, never a mix. Cost: one file read + parse per new or changed file.
  ReloadReport Reload();
  // The model for a spec (empty name = default, version 0 = newest). NOT_FOUND lists what is loaded.
  Result<std::shared_ptr<const LoadedModel>> Get(const v1::ModelSpec& spec) const;
  std::vector<std::shared_ptr<const LoadedModel>> List() const;
  size_t size() const;

 private:
  using Versions = std::map<int64_t, std::shared_ptr<const LoadedModel>>;
  using Snapshot = std::map<std::string, Versions>;
  struct FileState {
    int64_t mtime_ns = 0;
    uint64_t size = 0;
    std::string name;
    int64_t version = 0;
  };
  Result<std::shared_ptr<const LoadedModel>> LoadBytes(const std::string& bytes, const std::string& source) const;

  Options options_;
  mutable std::mutex mu_;
  std::shared_ptr<const Snapshot> snapshot_;
  std::map<std::string, FileState> files_;  // path -> what it held when loaded
  std::mutex reload_mu_;                    // one reload at a time
  std::string default_name_;                // guarded by mu_
};

// ModelInfo for a bundle (what ListModels/GetModel return).
v1::ModelInfo DescribeModel(const Ensemble& ensemble, const v1::ModelBundle& bundle, const std::string& source);

}  // namespace natmo::server
