// natmo bench-hostile: clients that misbehave on purpose, for the reliability runs of
// issue 30 (scripts/hostile-clients runs each beside `natmo bench-load`'s well-behaved
// streams and compares their latency and errors with a quiet baseline). Each mode reports,
// as JSON with --json, how its calls ended: status codes, an example message per code,
// and how long the server took to end them.
//
//   idle          streams that open and never send a message
//   slow-bytes    raw TCP clients trickling a StreamScore call one byte a second (half
//                 from the HTTP/2 preface on, half once the call's headers are sent)
//   no-read       streams that send 30 frames a second and never read an answer
//   cancel-storm  StreamScore and ScoreSequence calls opened and cancelled at --rate a second
//   bad-frames    frames before StreamStart, two starts, NaN, wrong joint counts, empty
//                 messages, unknown models, misordered StreamScoreMany items, truncated files
//   max-messages  ScoreSequence requests of the largest allowed size, back to back
//   over-limit    more streams than the server's --max-streams leaves, held open at 1 Hz
#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "client/cli/commands.h"
#include "client/cli/load_call.h"
#include "client/cli/remote.h"
#include "core/motion/motion_file.h"
#include "core/motion/resample.h"

namespace natmo::cli {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

double SecondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct HostileOptions {
  RemoteOptions remote;
  std::string file;
  MotionFileOptions motion;
  std::string mode;
  int clients = 50;
  double seconds = 10;
  double rate = 2000;
  double message_mb = 64;
  int64_t max_frames = 200000;
  bool in_step = false;  // no-read, over-limit: every client sends on the same tick, not at its own phase
  bool json = false;
};

// How the calls of a mode ended, by status code: counts, one example message each, and
// the seconds from a call's start to its end.
class Outcomes {
 public:
  void Add(const std::string& code, const std::string& message, double seconds = -1) {
    std::lock_guard<std::mutex> lock(mu_);
    ++count_[code];
    if (!example_.count(code)) example_[code] = message;
    if (seconds >= 0) seconds_[code].push_back(seconds);
  }
  void Add(const grpc::Status& s, double seconds = -1) { Add(CodeName(s.error_code()), s.error_message(), seconds); }
  int64_t total() const {
    std::lock_guard<std::mutex> lock(mu_);
    int64_t n = 0;
    for (const auto& [code, c] : count_) n += c;
    return n;
  }
  json ToJson() const {
    std::lock_guard<std::mutex> lock(mu_);
    json out = json::object();
    for (const auto& [code, c] : count_) {
      json e = {{"count", c}, {"example", example_.at(code)}};
      if (auto it = seconds_.find(code); it != seconds_.end() && !it->second.empty()) {
        auto v = it->second;
        std::sort(v.begin(), v.end());
        e["seconds_to_end"] = {{"min", v.front()}, {"median", v[v.size() / 2]}, {"max", v.back()}};
      }
      out[code] = e;
    }
    return out;
  }
  static std::string CodeName(grpc::StatusCode c) {
    static const char* const kNames[] = {"OK", "CANCELLED", "UNKNOWN", "INVALID_ARGUMENT", "DEADLINE_EXCEEDED",
                                         "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED",
                                         "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED",
                                         "INTERNAL", "UNAVAILABLE", "DATA_LOSS", "UNAUTHENTICATED"};
    const int i = static_cast<int>(c);
    return i >= 0 && i < 17 ? kNames[i] : std::to_string(i);
  }

 private:
  mutable std::mutex mu_;
  std::map<std::string, int64_t> count_;
  std::map<std::string, std::string> example_;
  std::map<std::string, std::vector<double>> seconds_;
};

// One StreamScore call that reads its answers, may send its StreamStart or not, and sends
// frames when told (one write at a time: a frame that finds a write in flight is
// dropped). Its end goes to `outcomes`.
class ScriptedStream final : public LoadCall<v1::StreamScoreRequest, v1::StreamScoreResponse> {
 public:
  ScriptedStream(v1::Naturalness::Stub* stub, const v1::StreamStart& start, const std::vector<v1::Frame>* frames,
                 bool send_start, Outcomes* outcomes)
      : frames_(frames), outcomes_(outcomes), t0_(Clock::now()) {
    stub->async()->StreamScore(&ctx_, this);
    if (send_start) {
      request_.mutable_start()->CopyFrom(start);
      writing_ = true;
      StartWrite(&request_);
    }
    StartRead(&response_);
    StartCall();
  }
  // One frame now, unless a write is in flight or the call is over.
  void SendNext() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (writing_ || done_ || closing_) return;
      writing_ = true;
      request_.mutable_frame()->CopyFrom((*frames_)[sent_++ % frames_->size()]);
    }
    StartWrite(&request_);
  }
  void OnReadDone(bool ok) override {
    if (ok) StartRead(&response_);
  }
  void OnDone(const grpc::Status& s) override {
    if (!ended_by_us_) outcomes_->Add(s, SecondsSince(t0_));
    LoadCall::OnDone(s);
  }
  size_t frames_sent() {
    std::lock_guard<std::mutex> lock(mu_);
    return sent_;
  }
  // At the end of the run: a call the server did not end is cancelled and counted apart.
  void CancelUncounted() {
    ended_by_us_ = true;
    Cancel();
  }

 private:
  // Nothing waits for a write: frames go out only from SendNext.
  bool TakeNextLocked() override { return false; }
  v1::StreamScoreRequest* InFlight() override { return &request_; }

  const std::vector<v1::Frame>* frames_;
  Outcomes* outcomes_;
  const Clock::time_point t0_;
  v1::StreamScoreRequest request_;
  v1::StreamScoreResponse response_;
  size_t sent_ = 0;
  std::atomic<bool> ended_by_us_{false};
};

