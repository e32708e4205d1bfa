// natmo score | stream | transitions | models | health: the remote (and offline score) commands.
#include <fmt/format.h>
#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>

#include "client/cli/commands.h"
#include "client/cli/remote.h"
#include "core/bundle/bundle_io.h"
#include "core/common/file_util.h"
#include "core/motion/motion_file.h"
#include "core/motion/reader.h"
#include "server/conversions.h"

namespace natmo::cli {
namespace {

std::string ToJson(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.add_whitespace = false;
  o.always_print_primitive_fields = true;
  o.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, o);
  return out;
}

int Error(const std::string& cmd, const Status& s) {
  std::cerr << "natmo " << cmd << ": " << s.ToString() << "\n";
  return kExitError;
}

Result<std::unique_ptr<client::Client>> Connect(const RemoteOptions& o) { return client::Client::Connect(o.client); }

// ----- score -------------------------------------------------------------------------
struct ScoreOptions {
  RemoteOptions remote;
  std::vector<std::string> files;
  std::string model_file;  // offline
  MotionFileOptions motion;
  bool json = false, frames = false, members = false;
};

Result<v1::ScoreSequenceResponse> ScoreOffline(const Ensemble& e, const std::string& path, const ScoreOptions& o) {
  NATMO_ASSIGN_OR_RETURN(Motion m, LoadMotionFile(path, o.motion));
  v1::ScoreOptions so;
  so.set_omit_frames(!o.frames);
  so.set_member_frames(o.members);
  auto r = server::ScoreMotionResponse(e, m, so);
  if (!r.ok()) return r.status().WithContext(path);  // as the daemon names the clip
  return r;
}

void PrintScoreTable(const std::string& file, const v1::ScoreSequenceResponse& r, bool members) {
  fmt::print("{}\n  {} (score {:.2f}, threshold {:.2f}; model {} v{}; {} frames at 30 Hz)\n", file,
             r.natural() ? "natural" : "UNNATURAL", r.score(), r.threshold(), r.model_name(), r.model_version(),
             r.frames_scored());
  fmt::print("  worst {}; windowed minimum {:.2f} over {} frames\n", r.worst_member(), r.window_score(), r.window_frames());
  // What decided the verdict, and where it points.
  if (!r.decided_by().empty())
    fmt::print("  decided by the {} test{}\n", r.decided_by(),
               r.place().empty() ? std::string()
               : r.place_frame() >= 0
                   ? fmt::format(": {} at {:.2f} s (frame {})", r.place(), r.place_frame() / 30.0, r.place_frame())
                   : fmt::format(": {} (the whole clip)", r.place()));
  // Where the clip is least like itself: the member and time of its deepest dip.
  if (!r.dip_member().empty())
    fmt::print("  deepest dip {} at {:.2f} s (frame {}), z {:.2f}\n", r.dip_member(), r.dip_frame() / 30.0, r.dip_frame(),
               r.dip_z());
  // Where most of the body snaps at once (the splice test; z of the burst and of it joined with the dip).
  if (!r.burst_joint().empty())
    fmt::print("  largest burst at {:.2f} s (frame {}, most in {}), burst z {:.2f}, splice z {:.2f}\n", r.burst_frame() / 30.0,
               r.burst_frame(), r.burst_joint(), r.burst_z(), r.splice_z());
  // Where one segment leaves its path for a few frames and comes back (the pop test).
  if (!r.pop_joint().empty())
    fmt::print("  largest pop {:.1f} deg in {} at {:.2f} s (frame {}, {} frame(s)), pop z {:.2f}\n", r.pop(), r.pop_joint(),
               r.pop_frame() / 30.0, r.pop_frame(), r.pop_frames(), r.pop_z());
  // Where the past predicts the next frame worst (the dynamics test).
  if (!r.dynamics_member().empty())
    fmt::print("  least predictable frame in {} at {:.2f} s (frame {}), dynamics z {:.2f}\n", r.dynamics_member(),
               r.dynamics_frame() / 30.0, r.dynamics_frame(), r.dynamics_z());
  if (r.flagged_size()) {
    fmt::print("  flagged:");
    for (const auto& f : r.flagged()) fmt::print(" {}", f);
    fmt::print("\n");
  }
  if (members)
    for (const auto& m : r.members())
      if (m.active()) fmt::print("    {:<12} {:<9} {:8.2f}{}\n", m.name(), m.kind(), m.score(), m.flagged() ? "  <" : "");
  for (const auto& w : r.warnings()) fmt::print("  warning: {}\n", w);
}

int RunScore(const ScoreOptions& o) {
  std::shared_ptr<const Ensemble> offline;
  std::unique_ptr<client::Client> remote;
  if (!o.model_file.empty()) {
    auto e = LoadEnsembleFile(o.model_file);
    if (!e.ok()) return Error("score", e.status());
    offline = *e;
  } else {
    auto c = Connect(o.remote);
    if (!c.ok()) return Error("score", c.status());
    remote = std::move(c).value();
  }
  int rc = kExitOk;
  nlohmann::json all = nlohmann::json::array();
  for (const auto& f : o.files) {
    Result<v1::ScoreSequenceResponse> r = Status(StatusCode::kInternal, "unset");
    if (offline) {
      r = ScoreOffline(*offline, f, o);
    } else {
      v1::ScoreSequenceRequest req;
      auto clip = client::ClipFromFile(f, o.motion);
      if (!clip.ok()) {
        r = clip.status();
      } else {
        *req.mutable_clip() = *clip;
        *req.mutable_model() = o.remote.spec();
        req.mutable_options()->set_omit_frames(!o.frames);
        req.mutable_options()->set_member_frames(o.members);
        r = remote->Score(req);
      }
    }
    if (!r.ok()) {
      rc = kExitError;
      if (o.json) all.push_back({{"file", f}, {"error", r.status().ToString()}});
      else std::cerr << "natmo score: " << r.status().ToString() << "\n";
      continue;
    }
    if (!r->natural() && rc == kExitOk) rc = kExitUnnatural;
    if (o.json) {
      nlohmann::json j = nlohmann::json::parse(ToJson(*r));
      j["file"] = f;
      all.push_back(j);
    } else {
      PrintScoreTable(f, *r, true);
    }
  }
  if (o.json) std::cout << all.dump(2) << "\n";
  return rc;
}

// ----- stream ------------------------------------------------------------------------
struct StreamOptions {
  RemoteOptions remote;
  std::string file;
  MotionFileOptions motion;
  bool fast = false, json = false;
};

int RunStream(const StreamOptions& o) {
  auto c = Connect(o.remote);
  if (!c.ok()) return Error("stream", c.status());
  auto info = (*c)->GetModel(o.remote.spec());
  if (!info.ok()) return Error("stream", info.status());
  auto motion = LoadMotionFile(o.file, o.motion);
  if (!motion.ok()) return Error("stream", motion.status());
  auto converted = client::FramesForModel(*motion, *info);
  if (!converted.ok()) return Error("stream", converted.status().WithContext(o.file));
  for (const auto& w : converted->warnings) spdlog::warn("{}: {}", o.file, w);
  const std::vector<v1::Frame>* frames = &converted->frames;
  v1::StreamStart start;
  *start.mutable_model() = o.remote.spec();
  start.set_profile(converted->profile_name);
  start.set_frame_rate(motion->frame_rate);
  auto session = (*c)->OpenStream(start);
  if (!session.ok()) return Error("stream", session.status());
  std::thread writer([&] {
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t i = 0; i < frames->size(); ++i) {
      if (!o.fast)
        std::this_thread::sleep_until(t0 + std::chrono::microseconds(static_cast<int64_t>(i * 1e6 / motion->frame_rate)));
      if (!(*session)->Send((*frames)[i])) break;
    }
    (*session)->CloseSend();
  });
  v1::StreamScoreResponse resp;
  bool natural = true;
  while ((*session)->Read(&resp)) {
    if (resp.has_frame()) {
      const auto& f = resp.frame();
      if (o.json) std::cout << ToJson(f) << "\n";
      else if (f.frame() % 15 == 0 || f.score() < info->threshold())
        fmt::print("frame {:5d}  window {:7.2f}  running {:7.2f}  worst {}{}\n", f.frame(), f.score(), f.running_score(),
                   f.worst_member(), f.score() < info->threshold() ? "  <" : "");
      std::cout.flush();
    } else if (resp.has_summary()) {
      natural = resp.summary().natural();
      if (o.json) std::cout << ToJson(resp.summary()) << "\n";
      else PrintScoreTable(o.file, resp.summary(), false);
    }
  }
  writer.join();
  Status s = (*session)->Finish();
  if (!s.ok()) return Error("stream", s);
  return natural ? kExitOk : kExitUnnatural;
}

