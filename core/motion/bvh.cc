#include "core/motion/bvh.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>

#include "core/common/text_scanner.h"
#include "core/motion/readers.h"

namespace natmo {
namespace {

struct Token {
  std::string_view text;
  int line;
};

bool ParseChannelName(std::string_view name, Channel* out) {
  const std::string lower = ToLower(name);
  if (lower.size() != 9) return false;
  Axis axis;
  switch (lower[0]) {
    case 'x': axis = Axis::kX; break;
    case 'y': axis = Axis::kY; break;
    case 'z': axis = Axis::kZ; break;
    default: return false;
  }
  const std::string_view rest = std::string_view(lower).substr(1);
  if (rest == "position") *out = {Channel::Kind::kTranslation, axis};
  else if (rest == "rotation") *out = {Channel::Kind::kRotation, axis};
  else return false;
  return true;
}

class HierarchyParser {
 public:
  HierarchyParser(const TextScanner& scanner, std::vector<Token> tokens)
      : scanner_(scanner), tokens_(std::move(tokens)) {}

  Status Parse(Skeleton* skeleton) {
    if (!Peek("ROOT")) return ErrorHere("expected ROOT");
    ++pos_;
    NATMO_RETURN_IF_ERROR(ParseJoint(-1, skeleton));
    if (pos_ != tokens_.size()) {
      if (Peek("ROOT")) return ErrorHere("a second ROOT: natmo reads one skeleton per file");
      return ErrorHere("unexpected '" + std::string(tokens_[pos_].text) + "' after the root joint");
    }
    return Status::Ok();
  }

 private:
  // Keywords in any case: writers print "ROOT", "root", "End Site", "end SITE".
  bool Peek(std::string_view word) const { return pos_ < tokens_.size() && ToLower(tokens_[pos_].text) == ToLower(word); }
  int LineHere() const {
    if (tokens_.empty()) return scanner_.line_number();
    return pos_ < tokens_.size() ? tokens_[pos_].line : tokens_.back().line;
  }
  Status ErrorHere(const std::string& msg) const {
    if (pos_ >= tokens_.size()) return scanner_.ErrorAt(LineHere(), msg + " (truncated: the hierarchy ended early)");
    return scanner_.ErrorAt(LineHere(), msg);
  }
  Status Expect(std::string_view word) {
    if (!Peek(word)) {
      return ErrorHere("expected '" + std::string(word) + "'" +
                       (pos_ < tokens_.size() ? ", found '" + std::string(tokens_[pos_].text) + "'" : ""));
    }
    ++pos_;
    return Status::Ok();
  }
  Status ReadVector(Eigen::Vector3d* v) {
    for (int i = 0; i < 3; ++i) {
      if (pos_ >= tokens_.size()) return ErrorHere("OFFSET needs 3 numbers");
      if (!ParseDouble(tokens_[pos_].text, &(*v)[i]))
        return ErrorHere("OFFSET value '" + std::string(tokens_[pos_].text) + "' is not a finite number");
      ++pos_;
    }
    return Status::Ok();
  }