// Ends every call of a mode: those the server has not ended by now are cancelled (and
// reported as "still_open", the figure that says the server let them be).
int64_t EndAll(std::vector<std::unique_ptr<ScriptedStream>>& calls, bool close_first) {
  int64_t still_open = 0;
  if (close_first)
    for (auto& c : calls) c->Close();
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  for (auto& c : calls)
    if (!c->WaitUntil(close_first ? deadline : Clock::now())) {
      ++still_open;
      c->CancelUncounted();
    }
  for (auto& c : calls) c->WaitUntil(Clock::now() + std::chrono::seconds(30));
  return still_open;
}

struct Target {
  std::vector<std::unique_ptr<client::Client>> clients;
  std::vector<std::unique_ptr<v1::Naturalness::Stub>> stubs;
  v1::ModelInfo model;
  v1::StreamStart start;
  std::vector<v1::Frame> frames;  // the clip at 30 Hz, as the model reads it
  v1::Clip clip;
  v1::Naturalness::Stub* stub(size_t i) { return stubs[i % stubs.size()].get(); }
};

Result<Target> Connect(const HostileOptions& o, int connections) {
  Target t;
  for (int c = 0; c < connections; ++c) {
    client::ClientOptions co = o.remote.client;
    co.private_connection = true;
    NATMO_ASSIGN_OR_RETURN(auto cl, client::Client::Connect(co));
    t.stubs.push_back(v1::Naturalness::NewStub(cl->channel()));
    t.clients.push_back(std::move(cl));
  }
  NATMO_ASSIGN_OR_RETURN(t.model, t.clients[0]->GetModel(o.remote.spec()));
  NATMO_ASSIGN_OR_RETURN(Motion motion, LoadMotionFile(o.file, o.motion));
  NATMO_ASSIGN_OR_RETURN(Motion at30, Resample(motion, 30.0));
  NATMO_ASSIGN_OR_RETURN(auto converted, client::FramesForModel(at30, t.model));
  t.frames = std::move(converted.frames);
  t.start.mutable_model()->set_name(t.model.name());
  t.start.mutable_model()->set_version(t.model.version());
  t.start.set_profile(converted.profile_name);
  t.start.set_frame_rate(30.0);
  NATMO_ASSIGN_OR_RETURN(t.clip, client::ClipFromFile(o.file, o.motion));
  return t;
}

void SleepFor(double seconds) { std::this_thread::sleep_for(std::chrono::duration<double>(seconds)); }

// ---- idle, over-limit: scripted streams ------------------------------------

json RunScripted(const HostileOptions& o, Target& t, bool send_start, double send_hz) {
  Outcomes outcomes;
  std::vector<std::unique_ptr<ScriptedStream>> calls;
  for (int i = 0; i < o.clients; ++i)
    calls.push_back(std::make_unique<ScriptedStream>(t.stub(i), t.start, &t.frames, send_start, &outcomes));
  const auto t0 = Clock::now();
  if (send_hz > 0) {
    // Each call at its own phase of the period, as bench-load's streams send (SendTime).
    for (int64_t k = 1; SecondsSince(t0) < o.seconds; ++k)
      for (size_t i = 0; i < calls.size() && SecondsSince(t0) < o.seconds; ++i) {
        std::this_thread::sleep_until(SendTime(t0, static_cast<double>(k), i, calls.size(), 1.0 / send_hz, o.in_step));
        calls[i]->SendNext();  // a call whose last write is stuck skips this one
      }
  } else {
    while (SecondsSince(t0) < o.seconds) SleepFor(0.05);
  }
  size_t sent = 0;
  for (auto& c : calls) sent += c->frames_sent();
  const int64_t still_open = EndAll(calls, /*close_first=*/send_hz > 0);
  json out = {{"calls", o.clients}, {"frames_sent", sent}, {"ended", outcomes.ToJson()}, {"still_open_at_end", still_open}};
  if (send_hz > 0) out["sends"] = o.in_step ? "in step" : "spread over the frame period";
  return out;
}

