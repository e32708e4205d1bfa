#include "client/report/clip_report.h"

#include <openssl/evp.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <span>

#include "core/common/embedded.h"
#include "core/common/file_util.h"
#include "core/ensemble/clip_scoring.h"
#include "core/features/features.h"
#include "core/motion/profile.h"
#include "core/motion/resample.h"

namespace natmo {
std::span<const EmbeddedFile> EmbeddedReportAssets();  // generated (client/CMakeLists.txt)
}

namespace natmo::report {
namespace {

using nlohmann::json;

// Sentinel for "no score" in the int16 member-frame array (inactive members, non-finite).
constexpr int16_t kNoScore = 32767;
constexpr double kScoreQuantum = 0.01;  // member scores travel as int16 hundredths

std::string_view Asset(std::string_view name) {
  for (const auto& f : EmbeddedReportAssets())
    if (f.name == name) return f.bytes;
  return {};
}

// Arrays travel as base64 of zlib-deflated int16, decoded in the page with the
// browser's DecompressionStream("deflate"): a 5-minute clip stays a few MB.
std::string Base64(const void* data, size_t bytes);
std::string DeflatedBase64(const std::vector<int16_t>& values) {
  uLongf size = compressBound(values.size() * sizeof(int16_t));
  std::string packed(size, '\0');
  compress2(reinterpret_cast<Bytef*>(packed.data()), &size, reinterpret_cast<const Bytef*>(values.data()),
            values.size() * sizeof(int16_t), 6);
  return Base64(packed.data(), size);
}

std::string Base64(const void* data, size_t bytes) {
  std::string out(4 * ((bytes + 2) / 3), '\0');
  const int n = EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                static_cast<const unsigned char*>(data), static_cast<int>(bytes));
  out.resize(static_cast<size_t>(n));
  return out;
}

// JSON inside <script type="application/json">: "</" must not close the element.
std::string ScriptSafeJson(const json& j) {
  std::string s = j.dump(-1, ' ', false, json::error_handler_t::replace);
  std::string out;
  out.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '<' && i + 1 < s.size() && s[i + 1] == '/') {
      out += "<\\/";
      ++i;
    } else {
      out += s[i];
    }
  }
  return out;
}

std::string HtmlEscape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

void ReplaceAll(std::string* s, std::string_view key, std::string_view value) {
  for (size_t at = s->find(key); at != std::string::npos; at = s->find(key, at + value.size()))
    s->replace(at, key.size(), value);
}

// The template's @@NAME@@ slots filled; scripts are inlined whole.
std::string FillTemplate(std::string_view tmpl, const std::vector<std::pair<std::string, std::string>>& slots) {
  std::string out(tmpl);
  for (const auto& [k, v] : slots) ReplaceAll(&out, "@@" + k + "@@", v);
  return out;
}

json ModelJson(const v1::ModelInfo& m) {
  json j = {{"name", m.name()},
            {"version", m.version()},
            {"method", m.method()},
            {"ensemble", m.ensemble()},
            {"profile", m.profile()},
            {"threshold", m.threshold()},
            {"threshold_source", m.threshold_source()},
            {"parameters", m.parameters()},
            {"source", m.source()},
            {"data_digest", m.data_digest()},
            {"training_frames", m.training_frames()},
            {"training_files", m.training_files()},
            {"seed", m.seed()},
            {"training_seconds", m.training_seconds()},
            {"code_version", m.code_version()},
            {"command_line", m.command_line()}};
  j["data_roots"] = json::array();
  for (const auto& r : m.data_roots()) j["data_roots"].push_back(r);
  return j;
}

int MemberIndex(const v1::ModelInfo& model, std::string_view name) {
  for (int i = 0; i < model.members_size(); ++i)
    if (model.members(i).name() == name) return i;
  return -1;
}

// Playback data: joint origins and segment ends at 30 Hz, int16 around the clip's centre.
struct Playback {
  json joints = json::array();    // {name, parent, member}
  json segments = json::array();  // [point a, point b, member]
  int points = 0;
  int root_point = 0;             // the body's root: the camera follows it
  std::vector<float> xyz;         // frames x points x 3, meters
};