// ----- transitions -------------------------------------------------------------------
struct TransitionOptions {
  RemoteOptions remote;
  std::string spec_file;
  bool json = false;
};

// Spec: {"clips": ["a.bvh", "b.bvh"], "transitions": [{"from_clip":0,"from_frame":40,"to_clip":1,"to_frame":12,"blend_frames":10}]}
int RunTransitions(const TransitionOptions& o) {
  auto text = ReadFile(o.spec_file, 1 << 24);
  if (!text.ok()) return Error("transitions", text.status());
  auto spec = nlohmann::json::parse(*text, nullptr, false);
  if (spec.is_discarded() || !spec.contains("clips") || !spec.contains("transitions"))
    return Error("transitions", InvalidArgument(o.spec_file + ": needs JSON with 'clips' (paths) and 'transitions'"));
  v1::ScoreTransitionsRequest req;
  *req.mutable_model() = o.remote.spec();
  for (const auto& p : spec["clips"]) {
    auto clip = client::ClipFromFile(p.template get<std::string>());
    if (!clip.ok()) return Error("transitions", clip.status());
    *req.add_clips() = *clip;
  }
  for (const auto& t : spec["transitions"]) {
    auto* tr = req.add_transitions();
    tr->set_from_clip(t.value("from_clip", 0));
    tr->set_from_frame(t.value("from_frame", 0));
    tr->set_to_clip(t.value("to_clip", 0));
    tr->set_to_frame(t.value("to_frame", 0));
    tr->set_blend_frames(t.value("blend_frames", 10));
    tr->set_context_frames(t.value("context_frames", 30));
  }
  auto c = Connect(o.remote);
  if (!c.ok()) return Error("transitions", c.status());
  auto r = (*c)->ScoreTransitions(req);
  if (!r.ok()) return Error("transitions", r.status());
  if (o.json) {
    std::cout << ToJson(*r) << "\n";
  } else {
    for (const auto& t : r->results())
      if (!t.error().empty()) fmt::print("#{:<4} error: {}\n", t.index(), t.error());
      else fmt::print("#{:<4} {:9} score {:7.2f}  window {:7.2f}  worst {}\n", t.index(), t.natural() ? "natural" : "UNNATURAL",
                      t.score(), t.window_score(), t.worst_member());
  }
  for (const auto& t : r->results())
    if (!t.error().empty()) return kExitError;
  return kExitOk;
}

}  // namespace