// ---- slow-bytes, no-read: raw HTTP/2 ------------------------------------------------
// A gRPC client library always takes in what the server sends, so these two speak HTTP/2
// themselves: slow-bytes trickles a call's bytes one a second; no-read is a client whose
// application never reads, which in HTTP/2 is a peer that never grants the server more
// window (no WINDOW_UPDATE): the server may send 64 KiB, then its answers wait.

void Put24(std::string* s, size_t v) {
  s->push_back(static_cast<char>((v >> 16) & 0xff));
  s->push_back(static_cast<char>((v >> 8) & 0xff));
  s->push_back(static_cast<char>(v & 0xff));
}
uint32_t Get32(const std::string& s, size_t at) {
  return (static_cast<uint32_t>(static_cast<uint8_t>(s[at])) << 24) | (static_cast<uint32_t>(static_cast<uint8_t>(s[at + 1])) << 16) |
         (static_cast<uint32_t>(static_cast<uint8_t>(s[at + 2])) << 8) | static_cast<uint8_t>(s[at + 3]);
}
std::string H2Frame(uint8_t type, uint8_t flags, uint32_t stream, const std::string& payload) {
  std::string f;
  Put24(&f, payload.size());
  f.push_back(static_cast<char>(type));
  f.push_back(static_cast<char>(flags));
  for (int shift = 24; shift >= 0; shift -= 8) f.push_back(static_cast<char>((stream >> shift) & 0xff));
  return f + payload;
}
// HPACK "literal header field without indexing, new name", no Huffman (RFC 7541 §6.2.2).
void Hpack(std::string* block, const std::string& name, const std::string& value) {
  block->push_back('\0');
  block->push_back(static_cast<char>(name.size()));
  *block += name;
  block->push_back(static_cast<char>(value.size()));
  *block += value;
}
// A DATA frame on stream 1 carrying one length-prefixed gRPC message.
std::string GrpcData(const google::protobuf::Message& m) {
  const std::string msg = m.SerializeAsString();
  std::string framed(1, '\0');
  for (int shift = 24; shift >= 0; shift -= 8) framed.push_back(static_cast<char>((msg.size() >> shift) & 0xff));
  return H2Frame(0x0, 0, 1, framed + msg);
}

// The bytes that open a StreamScore call: preface, SETTINGS (announcing a receive window
// of `window` bytes a stream; 0: HTTP/2's 65,535), HEADERS (`*headers_end`: where they
// end), then the DATA frame of its StreamStart.
std::string CallOpening(const Target& t, const std::string& authority, size_t* headers_end, uint32_t window = 0) {
  std::string out = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
  std::string settings;
  if (window > 0) {
    settings = {0, 0x4};  // SETTINGS_INITIAL_WINDOW_SIZE
    for (int shift = 24; shift >= 0; shift -= 8) settings.push_back(static_cast<char>((window >> shift) & 0xff));
  }
  out += H2Frame(0x4, 0, 0, settings);
  std::string block;
  Hpack(&block, ":method", "POST");
  Hpack(&block, ":scheme", "http");
  Hpack(&block, ":path", "/natmo.v1.Naturalness/StreamScore");
  Hpack(&block, ":authority", authority);
  Hpack(&block, "content-type", "application/grpc");
  Hpack(&block, "te", "trailers");
  out += H2Frame(0x1, 0x4, 1, block);  // END_HEADERS
  *headers_end = out.size();
  v1::StreamScoreRequest req;
  *req.mutable_start() = t.start;
  return out + GrpcData(req);
}

// One raw connection with one StreamScore call on it.
struct RawCall {
  int fd = -1;
  std::string variant;
  Clock::time_point t0;
  std::string out;      // bytes to send, in order
  size_t sent = 0;      // of `out`
  std::string in;       // bytes received, not yet parsed
  int64_t send_window = 65535, conn_window = 65535;  // the server's grants for our DATA
  int64_t answer_bytes = 0;  // DATA the server sent us (never granted back)
  bool settings_to_ack = false, ended = false;

