// Options the sub-commands share: server address, TLS, deadline and model; motion-file flags.
#pragma once

#include <CLI/CLI.hpp>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/natmo_client.h"
#include "core/motion/motion.h"
#include "core/motion/motion_file.h"
#include "core/motion/profile.h"

namespace natmo::cli {

struct RemoteOptions {
  client::ClientOptions client;
  std::string model;
  int64_t model_version = 0;
  v1::ModelSpec spec() const {
    v1::ModelSpec s;
    s.set_name(model);
    s.set_version(model_version);
    return s;
  }
};

// Adds --server, --tls-ca, --tls-cert, --tls-key, --tls-server-name, --deadline, --model, --model-version.
void AddRemoteOptions(CLI::App* cmd, RemoteOptions* o);

// Adds --asf and --amc-rate, for every sub-command that reads motion files.
void AddMotionFileOptions(CLI::App* cmd, MotionFileOptions* o);


}  // namespace natmo::cli