void AddRemoteCommands(CLI::App& app, int* exit_code) {
  {
    auto o = std::make_shared<ScoreOptions>();
    CLI::App* cmd = app.add_subcommand("score", "Score motion files (exit 0 natural, 1 unnatural, 2 error)");
    cmd->add_option("files", o->files, "Motion files (" + ReaderExtensions() + ")")->required();
    AddRemoteOptions(cmd, &o->remote);
    cmd->add_option("--model-file", o->model_file, "Score offline with this model bundle instead of a server");
    AddMotionFileOptions(cmd, &o->motion);
    cmd->add_flag("--frames", o->frames, "Include per-frame scores");
    cmd->add_flag("--member-frames", o->members, "Include every member's per-frame scores (with --frames)");
    cmd->add_flag("--json", o->json, "Print JSON");
    cmd->callback([o, exit_code] { *exit_code = RunScore(*o); });
  }
  {
    auto o = std::make_shared<StreamOptions>();
    CLI::App* cmd = app.add_subcommand("stream", "Stream a file's frames at their real rate and print live scores");
    cmd->add_option("file", o->file, "Motion file")->required();
    AddRemoteOptions(cmd, &o->remote);
    o->remote.client.deadline_seconds = 0;
    AddMotionFileOptions(cmd, &o->motion);
    cmd->add_flag("--fast", o->fast, "Send as fast as possible instead of at the clip's rate");
    cmd->add_flag("--json", o->json, "One JSON object per line");
    cmd->callback([o, exit_code] { *exit_code = RunStream(*o); });
  }
  {
    auto o = std::make_shared<TransitionOptions>();
    CLI::App* cmd = app.add_subcommand("transitions", "Score candidate transitions listed in a JSON spec");
    cmd->add_option("spec", o->spec_file, "JSON: {clips: [paths], transitions: [{from_clip, from_frame, to_clip, to_frame, blend_frames}]}")->required();
    AddRemoteOptions(cmd, &o->remote);
    cmd->add_flag("--json", o->json, "Print JSON");
    cmd->callback([o, exit_code] { *exit_code = RunTransitions(*o); });
  }
  {
    auto o = std::make_shared<RemoteOptions>();
    auto json = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand("models", "List the server's models with provenance");
    AddRemoteOptions(cmd, o.get());
    cmd->add_flag("--json", *json, "Print JSON");
    cmd->callback([o, json, exit_code] {
      auto c = Connect(*o);
      if (!c.ok()) { *exit_code = Error("models", c.status()); return; }
      auto r = (*c)->ListModels();
      if (!r.ok()) { *exit_code = Error("models", r.status()); return; }
      if (*json) {
        std::cout << ToJson(*r) << "\n";
      } else {
        for (const auto& m : r->models()) {
          fmt::print("{}{} v{}  {} {}  profile {}  threshold {:.2f} ({})  {} params  {}\n", m.name(),
                     m.is_default() ? " (default)" : "", m.version(), m.method(), m.ensemble() ? "ensemble" : "single",
                     m.profile(), m.threshold(), m.threshold_source(), m.parameters(), m.source());
          fmt::print("  trained on {} files, {} performers, {:.1f} min ({} frames at 30 Hz), seed {}\n",
                     m.training_files(), m.training_performers(), m.training_minutes(), m.training_frames(), m.seed());
          if (m.calibration_files() > 0)
            fmt::print("  calibrated on {} held-out files ({}), {:.1f} min\n", m.calibration_files(),
                       m.calibration_by_performer() ? fmt::format("{} whole performers", m.calibration_performers())
                                                    : std::string("single files"),
                       m.calibration_minutes());
          if (!m.data_description().empty()) fmt::print("  data: {}\n", m.data_description());
        }
      }
      *exit_code = kExitOk;
    });
  }
  {
    auto o = std::make_shared<RemoteOptions>();
    auto service = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand("health", "grpc.health.v1 check (exit 0 serving, 1 not serving, 2 unreachable)");
    AddRemoteOptions(cmd, o.get());
    o->client.deadline_seconds = 3;
    cmd->add_option("--service", *service, "Service name (default: the server as a whole)");
    cmd->callback([o, service, exit_code] {
      auto c = Connect(*o);
      if (!c.ok()) { *exit_code = Error("health", c.status()); return; }
      auto h = (*c)->Healthy(*service);
      if (!h.ok()) { *exit_code = Error("health", h.status()); return; }
      std::cout << (*h ? "SERVING" : "NOT_SERVING") << "\n";
      *exit_code = *h ? kExitOk : kExitUnnatural;
    });
  }
}

}  // namespace natmo::cli