  // Our preface and SETTINGS must precede any frame we send (an early ACK is a protocol
  // error that ends the connection): the server's SETTINGS is acknowledged once they are out.
  size_t preface_and_settings_bytes = 24 + 9;
  void SendRaw(const std::string& bytes) {
    if (send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL) < 0) {}
  }
  void AckSettingsOnceDue() {
    if (!settings_to_ack || sent < preface_and_settings_bytes) return;
    settings_to_ack = false;
    SendRaw(H2Frame(0x4, 0x1, 0, ""));
  }
  // Sends up to `n` more bytes of `out`.
  void SendSome(size_t n) {
    n = std::min(n, out.size() - sent);
    if (n == 0 || ended) return;
    const ssize_t k = send(fd, out.data() + sent, n, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (k > 0) sent += static_cast<size_t>(k);
    AckSettingsOnceDue();
  }
  // Reads what the server sent: answers its SETTINGS and PINGs (a live HTTP/2 peer),
  // takes its window grants, and notes how the call ended, if it did.
  void Receive(Outcomes* outcomes) {
    char buf[16384];
    while (!ended) {
      const ssize_t n = recv(fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n == 0) return End(outcomes, "connection closed by the server", "EOF");
      if (n < 0) break;
      in.append(buf, static_cast<size_t>(n));
    }
    while (!ended && in.size() >= 9) {
      const size_t len = (static_cast<uint8_t>(in[0]) << 16) | (static_cast<uint8_t>(in[1]) << 8) | static_cast<uint8_t>(in[2]);
      if (in.size() < 9 + len) break;
      const uint8_t type = static_cast<uint8_t>(in[3]), flags = static_cast<uint8_t>(in[4]);
      const uint32_t stream = Get32(in, 5) & 0x7fffffff;
      const std::string payload = in.substr(9, len);
      in.erase(0, 9 + len);
      switch (type) {
        case 0x0:  // DATA: an answer, which the application never reads
          answer_bytes += static_cast<int64_t>(len);
          if (flags & 0x1) End(outcomes, "call ended (DATA END_STREAM)", "");
          break;
        case 0x1:
          if (flags & 0x1) End(outcomes, "call ended, " + TrailerStatus(payload), "trailers");
          break;
        case 0x3:
          End(outcomes, "call reset (RST_STREAM)", "RST_STREAM");
          break;
        case 0x4:
          if (flags & 0x1) break;
          for (size_t at = 0; at + 6 <= payload.size(); at += 6)
            if (payload[at] == 0 && payload[at + 1] == 0x4)  // INITIAL_WINDOW_SIZE
              send_window += static_cast<int64_t>(Get32(payload, at + 2)) - 65535;
          settings_to_ack = true;
          AckSettingsOnceDue();
          break;
        case 0x6:
          if (!(flags & 0x1)) SendRaw(H2Frame(0x6, 0x1, 0, payload));
          break;
        case 0x7:
          End(outcomes, "connection ended (GOAWAY)", "GOAWAY " + (payload.size() > 8 ? payload.substr(8) : ""));
          break;
        case 0x8:
          if (payload.size() == 4) (stream == 0 ? conn_window : send_window) += Get32(payload, 0) & 0x7fffffff;
          break;
        default:
          break;
      }
    }
  }
  void End(Outcomes* outcomes, const std::string& how, const std::string& example) {
    outcomes->Add(variant.empty() ? how : variant + ": " + how, example, SecondsSince(t0));
    ended = true;
  }
  // gRPC writes grpc-status as a literal whose value is a short digit string.
  static std::string TrailerStatus(const std::string& block) {
    const auto at = block.find("grpc-status");
    if (at == std::string::npos || at + 12 >= block.size() || (block[at + 11] & 0x80)) return "trailers";
    const size_t vlen = static_cast<uint8_t>(block[at + 11]);
    if (at + 12 + vlen > block.size()) return "trailers";
    return Outcomes::CodeName(static_cast<grpc::StatusCode>(std::atoi(block.substr(at + 12, vlen).c_str())));
  }
};

Result<sockaddr_in> Ipv4Address(const std::string& addr) {
  const auto colon = addr.rfind(':');
  if (colon == std::string::npos) return InvalidArgument("--server: raw HTTP/2 modes need host:port, got '" + addr + "'");
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<uint16_t>(std::atoi(addr.c_str() + colon + 1)));
  const std::string host = addr.substr(0, colon) == "localhost" ? "127.0.0.1" : addr.substr(0, colon);
  if (inet_pton(AF_INET, host.c_str(), &sa.sin_addr) != 1)
    return InvalidArgument("raw HTTP/2 modes speak to IPv4 addresses only, got '" + host + "'");
  return sa;
}

// Opens `n` raw connections; `prepare(i, call)` sets each one's variant and first bytes.
Result<std::vector<RawCall>> OpenRaw(const HostileOptions& o, int n, const std::function<void(int, RawCall*)>& prepare) {
  NATMO_ASSIGN_OR_RETURN(const sockaddr_in sa, Ipv4Address(o.remote.client.address));
  std::vector<RawCall> calls(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    RawCall& c = calls[static_cast<size_t>(i)];
    c.fd = socket(AF_INET, SOCK_STREAM, 0);
    const int one = 1;
    if (c.fd < 0 || setsockopt(c.fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one) != 0 ||
        connect(c.fd, reinterpret_cast<const sockaddr*>(&sa), sizeof sa) != 0)
      return Unavailable(fmt::format("cannot connect to {}: {}", o.remote.client.address, strerror(errno)));
    c.t0 = Clock::now();
    prepare(i, &c);
  }
  return calls;
}