Result<Playback> BuildPlayback(const Motion& at_rate, int frames, const Retargeter& rig, const v1::ModelInfo& model) {
  const Skeleton& sk = at_rate.skeleton;
  const int nj = sk.num_joints();
  const JointMapping& map = rig.mapping();
  const int root = map.root.joint;
  std::vector<int> member(nj, -1);
  // Each rig joint painted by the member of the canonical joint it plays (not one it shares).
  for (int c = 0; c < kNumCanonicalJoints; ++c)
    if (map.present(c) && map.joints[c].rule != MappingRule::kShared) member[map.source(c)] = MemberIndex(model, CanonicalJointName(c));
  if (root >= 0) member[root] = MemberIndex(model, "root");

  Playback pb;
  // A segment end that is a child's origin (every inner ASF bone) reuses that point.
  std::vector<int> end_point(nj, -1);
  std::vector<bool> end_is_new(nj, false);
  pb.points = nj;
  for (int j = 0; j < nj; ++j) {
    if (!sk.joints[j].end_offset) continue;
    for (int c : sk.Children(j))
      if ((sk.joints[c].offset - *sk.joints[j].end_offset).norm() < 1e-9) end_point[j] = c;
    if (end_point[j] < 0) {
      end_point[j] = pb.points++;
      end_is_new[j] = true;
    }
  }
  // Joints above the profile's root (e.g. Bandai-Namco's joint_Root on the floor, parent
  // of the moving Hips) are not part of the body: hidden, with no bone into the root.
  std::vector<bool> hidden(nj, false);
  for (int a = root >= 0 ? sk.joints[root].parent : -1; a >= 0; a = sk.joints[a].parent) hidden[a] = true;
  for (int j = 0; j < nj; ++j) {
    pb.joints.push_back({{"name", sk.joints[j].name}, {"parent", sk.joints[j].parent}, {"member", member[j]},
                         {"hidden", static_cast<bool>(hidden[j])}});
    if (hidden[j]) continue;
    const int p = sk.joints[j].parent;
    // BVH: a bone runs parent origin -> child origin. ASF: every bone has its own end.
    if (p >= 0 && !hidden[p] && end_point[p] < 0) pb.segments.push_back({p, j, member[p]});
    if (end_point[j] >= 0) pb.segments.push_back({j, end_point[j], member[j]});
  }
  pb.root_point = root >= 0 ? root : 0;
  const double scale = rig.meters_per_unit() > 0 ? rig.meters_per_unit() : 1.0;
  pb.xyz.resize(static_cast<size_t>(frames) * pb.points * 3);
  std::vector<Eigen::Vector3d> origins;
  std::vector<Eigen::Quaterniond> rotations;
  for (int f = 0; f < frames; ++f) {
    ForwardKinematics(at_rate, f, &origins, &rotations);
    const std::vector<Eigen::Vector3d> ends = SegmentEnds(at_rate, f);
    float* out = pb.xyz.data() + static_cast<size_t>(f) * pb.points * 3;
    for (int j = 0; j < nj; ++j) {
      for (int a = 0; a < 3; ++a) out[3 * j + a] = static_cast<float>(origins[j][a] * scale);
      if (end_is_new[j])
        for (int a = 0; a < 3; ++a) out[3 * end_point[j] + a] = static_cast<float>(ends[j][a] * scale);
    }
  }
  return pb;
}

// int16 positions: offset + scale * q, q in [-32000, 32000] over the clip's bounding box,
// sent as differences from the previous frame (small, so they deflate well).
void EncodePositions(const std::vector<float>& xyz, int values_per_frame, json* data) {
  std::array<float, 3> lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  for (size_t i = 0; i < xyz.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], xyz[i]);
    hi[i % 3] = std::max(hi[i % 3], xyz[i]);
  }
  std::array<double, 3> centre{};
  double half = 1e-6;
  for (int a = 0; a < 3; ++a) {
    centre[a] = 0.5 * (double(lo[a]) + hi[a]);
    half = std::max(half, 0.5 * (double(hi[a]) - lo[a]));
  }
  const double step = half / 32000.0;
  std::vector<int16_t> q(xyz.size());
  for (size_t i = 0; i < xyz.size(); ++i)
    q[i] = static_cast<int16_t>(std::lround(std::clamp((xyz[i] - centre[i % 3]) / step, -32000.0, 32000.0)));
  for (size_t i = q.size(); i-- > static_cast<size_t>(values_per_frame);)
    q[i] = static_cast<int16_t>(q[i] - q[i - values_per_frame]);  // |delta| <= 64000 wraps; the page un-wraps
  (*data)["positions"] = DeflatedBase64(q);
  (*data)["pos_offset"] = {centre[0], centre[1], centre[2]};
  (*data)["pos_scale"] = step;
}

