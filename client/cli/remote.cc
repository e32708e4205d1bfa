#include "client/cli/remote.h"

#include "core/features/features.h"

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

Result<std::vector<v1::Frame>> FramesFromMotion(const Motion& motion, const SkeletonProfile& profile) {
  NATMO_ASSIGN_OR_RETURN(ProfileMatch match, MatchProfile(profile, motion.skeleton));
  std::vector<v1::Frame> out(motion.num_frames);
  for (int f = 0; f < motion.num_frames; ++f) {
    // Root world pose via the canonical reduction; joints as the skeleton stores them.
    const CanonicalFrame cf = ToCanonicalFrame(motion, f, match);
    v1::Frame& fr = out[f];
    fr.mutable_root_position()->set_x(cf.root_position.x());
    fr.mutable_root_position()->set_y(cf.root_position.y());
    fr.mutable_root_position()->set_z(cf.root_position.z());
    auto* rr = fr.mutable_root_rotation();
    rr->set_w(cf.root_rotation.w());
    rr->set_x(cf.root_rotation.x());
    rr->set_y(cf.root_rotation.y());
    rr->set_z(cf.root_rotation.z());
    for (int c = 0; c < kNumCanonicalJoints; ++c) {
      const Eigen::Quaterniond q =
          match.joints[c] >= 0 ? motion.rotation(f, match.joints[c]) : profile.reference[c];
      auto* j = fr.add_joints();
      j->set_w(q.w());
      j->set_x(q.x());
      j->set_y(q.y());
      j->set_z(q.z());
    }
  }
  return out;
}

}  // namespace natmo::cli