// Polls the calls for `seconds`, `tick()` every `tick_seconds` (a poll wakes for the next
// tick, so a short tick keeps its schedule); closes them; returns how many the server had
// not ended.
int64_t DriveRaw(std::vector<RawCall>& calls, Outcomes* outcomes, double seconds, double tick_seconds,
                 const std::function<void()>& tick) {
  const auto t0 = Clock::now();
  double next_tick = tick_seconds;
  while (SecondsSince(t0) < seconds) {
    std::vector<pollfd> fds;
    std::vector<RawCall*> of;
    for (auto& c : calls)
      if (!c.ended) {
        fds.push_back({c.fd, POLLIN, 0});
        of.push_back(&c);
      }
    if (fds.empty()) break;
    const double until_tick_ms = (next_tick - SecondsSince(t0)) * 1000;
    poll(fds.data(), fds.size(), static_cast<int>(std::clamp(std::ceil(until_tick_ms), 0.0, 10.0)));
    for (size_t i = 0; i < fds.size(); ++i)
      if (fds[i].revents) of[i]->Receive(outcomes);
    while (SecondsSince(t0) >= next_tick) {
      next_tick += tick_seconds;
      tick();
    }
  }
  int64_t still_open = 0;
  for (auto& c : calls) {
    still_open += !c.ended;
    close(c.fd);
  }
  return still_open;
}

Result<json> RunSlowBytes(const HostileOptions& o, const Target& t) {
  size_t headers_end = 0;
  const std::string bytes = CallOpening(t, o.remote.client.address, &headers_end);
  Outcomes outcomes;
  // Odd clients trickle from the first byte; even ones send the call's headers at once
  // and trickle its first message.
  NATMO_ASSIGN_OR_RETURN(auto calls, OpenRaw(o, o.clients, [&](int i, RawCall* c) {
                           c->variant = i % 2 ? "from preface" : "in message";
                           c->out = bytes;
                           if (i % 2 == 0) c->SendSome(headers_end);
                         }));
  const int64_t still_open = DriveRaw(calls, &outcomes, o.seconds, 1.0, [&] {
    for (auto& c : calls) c.SendSome(1);
  });
  return json{{"connections", o.clients}, {"ended", outcomes.ToJson()}, {"still_open_at_end", still_open},
              {"bytes_per_call", bytes.size()}, {"headers_bytes", headers_end}};
}

Result<json> RunNoRead(const HostileOptions& o, const Target& t) {
  // A 2 KiB window a stream: the server's answers (~36 bytes a frame) fill it in ~2 s at
  // 30 Hz, as a peer that stopped reading fills any window sooner or later.
  constexpr uint32_t kWindow = 2048;
  size_t headers_end = 0;
  const std::string opening = CallOpening(t, o.remote.client.address, &headers_end, kWindow);
  std::vector<std::string> frames;
  for (const auto& f : t.frames) {
    v1::StreamScoreRequest r;
    *r.mutable_frame() = f;
    frames.push_back(GrpcData(r));
  }
  Outcomes outcomes;
  NATMO_ASSIGN_OR_RETURN(auto calls, OpenRaw(o, o.clients, [&](int, RawCall* c) {
                           c->out = opening;
                           c->preface_and_settings_bytes += 6;
                           c->SendSome(opening.size());
                         }));
  // 30 frames a second each while the server grants window for them; a frame it has no
  // room for waits (as a client library's write would). Client i sends at phase i / N of
  // the frame period, as bench-load's well-behaved streams do (in kPhases groups), or with
  // --in-step all on one tick: a burst of N frames every period, which slows the others
  // as much when N well-behaved clients send in step.
  constexpr int kPhases = 32;
  const int phases = o.in_step ? 1 : kPhases;
  int64_t tick = 0, frames_sent = 0, held_back = 0;
  const int64_t still_open = DriveRaw(calls, &outcomes, o.seconds, 1.0 / (30.0 * phases), [&] {
    const int phase = static_cast<int>(tick % phases);
    const std::string& f = frames[static_cast<size_t>(tick / phases) % frames.size()];
    ++tick;
    const auto data = static_cast<int64_t>(f.size() - 9);
    for (size_t i = 0; i < calls.size(); ++i) {
      RawCall& c = calls[i];
      if (c.ended || static_cast<int>(i * static_cast<size_t>(phases) / calls.size()) != phase) continue;
      if (c.sent < c.out.size() || c.send_window < data || c.conn_window < data) {
        ++held_back;
        continue;
      }
      c.send_window -= data;
      c.conn_window -= data;
      c.out += f;
      c.SendSome(f.size());
      ++frames_sent;
    }
  });
  int64_t answer_bytes = 0;
  for (const auto& c : calls) answer_bytes += c.answer_bytes;
  return json{{"calls", o.clients}, {"ended", outcomes.ToJson()}, {"still_open_at_end", still_open},
              {"frames_sent", frames_sent}, {"frames_held_by_flow_control", held_back},
              {"answer_bytes_received_unread", answer_bytes},
              {"sends", o.in_step ? "in step" : "spread over the frame period"}};
}