  Status ParseJoint(int parent, Skeleton* skeleton) {
    if (pos_ >= tokens_.size()) return ErrorHere("expected a joint name");
    Joint joint;
    joint.name = std::string(tokens_[pos_].text);
    joint.parent = parent;
    if (joint.name == "{") return ErrorHere("joint without a name");
    ++pos_;
    if (skeleton->FindJoint(joint.name) >= 0) return ErrorHere("duplicate joint name '" + joint.name + "'");
    if (++depth_ > 256) return ErrorHere("hierarchy nested deeper than 256 joints");
    NATMO_RETURN_IF_ERROR(Expect("{"));
    NATMO_RETURN_IF_ERROR(Expect("OFFSET"));
    NATMO_RETURN_IF_ERROR(ReadVector(&joint.offset));
    if (Peek("CHANNELS")) {
      ++pos_;
      long long n = 0;
      if (pos_ >= tokens_.size() || !ParseInt(tokens_[pos_].text, &n) || n < 0 || n > 6)
        return ErrorHere("CHANNELS needs a count from 0 to 6");
      ++pos_;
      for (long long i = 0; i < n; ++i) {
        Channel ch;
        if (pos_ >= tokens_.size() || !ParseChannelName(tokens_[pos_].text, &ch))
          return ErrorHere("joint '" + joint.name + "': expected " + std::to_string(n) + " channel names, '" +
                           (pos_ < tokens_.size() ? std::string(tokens_[pos_].text) : std::string("end")) +
                           "' is not one (Xposition ... Zrotation)");
        for (const Channel& seen : joint.channels)
          if (seen == ch) return ErrorHere("joint '" + joint.name + "' lists a channel twice");
        joint.channels.push_back(ch);
        ++pos_;
      }
    }
    const int index = skeleton->num_joints();
    skeleton->joints.push_back(joint);
    while (true) {
      if (Peek("JOINT")) {
        ++pos_;
        NATMO_RETURN_IF_ERROR(ParseJoint(index, skeleton));
      } else if (Peek("End") || Peek("EndSite")) {
        if (Peek("End")) {
          ++pos_;
          NATMO_RETURN_IF_ERROR(Expect("Site"));
        } else {
          ++pos_;
        }
        NATMO_RETURN_IF_ERROR(Expect("{"));
        NATMO_RETURN_IF_ERROR(Expect("OFFSET"));
        Eigen::Vector3d end;
        NATMO_RETURN_IF_ERROR(ReadVector(&end));
        NATMO_RETURN_IF_ERROR(Expect("}"));
        skeleton->joints[index].end_offset = end;
      } else if (Peek("}")) {
        ++pos_;
        --depth_;
        return Status::Ok();
      } else {
        return ErrorHere("in joint '" + skeleton->joints[index].name + "': expected JOINT, End Site or '}'" +
                         (pos_ < tokens_.size() ? ", found '" + std::string(tokens_[pos_].text) + "'" : ""));
      }
    }
  }

