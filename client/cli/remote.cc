#include "client/cli/remote.h"


namespace natmo::cli {

void AddRemoteOptions(CLI::App* cmd, RemoteOptions* o) {
  cmd->add_option("--server", o->client.address, "natmo-server address host:port")->capture_default_str();
  cmd->add_option("--tls-ca", o->client.tls_ca_file, "PEM CA to verify the server (enables TLS)");
  cmd->add_option("--tls-cert", o->client.tls_cert_file, "PEM client certificate (mutual TLS)");
  cmd->add_option("--tls-key", o->client.tls_key_file, "PEM client key (mutual TLS)");
  cmd->add_option("--tls-server-name", o->client.tls_server_name, "Name expected in the server certificate");
  cmd->add_option("--deadline", o->client.deadline_seconds, "Seconds per call")->capture_default_str();
  cmd->add_option("--model", o->model, "Model name (default: the server's default)");
  cmd->add_option("--model-version", o->model_version, "Model version (default: newest)");
}

void AddMotionFileOptions(CLI::App* cmd, MotionFileOptions* o) {
  cmd->add_option("--asf", o->asf_path, "Skeleton for .amc files (default: the .asf beside it)");
  cmd->add_option("--amc-rate", o->amc_frame_rate, "Capture rate of .amc files in Hz")->capture_default_str();
  cmd->add_option("--animation", o->animation,
                  "Files with several animations (FBX, glTF, Collada): which, by name or index (default: the first; "
                  "'natmo inspect' lists them)");
  cmd->add_option("--sample-rate", o->sample_rate,
                  "Keyframed files (FBX, glTF, Collada): frames per second to sample at (default: the file's rate, "
                  "else its keys', else 30)")
      ->check(CLI::PositiveNumber);
}

}  // namespace natmo::cli