// ---- cancel-storm ---------------------------------------------------------------------

// A StreamScore call cancelled as soon as it starts; deletes itself when done.
class CancelledStream final : public grpc::ClientBidiReactor<v1::StreamScoreRequest, v1::StreamScoreResponse> {
 public:
  CancelledStream(v1::Naturalness::Stub* stub, const v1::StreamStart& start, Outcomes* out, std::atomic<int>* in_flight)
      : out_(out), in_flight_(in_flight) {
    stub->async()->StreamScore(&ctx_, this);
    request_.mutable_start()->CopyFrom(start);
    StartWrite(&request_);
    StartRead(&response_);
    AddHold();  // OnDone (which deletes this) waits until the cancel below is in
    StartCall();
    ctx_.TryCancel();
    RemoveHold();
  }
  void OnDone(const grpc::Status& s) override {
    out_->Add(s);
    --*in_flight_;
    delete this;
  }

 private:
  grpc::ClientContext ctx_;
  v1::StreamScoreRequest request_;
  v1::StreamScoreResponse response_;
  Outcomes* out_;
  std::atomic<int>* in_flight_;
};

json RunCancelStorm(const HostileOptions& o, Target& t) {
  Outcomes streams, unary;
  std::atomic<int> in_flight{0};
  v1::ScoreSequenceRequest req;
  *req.mutable_clip() = t.clip;
  req.mutable_options()->set_omit_frames(true);
  const auto t0 = Clock::now();
  int64_t opened = 0;
  constexpr int kMaxInFlight = 2000;
  while (SecondsSince(t0) < o.seconds) {
    const auto due = static_cast<int64_t>(SecondsSince(t0) * o.rate);
    for (; opened < due && in_flight < kMaxInFlight; ++opened) {
      ++in_flight;
      if (opened % 2 == 0) {
        new CancelledStream(t.stub(static_cast<size_t>(opened)), t.start, &streams, &in_flight);
      } else {
        // Shared by the callback and this thread's cancel: the last of the two deletes it.
        struct Unary {
          grpc::ClientContext ctx;
          v1::ScoreSequenceResponse resp;
          std::atomic<int> refs{2};
          void Release() {
            if (--refs == 0) delete this;
          }
        };
        auto* u = new Unary;
        t.stub(static_cast<size_t>(opened))->async()->ScoreSequence(&u->ctx, &req, &u->resp, [u, &unary, &in_flight](grpc::Status s) {
          unary.Add(s);
          --in_flight;
          u->Release();
        });
        u->ctx.TryCancel();
        u->Release();
      }
    }
    SleepFor(0.001);
  }
  const double elapsed = SecondsSince(t0);
  while (in_flight > 0) SleepFor(0.01);
  return {{"calls", opened}, {"calls_per_second", static_cast<double>(opened) / elapsed},
          {"stream_calls", streams.ToJson()}, {"unary_calls", unary.ToJson()}};
}

// ---- bad-frames -------------------------------------------------------------------------

struct BadCase {
  std::string name;
  grpc::StatusCode expected;
};