json ScoreJson(const v1::ScoreSequenceResponse& r) {
  json flagged = json::array();
  for (const auto& name : r.flagged()) {
    double score = 0.0;
    for (const auto& m : r.members())
      if (m.name() == name) score = m.score();
    flagged.push_back({{"name", name}, {"score", score}});
  }
  json members = json::array();
  for (const auto& m : r.members())
    members.push_back({{"name", m.name()}, {"kind", m.kind()}, {"active", m.active()}, {"flagged", m.flagged()},
                       {"score", m.active() ? json(m.score()) : json(nullptr)}});
  json warnings = json::array();
  for (const auto& w : r.warnings()) warnings.push_back(w);
  return {{"score", r.score()},           {"threshold", r.threshold()},
          {"natural", r.natural()},       {"worst_member", r.worst_member()},
          {"sequence_score", r.sequence_score()}, {"window_score", r.window_score()},
          {"window_z", r.window_z()},     {"tempo", r.tempo()},
          {"tempo_z", r.tempo_z()},       {"frames_scored", r.frames_scored()},
          {"coordination_z", r.coordination_z()}, {"coordination_joint", r.coordination_joint()},
          {"coordination_frame", r.coordination_frame()}, {"smoothness", r.smoothness()},
          {"smoothness_z", r.smoothness_z()},
          {"dip_z", r.dip_z()},           {"dip_member", r.dip_member()},
          {"dip_frame", r.dip_frame()},
          {"burst", r.burst()},           {"burst_z", r.burst_z()},
          {"splice_z", r.splice_z()},     {"burst_joint", r.burst_joint()},
          {"burst_frame", r.burst_frame()},
          {"pop", r.pop()},               {"pop_z", r.pop_z()},
          {"pop_joint", r.pop_joint()},   {"pop_frame", r.pop_frame()},
          {"dynamics_z", r.dynamics_z()}, {"dynamics_member", r.dynamics_member()},
          {"dynamics_frame", r.dynamics_frame()},
          {"decided_by", r.decided_by()}, {"place", r.place()},
          {"place_frame", r.place_frame()},
          {"flagged", flagged},           {"members", members},
          {"warnings", warnings}};
}

}  // namespace

Result<std::string> RenderClipPage(const ClipPage& page) {
  if (!page.motion || !page.score || !page.model) return InvalidArgument("report: clip, score and model are all needed");
  const v1::ScoreSequenceResponse& r = *page.score;
  const v1::ModelInfo& model = *page.model;
  const int num_members = model.members_size();
  if (r.members_size() != num_members)
    return InvalidArgument(page.title + ": the score has " + std::to_string(r.members_size()) +
                           " members but model '" + model.name() + "' has " + std::to_string(num_members));
  if (r.frames_size() == 0) return InvalidArgument(page.title + ": the score carries no per-frame scores");
  for (const auto& f : r.frames())
    if (f.member_scores_size() != num_members)
      return InvalidArgument(page.title + ": frame " + std::to_string(f.frame()) + " lacks per-member scores");

  auto rig = BindRigForModel(model.name(), model.feature_layout() >= 2 ? 2 : 1, model.profile(), *page.motion);
  if (!rig.ok()) return rig.status().WithContext(page.title);
  NATMO_ASSIGN_OR_RETURN(Motion at_rate, Resample(*page.motion, kFeatureRate));
  const int frames = std::min(at_rate.num_frames, r.frames_size());
  NATMO_ASSIGN_OR_RETURN(Playback pb, BuildPlayback(at_rate, frames, *rig, model));

  json data;
  data["title"] = page.title;
  data["index_href"] = page.index_href;
  data["fps"] = kFeatureRate;
  data["frames"] = frames;
  data["points"] = pb.points;
  data["root_point"] = pb.root_point;
  data["joints"] = std::move(pb.joints);
  data["segments"] = std::move(pb.segments);
  EncodePositions(pb.xyz, pb.points * 3, &data);
  data["model"] = ModelJson(model);
  data["result"] = ScoreJson(r);
  json frame_score = json::array(), running = json::array(), worst = json::array();
  std::vector<int16_t> member_frames(static_cast<size_t>(frames) * num_members);
  for (int t = 0; t < frames; ++t) {
    const v1::FrameScore& f = r.frames(t);
    frame_score.push_back(std::isfinite(f.score()) ? json(std::round(f.score() * 1000) / 1000) : json(nullptr));
    running.push_back(std::isfinite(f.running_score()) ? json(std::round(f.running_score() * 1000) / 1000)
                                                       : json(nullptr));
    worst.push_back(MemberIndex(model, f.worst_member()));
    for (int m = 0; m < num_members; ++m) {
      const double z = f.member_scores(m);
      member_frames[static_cast<size_t>(t) * num_members + m] =
          (std::isfinite(z) && model.members(m).active())
              ? static_cast<int16_t>(std::lround(std::clamp(z / kScoreQuantum, -32000.0, 32000.0)))
              : kNoScore;
    }
  }
  data["frame_score"] = std::move(frame_score);
  data["running_score"] = std::move(running);
  data["frame_worst"] = std::move(worst);
  data["member_frames"] = DeflatedBase64(member_frames);
  data["member_quantum"] = kScoreQuantum;
  data["no_score"] = kNoScore;
  json splits = json::array();
  for (int s : r.splits()) splits.push_back(s);
  data["splits"] = splits;

  const std::string verdict = r.natural() ? "natural" : "UNNATURAL";
  return FillTemplate(Asset("clip.html"),
                      {{"TITLE", HtmlEscape(page.title + " - natmo: " + verdict)},
                       {"THREE_JS", std::string(Asset("three.min.js"))},
                       {"ORBIT_JS", std::string(Asset("OrbitControls.js"))},
                       {"CHART_JS", std::string(Asset("chart.min.js"))},
                       {"CLIP_JS", std::string(Asset("clip.js"))},
                       {"DATA_JSON", ScriptSafeJson(data)}});
}