  const TextScanner& scanner_;
  std::vector<Token> tokens_;
  size_t pos_ = 0;
  int depth_ = 0;
};

// Frame rates like 1/0.0333333 are meant to be 30: snap to an integer within 1e-4 relative.
double RateFromFrameTime(double frame_time) {
  const double rate = 1.0 / frame_time;
  const double rounded = std::round(rate);
  return (rounded > 0 && std::abs(rate - rounded) < 1e-4 * rate) ? rounded : rate;
}

}  // namespace

Result<Motion> ParseBvh(std::string_view text, const std::string& source) {
  TextScanner scanner(source, text);
  // Header: HIERARCHY, then tokens up to MOTION.
  bool found_header = false;
  while (scanner.NextLine()) {
    const auto t = Trim(scanner.line());
    if (t.empty()) continue;
    if (ToLower(t) != "hierarchy") return scanner.Error("expected HIERARCHY, the first line of a BVH file");
    found_header = true;
    break;
  }
  if (!found_header) return scanner.Error("empty file: no HIERARCHY");
  std::vector<Token> tokens;
  bool found_motion = false;
  while (scanner.NextLine()) {
    auto line_tokens = scanner.Tokens();
    if (!line_tokens.empty() && ToLower(line_tokens[0]) == "motion") {
      found_motion = true;
      break;
    }
    for (auto tok : line_tokens) {
      // Some exporters glue braces to names ("Hips{"); split them off.
      while (!tok.empty()) {
        const size_t brace = tok.find_first_of("{}");
        if (brace == std::string_view::npos) {
          tokens.push_back({tok, scanner.line_number()});
          break;
        }
        if (brace > 0) tokens.push_back({tok.substr(0, brace), scanner.line_number()});
        tokens.push_back({tok.substr(brace, 1), scanner.line_number()});
        tok.remove_prefix(brace + 1);
      }
    }
  }
  Motion motion;
  motion.skeleton.source_format = SourceFormat::kBvh;
  HierarchyParser hp(scanner, std::move(tokens));
  NATMO_RETURN_IF_ERROR(hp.Parse(&motion.skeleton));
  if (!found_motion) return scanner.Error("no MOTION section: the file is truncated");

  // "Frames: N" and "Frame Time: t", as writers spell them: "Frames:\t765", "Frames : 1",
  // "FRAME TIME:0.0333", a decimal comma ("0,0333333"); some write no Frames line at all,
  // and then the data lines say how many.
  long long frames = -1;
  double frame_time = 0.0;
  while (!(frame_time > 0) && scanner.NextLine()) {
    std::string squeezed;
    for (char c : scanner.line())
      if (c != ' ' && c != '\t') squeezed += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (squeezed.empty()) continue;
    if (squeezed.rfind("frames:", 0) == 0) {
      if (frames >= 0) return scanner.Error("a second Frames: line");
      if (!ParseInt(squeezed.substr(7), &frames) || frames < 0) return scanner.Error("Frames: needs a non-negative count");
      continue;
    }
    if (squeezed.rfind("frametime:", 0) == 0) {
      std::string v = squeezed.substr(10);
      if (!ParseDouble(v, &frame_time) && std::count(v.begin(), v.end(), ',') == 1 && v.find('.') == std::string::npos) {
        std::replace(v.begin(), v.end(), ',', '.');
        (void)ParseDouble(v, &frame_time);
      }
      if (!(frame_time > 0)) return scanner.Error("Frame Time must be a positive number of seconds");
      continue;
    }
    return scanner.Error(frames < 0 ? "expected 'Frames: N' or 'Frame Time: seconds'" : "expected 'Frame Time: seconds'");
  }
  if (!(frame_time > 0)) return scanner.Error(frames < 0 ? "truncated: no 'Frames:' line" : "truncated: no 'Frame Time:' line");
  const bool counted = frames < 0;  // no Frames line: as many as the data holds
  constexpr long long kMaxFrames = 10'000'000;
  if (frames > kMaxFrames) return scanner.Error("Frames: " + std::to_string(frames) + " exceeds natmo's limit");
  if (counted) frames = kMaxFrames;

  const Skeleton& sk = motion.skeleton;
  const int nj = sk.num_joints();
  size_t num_channels = 0;
  for (const Joint& j : sk.joints) num_channels += j.channels.size();

  motion.frame_rate = RateFromFrameTime(frame_time);
  motion.num_frames = static_cast<int>(frames);
  if (!counted) {
    motion.rotations.reserve(static_cast<size_t>(frames) * nj);
    motion.translations.reserve(static_cast<size_t>(frames) * nj);
    motion.frame_lines.reserve(static_cast<size_t>(frames));
  }
  std::vector<double> values(num_channels);
  std::vector<int> channel_joint;  // which joint each value belongs to
  for (int j = 0; j < nj; ++j) channel_joint.insert(channel_joint.end(), sk.joints[j].channels.size(), j);
  std::vector<Axis> axes;
  std::vector<double> angles;
  long long frame = 0;
  std::vector<std::string_view> toks;
  while (scanner.NextLine()) {
    scanner.Tokens(&toks);
    if (toks.empty()) continue;
    if (frame >= frames)
      return scanner.Error(counted ? "more than " + std::to_string(kMaxFrames) + " frames"
                                   : "more frame data than the " + std::to_string(frames) + " frames the header declares");
    if (toks.size() != num_channels)
      return scanner.Error("frame " + std::to_string(frame) + " has " + std::to_string(toks.size()) +
                           " values; the hierarchy declares " + std::to_string(num_channels) + " channels");
    for (size_t i = 0; i < num_channels; ++i) {
      if (ParseDouble(toks[i], &values[i])) continue;
      if (!IsNonFiniteNumber(toks[i]))
        return scanner.Error("frame " + std::to_string(frame) + ", value " + std::to_string(i + 1) + ": '" +
                             std::string(toks[i]) + "' is not a number");
      // NaN or infinity: read as 0 and recorded; whether it matters is the joint's affair
      // (core/retarget/retarget.h refuses it where it reaches the canonical body).
      values[i] = 0.0;
      motion.nonfinite.push_back({static_cast<int>(frame), channel_joint[i], scanner.line_number()});
    }
    size_t c = 0;
    for (const Joint& j : sk.joints) {
      Eigen::Vector3d t = j.offset;
      axes.clear();
      angles.clear();
      for (const Channel& ch : j.channels) {
        if (ch.kind == Channel::Kind::kTranslation) t[static_cast<int>(ch.axis)] = values[c];
        else {
          axes.push_back(ch.axis);
          angles.push_back(values[c] * kDegToRad);
        }
        ++c;
      }
      motion.translations.push_back(t);
      motion.rotations.push_back(ComposeEuler(axes, angles).normalized());
    }
    motion.frame_lines.push_back(scanner.line_number());
    ++frame;
  }
  if (counted) {
    frames = frame;
    motion.num_frames = static_cast<int>(frames);
    motion.warnings.push_back(source + ": no 'Frames:' line; the data holds " + std::to_string(frames) + " frames");
  }
  if (frame != frames)
    return scanner.Error("truncated: the header declares " + std::to_string(frames) + " frames, the data holds " +
                         std::to_string(frame));
  NATMO_RETURN_IF_ERROR(motion.Validate().WithContext(source));
  return motion;
}

namespace {

const char* AxisLetter(Axis a) { return a == Axis::kX ? "X" : a == Axis::kY ? "Y" : "Z"; }

std::vector<Channel> BvhChannels(const Skeleton& sk, int j) {
  if (sk.source_format == SourceFormat::kBvh) return sk.joints[j].channels;
  std::vector<Channel> out;
  if (j == 0)
    for (Axis a : {Axis::kX, Axis::kY, Axis::kZ}) out.push_back({Channel::Kind::kTranslation, a});
  for (Axis a : {Axis::kZ, Axis::kX, Axis::kY}) out.push_back({Channel::Kind::kRotation, a});
  return out;
}

// Depth-first order: the order the hierarchy is written in, and so the order a frame's
// values must follow (a skeleton's own order need only put parents first).
void DepthFirst(const Skeleton& sk, int j, std::vector<int>* order) {
  order->push_back(j);
  for (int c : sk.Children(j)) DepthFirst(sk, c, order);
}

void WriteJoint(const Skeleton& sk, int j, int depth, std::string* out) {
  const std::string indent(2 * depth, ' ');
  const Joint& joint = sk.joints[j];
  *out += indent + (j == 0 ? "ROOT " : "JOINT ") + joint.name + "\n" + indent + "{\n";
  *out += fmt::format("{}  OFFSET {:.10g} {:.10g} {:.10g}\n", indent, joint.offset.x(), joint.offset.y(),
                      joint.offset.z());
  const auto channels = BvhChannels(sk, j);
  if (!channels.empty() || sk.source_format == SourceFormat::kBvh) {
    *out += fmt::format("{}  CHANNELS {}", indent, channels.size());
    for (const Channel& ch : channels)
      *out += std::string(" ") + AxisLetter(ch.axis) +
              (ch.kind == Channel::Kind::kTranslation ? "position" : "rotation");
    *out += "\n";
  }
  const auto children = sk.Children(j);
  for (int c : children) WriteJoint(sk, c, depth + 1, out);
  if (joint.end_offset && (children.empty() || sk.source_format == SourceFormat::kBvh)) {
    const auto& e = *joint.end_offset;
    *out += fmt::format("{}  End Site\n{}  {{\n{}    OFFSET {:.10g} {:.10g} {:.10g}\n{}  }}\n", indent, indent, indent,
                        e.x(), e.y(), e.z(), indent);
  }
  *out += indent + "}\n";
}

}  // namespace

std::string WriteBvh(const Motion& motion) {
  const Skeleton& sk = motion.skeleton;
  std::string out = "HIERARCHY\n";
  WriteJoint(sk, 0, 0, &out);
  out += fmt::format("MOTION\nFrames: {}\nFrame Time: {:.10g}\n", motion.num_frames, 1.0 / motion.frame_rate);
  std::vector<std::vector<Channel>> channels(sk.num_joints());
  for (int j = 0; j < sk.num_joints(); ++j) channels[j] = BvhChannels(sk, j);
  std::vector<int> order;
  DepthFirst(sk, 0, &order);
  std::vector<Axis> axes;
  double angles[3];
  for (int f = 0; f < motion.num_frames; ++f) {
    bool first = true;
    for (int j : order) {
      axes.clear();
      for (const Channel& ch : channels[j])
        if (ch.kind == Channel::Kind::kRotation) axes.push_back(ch.axis);
      angles[0] = angles[1] = angles[2] = 0.0;
      if (!axes.empty()) DecomposeEuler(motion.rotation(f, j), axes, angles);
      size_t r = 0;
      for (const Channel& ch : channels[j]) {
        const double v = ch.kind == Channel::Kind::kTranslation ? motion.translation(f, j)[static_cast<int>(ch.axis)]
                                                                : angles[r++] * kRadToDeg;
        if (!first) out += ' ';
        out += fmt::format("{:.10g}", v);
        first = false;
      }
    }
    out += "\n";
  }
  return out;
}

}  // namespace natmo

namespace natmo {
namespace {
class Bvh final : public MotionReader {
 public:
  std::string_view format() const override { return "bvh"; }
  std::vector<std::string_view> extensions() const override { return {".bvh"}; }
  Result<Motion> Read(std::string_view bytes, const ReadOptions&, const std::string& source) const override {
    return ParseBvh(bytes, source);
  }
};
}  // namespace

const MotionReader& BvhReader() {
  static const Bvh reader;
  return reader;
}

}  // namespace natmo