// One misbehaving call of case `k`; returns its status (for StreamScoreMany, the first
// item error's code, the call itself ending OK).
grpc::Status RunBadCase(int k, Target& t, v1::Naturalness::Stub* stub) {
  v1::Frame frame = t.frames[0];
  auto stream = [&](std::vector<v1::StreamScoreRequest> msgs) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    auto rw = stub->StreamScore(&ctx);
    for (const auto& m : msgs)
      if (!rw->Write(m)) break;
    rw->WritesDone();
    v1::StreamScoreResponse r;
    while (rw->Read(&r)) {}
    return rw->Finish();
  };
  v1::StreamScoreRequest start, fr, empty;
  *start.mutable_start() = t.start;
  *fr.mutable_frame() = frame;
  switch (k) {
    case 0:
      return stream({fr});  // frame before start
    case 1:
      return stream({start, fr, start});
    case 2: {
      v1::StreamScoreRequest nan = fr;
      nan.mutable_frame()->mutable_joints(3)->set_w(std::numeric_limits<double>::quiet_NaN());
      return stream({start, fr, nan});
    }
    case 3: {
      v1::StreamScoreRequest few = fr;
      while (few.frame().joints_size() > 5) few.mutable_frame()->mutable_joints()->RemoveLast();
      return stream({start, few});
    }
    case 4:
      return stream({start, empty});
    case 5: {
      v1::StreamScoreRequest bad = start;
      bad.mutable_start()->mutable_model()->set_name("no-such-model");
      return stream({bad, fr});
    }
    case 6: {
      v1::StreamScoreRequest bad = start;
      bad.mutable_start()->set_frame_rate(std::numeric_limits<double>::quiet_NaN());
      return stream({bad, fr});
    }
    case 7:
    case 8:
    case 9: {  // StreamScoreMany: frame for a stream never started / end first / two starts
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      auto rw = stub->StreamScoreMany(&ctx);
      v1::StreamManyRequest m;
      auto* a = m.add_items();
      a->set_stream(7);
      if (k == 7) *a->mutable_frame() = frame;
      if (k == 8) a->set_end(true);
      if (k == 9) {
        *a->mutable_start() = t.start;
        auto* b = m.add_items();
        b->set_stream(7);
        *b->mutable_start() = t.start;
      }
      rw->Write(m);
      rw->WritesDone();
      v1::StreamManyResponse r;
      grpc::Status item_error = grpc::Status::OK;
      while (rw->Read(&r))
        for (const auto& ans : r.answers())
          if (ans.has_error() && item_error.ok())
            item_error = grpc::Status(static_cast<grpc::StatusCode>(ans.error().code()), ans.error().message());
      const grpc::Status call = rw->Finish();
      return call.ok() ? item_error : call;
    }
    case 10: {  // a clip of frames with a NaN root position
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      v1::ScoreSequenceRequest req;
      auto* sm = req.mutable_clip()->mutable_frames();
      sm->set_profile(t.start.profile());
      sm->set_frame_rate(30);
      for (int i = 0; i < 40; ++i) *sm->add_frames() = t.frames[static_cast<size_t>(i) % t.frames.size()];
      sm->mutable_frames(20)->mutable_root_position()->set_x(std::numeric_limits<double>::infinity());
      v1::ScoreSequenceResponse resp;
      return stub->ScoreSequence(&ctx, req, &resp);
    }
    default: {  // the clip's file cut in half
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      v1::ScoreSequenceRequest req;
      *req.mutable_clip() = t.clip;
      auto* f = req.mutable_clip()->mutable_file();
      if (!f->text().empty()) f->set_text(f->text().substr(0, f->text().size() / 2));
      if (!f->data().empty()) f->set_data(f->data().substr(0, f->data().size() / 2));
      v1::ScoreSequenceResponse resp;
      return stub->ScoreSequence(&ctx, req, &resp);
    }
  }
}

json RunBadFrames(const HostileOptions& o, Target& t) {
  const std::vector<BadCase> cases = {
      {"frame before StreamStart", grpc::StatusCode::INVALID_ARGUMENT},
      {"second StreamStart", grpc::StatusCode::INVALID_ARGUMENT},
      {"NaN joint rotation", grpc::StatusCode::INVALID_ARGUMENT},
      {"5 joints instead of 18", grpc::StatusCode::INVALID_ARGUMENT},
      {"empty stream message", grpc::StatusCode::INVALID_ARGUMENT},
      {"unknown model", grpc::StatusCode::NOT_FOUND},
      {"NaN frame rate", grpc::StatusCode::INVALID_ARGUMENT},
      {"StreamScoreMany frame before its start", grpc::StatusCode::INVALID_ARGUMENT},
      {"StreamScoreMany end before its start", grpc::StatusCode::INVALID_ARGUMENT},
      {"StreamScoreMany two starts", grpc::StatusCode::INVALID_ARGUMENT},
      {"ScoreSequence infinite root position", grpc::StatusCode::INVALID_ARGUMENT},
      {"ScoreSequence file cut in half", grpc::StatusCode::INVALID_ARGUMENT},
  };
  std::vector<Outcomes> got(cases.size());
  std::atomic<int64_t> unexpected{0}, calls{0};
  std::vector<std::thread> threads;
  const auto t0 = Clock::now();
  for (int c = 0; c < o.clients; ++c)
    threads.emplace_back([&, c] {
      for (size_t k = static_cast<size_t>(c) % cases.size(); SecondsSince(t0) < o.seconds; k = (k + 1) % cases.size()) {
        const grpc::Status s = RunBadCase(static_cast<int>(k), t, t.stub(static_cast<size_t>(c)));
        got[k].Add(s);
        ++calls;
        if (s.error_code() != cases[k].expected) ++unexpected;
      }
    });
  for (auto& th : threads) th.join();
  json per_case = json::array();
  for (size_t k = 0; k < cases.size(); ++k)
    per_case.push_back({{"case", cases[k].name}, {"expected", Outcomes::CodeName(cases[k].expected)}, {"ended", got[k].ToJson()}});
  return {{"calls", calls.load()}, {"unexpected_status", unexpected.load()}, {"cases", per_case}};
}

// ---- max-messages -------------------------------------------------------------------------