std::string RenderIndexPage(const std::string& heading, const v1::ModelInfo& model, std::vector<IndexEntry> entries) {
  std::stable_sort(entries.begin(), entries.end(), [](const IndexEntry& a, const IndexEntry& b) {
    if (a.error.empty() != b.error.empty()) return a.error.empty();
    return a.score < b.score;
  });
  std::string rows;
  int rank = 0;
  for (const auto& e : entries) {
    ++rank;
    std::string name = HtmlEscape(e.title);
    if (!e.href.empty()) name = "<a href=\"" + HtmlEscape(e.href) + "\">" + name + "</a>";
    if (!e.error.empty()) {
      rows += "<tr class=\"error\"><td>" + std::to_string(rank) + "</td><td>" + name + "</td><td>" +
              HtmlEscape(e.category) + "</td><td colspan=\"4\">error: " + HtmlEscape(e.error) + "</td></tr>\n";
      continue;
    }
    std::string flagged;
    for (const auto& f : e.flagged) flagged += (flagged.empty() ? "" : ", ") + HtmlEscape(f);
    char score[32];
    std::snprintf(score, sizeof score, "%.2f", e.score);
    rows += std::string("<tr class=\"") + (e.natural ? "natural" : "unnatural") + "\"><td>" + std::to_string(rank) +
            "</td><td>" + name + "</td><td>" + HtmlEscape(e.category) + "</td><td class=\"num\">" + score +
            "</td><td>" + (e.natural ? "natural" : "UNNATURAL") + "</td><td>" + HtmlEscape(e.worst_member) +
            "</td><td>" + flagged + "</td></tr>\n";
  }
  char threshold[32];
  std::snprintf(threshold, sizeof threshold, "%.2f", model.threshold());
  return FillTemplate(Asset("index.html"),
                      {{"TITLE", HtmlEscape(heading)},
                       {"MODEL", HtmlEscape(model.name() + " v" + std::to_string(model.version()) + " (" +
                                            model.method() + ", profile " + model.profile() + ")")},
                       {"THRESHOLD", threshold},
                       {"COUNT", std::to_string(entries.size())},
                       {"ROWS", rows}});
}

std::string PageFileName(const std::string& title, std::vector<std::string>* taken) {
  std::string base = title;
  if (const size_t slash = base.find_last_of("/\\"); slash != std::string::npos) base = base.substr(slash + 1);
  if (const size_t dot = base.find_last_of('.'); dot != std::string::npos && dot > 0) base = base.substr(0, dot);
  for (char& c : base)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') c = '_';
  if (base.empty()) base = "clip";
  std::string name = base + ".html";
  for (int n = 2; std::find(taken->begin(), taken->end(), name) != taken->end(); ++n)
    name = base + "-" + std::to_string(n) + ".html";
  taken->push_back(name);
  return name;
}

Status WriteClipPage(const ClipPage& page, const std::string& dir, const std::string& file,
                     const std::string& href_prefix, IndexEntry* entry) {
  NATMO_ASSIGN_OR_RETURN(std::string html, RenderClipPage(page));
  NATMO_RETURN_IF_ERROR(WriteFileAtomic(dir + "/" + file, html));
  entry->href = href_prefix + file;
  entry->SetScores(*page.score);
  return Status::Ok();
}

}  // namespace natmo::report