json RunMaxMessages(const HostileOptions& o, Target& t) {
  // The clip's frames repeated until the request nears --message-mb or --max-frames.
  v1::ScoreSequenceRequest req;
  *req.mutable_model() = t.start.model();
  req.mutable_options()->set_omit_frames(true);
  auto* sm = req.mutable_clip()->mutable_frames();
  sm->set_profile(t.start.profile());
  sm->set_frame_rate(30);
  const size_t frame_bytes = t.frames[0].ByteSizeLong() + 3;
  const auto budget = static_cast<size_t>(o.message_mb * 1024 * 1024 * 0.98);
  for (size_t i = 0; (static_cast<size_t>(sm->frames_size()) + 1) * frame_bytes < budget &&
                     sm->frames_size() < o.max_frames; ++i)
    *sm->add_frames() = t.frames[i % t.frames.size()];
  const size_t bytes = req.ByteSizeLong();
  Outcomes outcomes;
  std::vector<std::thread> threads;
  const auto t0 = Clock::now();
  for (int c = 0; c < o.clients; ++c)
    threads.emplace_back([&, c] {
      while (SecondsSince(t0) < o.seconds) {
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
        v1::ScoreSequenceResponse resp;
        const auto sent = Clock::now();
        const grpc::Status s = t.stub(static_cast<size_t>(c))->ScoreSequence(&ctx, req, &resp);
        outcomes.Add(s, SecondsSince(sent));
      }
    });
  for (auto& th : threads) th.join();
  return {{"message_bytes", bytes}, {"frames_per_message", sm->frames_size()}, {"ended", outcomes.ToJson()}};
}

int RunHostile(const HostileOptions& o) {
  auto fail = [](const Status& s) {
    std::cerr << "natmo bench-hostile: " << s.ToString() << "\n";
    return kExitError;
  };
  if (o.clients < 1 || !(o.seconds > 0)) return fail(InvalidArgument("--clients and --seconds must be positive"));
  const bool stream_mode = o.mode == "idle" || o.mode == "over-limit";
  auto target = Connect(o, stream_mode ? std::max(1, o.clients / 100) : std::max(1, std::min(o.clients, 8)));
  if (!target.ok()) return fail(target.status());
  Target& t = *target;
  Result<json> run = InvalidArgument("unknown --mode '" + o.mode + "'");
  if (o.mode == "idle") run = RunScripted(o, t, /*send_start=*/false, 0);
  if (o.mode == "no-read") run = RunNoRead(o, t);
  if (o.mode == "over-limit") run = RunScripted(o, t, /*send_start=*/true, 1.0);
  if (o.mode == "slow-bytes") run = RunSlowBytes(o, t);
  if (o.mode == "cancel-storm") run = RunCancelStorm(o, t);
  if (o.mode == "bad-frames") run = RunBadFrames(o, t);
  if (o.mode == "max-messages") run = RunMaxMessages(o, t);
  if (!run.ok()) return fail(run.status());
  json result = std::move(run).value();
  result["mode"] = o.mode;
  result["seconds"] = o.seconds;
  if (o.json) {
    std::cout << result.dump(2) << "\n";
  } else {
    std::cout << "bench-hostile " << o.mode << ":\n" << result.dump(2) << "\n";
  }
  return kExitOk;
}

}  // namespace

void AddBenchHostileCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<HostileOptions>();
  auto* cmd = app.add_subcommand("bench-hostile",
                                 "Misbehaving clients for reliability runs (issue 30): idle, slow-bytes, no-read, "
                                 "cancel-storm, bad-frames, max-messages, over-limit; reports how the server ended them");
  AddRemoteOptions(cmd, &o->remote);
  AddMotionFileOptions(cmd, &o->motion);
  cmd->add_option("file", o->file, "Motion file whose frames the clients send")->required();
  cmd->add_option("--mode", o->mode, "What the clients do wrong (slow-bytes and no-read speak plaintext HTTP/2 to an IPv4 "
                                     "--server themselves)")
      ->required()
      ->check(CLI::IsMember({"idle", "slow-bytes", "no-read", "cancel-storm", "bad-frames", "max-messages", "over-limit"}));
  cmd->add_option("--clients", o->clients, "Misbehaving calls, connections or threads")->capture_default_str();
  cmd->add_option("--seconds", o->seconds, "How long to misbehave")->capture_default_str();
  cmd->add_option("--rate", o->rate, "cancel-storm: calls opened (and cancelled) a second")->capture_default_str();
  cmd->add_option("--message-mb", o->message_mb, "max-messages: request size (the server's --max-message-mb)")
      ->capture_default_str();
  cmd->add_option("--max-frames", o->max_frames, "max-messages: frames per request at most (the server's --max-frames)")
      ->capture_default_str();
  cmd->add_flag("--in-step", o->in_step,
                "no-read, over-limit: every client sends its frame on the same tick (a burst of --clients "
                "frames every period) instead of at its own phase of it");
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->callback([o, exit_code] { *exit_code = RunHostile(*o); });
}

}  // namespace natmo::cli
