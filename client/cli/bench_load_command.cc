// natmo bench-load: a load generator for natmo-server (issue 6). N concurrent StreamScore
// calls each send a clip's frames at a fixed rate (looping the clip) for a bounded time,
// or N closed-loop unary ScoreSequence clients; reports throughput, p50/p99/p999 latency
// and errors. Streams run on gRPC's callback API, so 1,000 streams need no 2,000 threads.
//
// Frame latency: from sending the input frame that completes a model frame's window (the
// next one: velocities are central differences) to receiving that frame's answer. With
// --warmup-seconds, frames that fall due in the warm-up are sent and answered but reported
// apart; the JSON's timeline gives each second's percentiles, so a start-up transient and
// a steady state can be told apart.
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "client/cli/commands.h"
#include "client/cli/load_call.h"
#include "client/cli/remote.h"
#include "core/common/arena_message.h"
#include "core/features/features.h"
#include "core/motion/motion_file.h"
#include "core/motion/resample.h"

namespace natmo::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct BenchLoadOptions {
  RemoteOptions remote;
  std::string file;
  MotionFileOptions motion;
  int streams = 64;
  int unary = 0;
  double rate = 30.0;
  double seconds = 10.0;
  int channels = 0;
  int multiplex = 0;     // logical streams per StreamScoreMany call; 0 = one StreamScore call each
  double tick_ms = 1.0;  // with --multiplex: frames due within a tick travel in one message
  std::string phases = "grouped";  // with --multiplex: how streams' phases map to calls (CallOf)
  bool in_step = false;             // StreamScore streams all send on one tick (a burst a period)
  double warmup_seconds = 0;
  bool json = false;
};

// One answered frame: when its input fell due (or was sent), how long its answer took, and
// (with --multiplex) how much of that it waited in the load generator before its message's
// write began: the generator's own lag, on a machine it shares with the server.
struct FrameSample {
  Clock::time_point due;
  double ms;
  double send_delay_ms = 0;
};

struct Latencies {
  std::mutex mu;
  std::vector<double> ms;
  void Add(const std::vector<double>& v) {
    std::lock_guard<std::mutex> lock(mu);
    ms.insert(ms.end(), v.begin(), v.end());
  }
};

double Percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * v.size())) - (q > 0 ? 1 : 0));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

// One StreamScore call driven by the scheduler thread: SendNext() at each tick, answers
// timed against the send of their triggering input frame.
class LoadStream final : public LoadCall<v1::StreamScoreRequest, v1::StreamScoreResponse> {
 public:
  LoadStream(v1::Naturalness::Stub* stub, const v1::StreamStart& start, const std::vector<v1::Frame>* frames,
             double input_per_model_frame, size_t expected_sends)
      : frames_(frames), step_(input_per_model_frame) {
    send_times_.reserve(expected_sends + 2);
    latencies_.reserve(expected_sends);
    stub->async()->StreamScore(&ctx_, this);
    request_.mutable_start()->CopyFrom(start);
    writing_ = true;
    StartWrite(&request_);
    StartRead(&response_);
    StartCall();
  }

  // Scheduler thread: the next frame is due now. It goes out at once, or right after the
  // write in flight (counted as "queued"); its latency counts from now either way.
  // Decisions are made under the lock, gRPC operations started outside it.
  void SendNext() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (done_ || closing_) return;
      send_times_.push_back(Clock::now());
      if (writing_) {
        ++due_;
        ++queued_;
        return;
      }
      PrepareNextLocked();
    }
    StartWrite(&request_);
  }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    if (response_.has_frame()) {
      const auto now = Clock::now();
      std::lock_guard<std::mutex> lock(mu_);
      // Model frame f is answered when input frame ceil((f + 1) * step) arrives.
      const size_t trigger = static_cast<size_t>(std::ceil((response_.frame().frame() + 1) * step_ - 1e-9));
      if (trigger < send_times_.size())
        latencies_.push_back({send_times_[trigger], std::chrono::duration<double, std::milli>(now - send_times_[trigger]).count()});
      ++answers_;
    } else if (response_.has_summary()) {
      std::lock_guard<std::mutex> lock(mu_);
      summary_ = true;
    }
    StartRead(&response_);
  }
  void PrepareNextLocked() {
    request_.mutable_frame()->CopyFrom((*frames_)[sent_ % frames_->size()]);
    ++sent_;
    writing_ = true;
  }
  bool TakeNextLocked() override {
    if (due_ == 0) return false;
    --due_;
    PrepareNextLocked();
    return true;
  }
  // After WaitUntil() returned true.
  const std::vector<FrameSample>& latencies() const { return latencies_; }
  size_t sent() const { return sent_; }
  size_t answers() const { return answers_; }
  size_t queued() const { return queued_; }
  bool summary() const { return summary_; }

 private:
  v1::StreamScoreRequest* InFlight() override { return &request_; }

  const std::vector<v1::Frame>* frames_;
  double step_;
  v1::StreamScoreRequest request_;
  v1::StreamScoreResponse response_;
  bool summary_ = false;
  size_t sent_ = 0, answers_ = 0, queued_ = 0, due_ = 0;
  std::vector<Clock::time_point> send_times_;
  std::vector<FrameSample> latencies_;
};

// One StreamScoreMany call carrying `count` logical streams (ids 0..count-1). The scheduler
// hands it, at each tick, the frames that fell due since the last; they go out as one
// message, or join the next one while a write is in flight. Latency counts from when a
// frame fell due, so the tick's batching delay is part of it.
class LoadManyCall final : public LoadCall<v1::StreamManyRequest, v1::StreamManyResponse> {
 public:
  LoadManyCall(v1::Naturalness::Stub* stub, const v1::StreamStart& start, int count, double input_per_model_frame,
               size_t expected_sends)
      : step_(input_per_model_frame), due_(count), written_(count), latencies_(count), summaries_(count, false),
        failed_(count, false) {
    for (auto& d : due_) d.reserve(expected_sends + 2);
    for (auto& d : written_) d.reserve(expected_sends + 2);
    for (auto& l : latencies_) l.reserve(expected_sends + 2);
    stub->async()->StreamScoreMany(&ctx_, this);
    v1::StreamManyRequest* first = buffers_[0].Fresh();
    for (int i = 0; i < count; ++i) {
      auto* item = first->add_items();
      item->set_stream(static_cast<uint64_t>(i));
      *item->mutable_start() = start;
    }
    pending_ = buffers_[1].Fresh();
    writing_ = true;
    StartWrite(first);
    StartRead(response_.Fresh());
    StartCall();
  }

  // Scheduler thread: logical stream `i`'s next frame fell due at `when`.
  void Add(int i, const v1::Frame& frame, Clock::time_point when) {
    std::lock_guard<std::mutex> lock(mu_);
    if (done_ || closing_ || failed_[i]) return;  // a failed logical stream sends no more
    due_[i].push_back(when);
    pending_streams_.push_back(i);
    auto* item = pending_->add_items();
    item->set_stream(static_cast<uint64_t>(i));
    *item->mutable_frame() = frame;
    ++sent_;
  }
  // Scheduler thread, after the tick's Add()s: send what is pending unless a write is out.
  void Flush() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (done_ || writing_ || pending_->items_size() == 0) {
        if (writing_ && pending_->items_size() > 0) ++merged_;
        return;
      }
      TakePendingLocked();
    }
    StartWrite(InFlight());
  }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    const auto now = Clock::now();
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (const auto& a : response_.get()->answers()) {
        const size_t i = static_cast<size_t>(a.stream());
        if (i >= due_.size()) {
          ++errors_;
          continue;
        }
        if (a.has_frame()) {
          const size_t trigger = static_cast<size_t>(std::ceil((a.frame().frame() + 1) * step_ - 1e-9));
          if (trigger < written_[i].size())  // written_ is never longer than due_
            latencies_[i].push_back({due_[i][trigger], std::chrono::duration<double, std::milli>(now - due_[i][trigger]).count(),
                                     std::chrono::duration<double, std::milli>(written_[i][trigger] - due_[i][trigger]).count()});
          ++answers_;
        } else if (a.has_summary()) {
          summaries_[i] = true;
        } else if (a.has_error() && !failed_[i]) {  // one error per logical stream: it has ended
          failed_[i] = true;
          ++errors_;
          if (first_error_.empty()) first_error_ = "logical stream " + std::to_string(i) + ": " + a.error().message();
        }
      }
    }
    StartRead(response_.Fresh());
  }
  // After WaitUntil() returned true.
  const std::vector<std::vector<FrameSample>>& latencies() const { return latencies_; }
  size_t sent() const { return sent_; }
  size_t answers() const { return answers_; }
  size_t merged() const { return merged_; }
  size_t errors() const { return errors_; }
  size_t summaries() const { return static_cast<size_t>(std::count(summaries_.begin(), summaries_.end(), true)); }
  const std::string& first_error() const { return first_error_; }

 private:
  void TakePendingLocked() {
    const auto now = Clock::now();
    for (const int i : pending_streams_) written_[i].push_back(now);
    pending_streams_.clear();
    // The pending message goes out; the last one written (its write is done) is reset to
    // collect the next ticks' frames. Two arenas in turn: no copy, no allocation.
    in_flight_ = 1 - in_flight_;
    pending_ = buffers_[1 - in_flight_].Fresh();
    writing_ = true;
  }
  bool TakeNextLocked() override {
    if (pending_->items_size() == 0) return false;
    TakePendingLocked();
    return true;
  }
  v1::StreamManyRequest* InFlight() override { return buffers_[in_flight_].get(); }

  double step_;
  // A tick's message is ~30 frames of ~700 bytes; the answers ~30 of ~100.
  ArenaMessage<v1::StreamManyRequest, 64 << 10> buffers_[2];
  int in_flight_ = 0;                     // buffers_[in_flight_] is written or was last
  v1::StreamManyRequest* pending_;        // buffers_[1 - in_flight_]: the next ticks' frames
  ArenaMessage<v1::StreamManyResponse, 16 << 10> response_;
  size_t sent_ = 0, answers_ = 0, merged_ = 0, errors_ = 0;
  std::vector<std::vector<Clock::time_point>> due_, written_;  // per logical stream, per frame
  std::vector<int> pending_streams_;                           // whose frames pending_ holds
  std::vector<std::vector<FrameSample>> latencies_;
  std::vector<bool> summaries_, failed_;
  std::string first_error_;
};

// Which call carries logical stream g (whose frames fall due at phase g / N of the
// period), and its index there. Grouped (the default): calls take consecutive runs of g,
// so a call's streams fall due close together (as one client advancing its streams
// together would send them) and each tick's frames travel in one call's message. Spread:
// call g mod C, so every call's streams spread over the whole period and each tick sends
// a smaller message on every call (more messages; every call busy at once).
std::pair<int, int> CallOf(const BenchLoadOptions& o, int calls, int g) {
  if (o.phases == "grouped") return {g / o.multiplex, g % o.multiplex};
  return {g % calls, g / calls};
}
int CallSize(const BenchLoadOptions& o, int calls, int c) {
  if (o.phases == "grouped") return std::min(o.multiplex, o.streams - c * o.multiplex);
  return o.streams / calls + (c < o.streams % calls ? 1 : 0);
}

nlohmann::json Summarize(std::vector<double>& ms, double seconds, size_t count) {
  return {{"count", count}, {"per_second", count / seconds},  {"p50_ms", Percentile(ms, 0.50)},
          {"p99_ms", Percentile(ms, 0.99)}, {"p999_ms", Percentile(ms, 0.999)},
          {"max_ms", ms.empty() ? 0.0 : *std::max_element(ms.begin(), ms.end())}};
}

// Each whole second of the run (by when frames fell due): count, p50, p99, max.
nlohmann::json Timeline(const std::vector<FrameSample>& samples, Clock::time_point t0) {
  std::vector<std::vector<double>> by_second;
  for (const auto& s : samples) {
    const double at = std::chrono::duration<double>(s.due - t0).count();
    const size_t k = at > 0 ? static_cast<size_t>(at) : 0;
    if (k >= by_second.size()) by_second.resize(k + 1);
    by_second[k].push_back(s.ms);
  }
  nlohmann::json out = nlohmann::json::array();
  for (size_t k = 0; k < by_second.size(); ++k) {
    auto& ms = by_second[k];
    out.push_back({{"second", k}, {"count", ms.size()}, {"p50_ms", Percentile(ms, 0.50)}, {"p99_ms", Percentile(ms, 0.99)},
                   {"max_ms", ms.empty() ? 0.0 : *std::max_element(ms.begin(), ms.end())}});
  }
  return out;
}

int RunBenchLoad(const BenchLoadOptions& o) {
  auto fail = [](const Status& s) {
    std::cerr << "natmo bench-load: " << s.ToString() << "\n";
    return kExitError;
  };
  if (o.streams < 0 || o.unary < 0 || o.streams + o.unary == 0)
    return fail(InvalidArgument("--streams and --unary: at least one client"));
  if (!(o.rate > 0) || !(o.seconds > 0)) return fail(InvalidArgument("--rate and --seconds must be positive"));
  if (!(o.warmup_seconds >= 0)) return fail(InvalidArgument("--warmup-seconds must be >= 0"));
  auto motion = LoadMotionFile(o.file, o.motion);
  if (!motion.ok()) return fail(motion.status());
  auto at_rate = Resample(*motion, o.rate);
  if (!at_rate.ok()) return fail(at_rate.status());
  if (o.multiplex < 0 || !(o.tick_ms > 0)) return fail(InvalidArgument("--multiplex must be >= 0 and --tick-ms positive"));
  const int many_calls = o.multiplex > 0 ? (o.streams + o.multiplex - 1) / o.multiplex : 0;
  // Multiplexed calls get a connection each (the server reads each call on one thread at a
  // time); plain streams and unary clients share one per 100.
  const int num_channels = o.channels > 0    ? o.channels
                           : many_calls > 0 ? many_calls + (o.unary + 99) / 100
                                            : std::max(1, (o.streams + o.unary + 99) / 100);
  std::vector<std::unique_ptr<client::Client>> clients;
  for (int c = 0; c < num_channels; ++c) {
    client::ClientOptions co = o.remote.client;
    co.private_connection = true;
    auto cl = client::Client::Connect(co);
    if (!cl.ok()) return fail(cl.status());
    clients.push_back(std::move(cl).value());
  }
  auto info = clients[0]->GetModel(o.remote.spec());
  if (!info.ok()) return fail(info.status());
  auto converted = client::FramesForModel(*at_rate, *info);
  if (!converted.ok()) return fail(converted.status());
  const std::vector<v1::Frame>* frames = &converted->frames;
  auto clip = client::ClipFromFile(o.file, o.motion);
  if (!clip.ok()) return fail(clip.status());
  std::vector<std::unique_ptr<v1::Naturalness::Stub>> stubs;
  for (auto& c : clients) stubs.push_back(v1::Naturalness::NewStub(c->channel()));

  v1::StreamStart start;
  start.mutable_model()->set_name(info->name());
  start.mutable_model()->set_version(info->version());
  start.set_profile(converted->profile_name);
  start.set_frame_rate(o.rate);
  const double period = 1.0 / o.rate;
  const size_t ticks = static_cast<size_t>((o.warmup_seconds + o.seconds) * o.rate);
  std::vector<std::unique_ptr<LoadStream>> streams;
  std::vector<std::unique_ptr<LoadManyCall>> calls;
  if (many_calls == 0) {
    for (int i = 0; i < o.streams; ++i)
      streams.push_back(std::make_unique<LoadStream>(stubs[i % stubs.size()].get(), start, &*frames, o.rate / kFeatureRate, ticks));
  } else {
    for (int c = 0; c < many_calls; ++c)
      calls.push_back(std::make_unique<LoadManyCall>(stubs[c % stubs.size()].get(), start, CallSize(o, many_calls, c),
                                                     o.rate / kFeatureRate, ticks));
  }

  // Unary clients: closed loop, one thread each.
  std::atomic<bool> stop{false};
  std::atomic<size_t> unary_ok{0}, unary_err{0};
  Latencies unary_ms;
  std::vector<std::thread> unary_threads;
  const auto t0 = Clock::now() + std::chrono::milliseconds(1);  // the scheduler's origin
  const auto measure_from = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.warmup_seconds));
  std::string first_error;
  std::mutex err_mu;
  for (int u = 0; u < o.unary; ++u)
    unary_threads.emplace_back([&, u] {
      v1::ScoreSequenceRequest req;
      *req.mutable_clip() = *clip;
      *req.mutable_model() = start.model();
      req.mutable_options()->set_omit_frames(true);
      std::vector<double> mine;
      while (!stop) {
        const auto sent_at = Clock::now();
        auto r = clients[u % clients.size()]->Score(req);
        if (r.ok()) {
          if (sent_at >= measure_from) mine.push_back(std::chrono::duration<double, std::milli>(Clock::now() - sent_at).count());
          ++unary_ok;
        } else {
          ++unary_err;
          std::lock_guard<std::mutex> lock(err_mu);
          if (first_error.empty()) first_error = r.status().ToString();
        }
      }
      unary_ms.Add(mine);
    });

  // The scheduler: stream i sends at t0 + (k + i / N) * period, spreading sends evenly
  // (with --in-step at t0 + k * period, every stream at once).
  if (!streams.empty()) {
    for (size_t k = 0; k < ticks; ++k)
      for (size_t i = 0; i < streams.size(); ++i) {
        std::this_thread::sleep_until(SendTime(t0, static_cast<double>(k), i, streams.size(), period, o.in_step));
        streams[i]->SendNext();
      }
  } else if (!calls.empty()) {
    // Logical stream g's k-th frame falls due at t0 + (k + g / N) * period, as above; each
    // tick hands every call the frames that fell due since the last one.
    const double tick = o.tick_ms / 1000.0;
    std::vector<size_t> next(static_cast<size_t>(o.streams), 0);
    std::vector<std::pair<int, int>> call_of(next.size());  // computed once, read every tick
    for (size_t g = 0; g < next.size(); ++g) call_of[g] = CallOf(o, many_calls, static_cast<int>(g));
    size_t remaining = next.size() * ticks;
    for (size_t tk = 1; remaining > 0; ++tk) {
      const auto now = t0 + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(static_cast<double>(tk) * tick));
      std::this_thread::sleep_until(now);
      for (size_t g = 0; g < next.size(); ++g) {
        const auto [c, local] = call_of[g];
        while (next[g] < ticks) {
          const auto due = SendTime(t0, static_cast<double>(next[g]), g, next.size(), period, /*in_step=*/false);
          if (due > now) break;
          calls[c]->Add(local, (*frames)[next[g] % frames->size()], due);
          ++next[g];
          --remaining;
        }
      }
      for (auto& c : calls) c->Flush();
    }
  } else {
    std::this_thread::sleep_until(measure_from + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.seconds)));
  }
  stop = true;
  const double elapsed = std::chrono::duration<double>(Clock::now() - measure_from).count();  // measured
  for (auto& s : streams) s->Close();
  const auto deadline = Clock::now() + std::chrono::seconds(30);
  for (auto& s : streams) {
    if (!s->WaitUntil(deadline)) {  // a stream that will not finish is an error, not a hang
      s->Cancel();
      s->WaitUntil(Clock::now() + std::chrono::hours(1));
    }
  }
  for (auto& c : calls) c->Close();
  for (auto& c : calls) {
    if (!c->WaitUntil(deadline)) {
      c->Cancel();
      c->WaitUntil(Clock::now() + std::chrono::hours(1));
    }
  }
  for (auto& t : unary_threads) t.join();

  std::vector<FrameSample> samples;
  size_t sent = 0, answers = 0, queued = 0, stream_errors = 0, summaries = 0;
  for (const auto& s : streams) {
    samples.insert(samples.end(), s->latencies().begin(), s->latencies().end());
    sent += s->sent();
    answers += s->answers();
    queued += s->queued();
    summaries += s->summary() ? 1 : 0;
    if (!s->status().ok()) {
      ++stream_errors;
      std::lock_guard<std::mutex> lock(err_mu);
      if (first_error.empty()) first_error = "stream: " + client::FromGrpcStatus(s->status()).ToString();
    }
  }
  for (const auto& c : calls) {
    for (const auto& l : c->latencies()) samples.insert(samples.end(), l.begin(), l.end());
    sent += c->sent();
    answers += c->answers();
    queued += c->merged();
    summaries += c->summaries();
    stream_errors += c->errors();
    std::lock_guard<std::mutex> lock(err_mu);
    if (!c->first_error().empty() && first_error.empty()) first_error = c->first_error();
    if (!c->status().ok()) {
      ++stream_errors;
      if (first_error.empty()) first_error = "StreamScoreMany: " + client::FromGrpcStatus(c->status()).ToString();
    }
  }
  std::vector<double> frame_ms, warmup_ms, send_delay_ms;
  for (const auto& s : samples) {
    (s.due >= measure_from ? frame_ms : warmup_ms).push_back(s.ms);
    if (s.due >= measure_from) send_delay_ms.push_back(s.send_delay_ms);
  }
  nlohmann::json out = {{"server", o.remote.client.address}, {"model", info->name() + " v" + std::to_string(info->version())},
                        {"clip", o.file}, {"seconds", elapsed}, {"channels", num_channels}};
  const size_t errors = stream_errors + unary_err;
  if (o.streams > 0) {
    out["streams"] = {{"count", o.streams}, {"rate_hz", o.rate}, {"frames_sent", sent}, {"answers", answers},
                      {"summaries", summaries}, {"errors", stream_errors}, {"queued_behind_a_write", queued},
                      {"frame_latency", Summarize(frame_ms, elapsed, frame_ms.size())},
                      {"timeline", Timeline(samples, t0)}};
    if (many_calls == 0) out["streams"]["sends"] = o.in_step ? "in step" : "spread over the frame period";
    if (o.warmup_seconds > 0)
      out["streams"]["warmup_frame_latency"] = Summarize(warmup_ms, o.warmup_seconds, warmup_ms.size());
    if (many_calls > 0) {
      out["streams"]["send_delay"] = Summarize(send_delay_ms, elapsed, send_delay_ms.size());
      out["streams"]["multiplex"] = o.multiplex;
      out["streams"]["calls"] = many_calls;
      out["streams"]["tick_ms"] = o.tick_ms;
      out["streams"]["phases"] = o.phases;
      nlohmann::json per_call = nlohmann::json::array(), sent_per_call = nlohmann::json::array();
      for (int c = 0; c < many_calls; ++c) {
        per_call.push_back(CallSize(o, many_calls, c));
        sent_per_call.push_back(calls[c]->sent());
      }
      out["streams"]["streams_per_call"] = per_call;
      out["streams"]["frames_sent_per_call"] = sent_per_call;
    }
  }
  if (o.unary > 0) {
    std::lock_guard<std::mutex> lock(unary_ms.mu);
    out["unary"] = {{"clients", o.unary}, {"errors", unary_err.load()},
                    {"requests", unary_ok.load()},  // warm-up's included; request_latency counts the measured ones
                    {"request_latency", Summarize(unary_ms.ms, elapsed, unary_ms.ms.size())}};
  }
  out["warmup_seconds"] = o.warmup_seconds;
  out["errors"] = errors;
  if (!first_error.empty()) out["first_error"] = first_error;
  if (o.json) {
    std::cout << out.dump(2) << "\n";
  } else {
    fmt::print("natmo bench-load: {} for {:.1f} s against {} ({}), {} connection(s)\n", o.file, elapsed,
               o.remote.client.address, out["model"].get<std::string>(), num_channels);
    if (o.streams > 0) {
      const auto& l = out["streams"]["frame_latency"];
      fmt::print("  streams  {:5d} at {:.0f} Hz: {} frames sent ({} queued behind a write), {} answers ({:.0f}/s), {} errors\n",
                 o.streams, o.rate, sent, queued, answers, answers / (elapsed + o.warmup_seconds), stream_errors);
      fmt::print("           frame latency p50 {:.3f} ms  p99 {:.3f} ms  p999 {:.3f} ms  max {:.3f} ms\n",
                 l["p50_ms"].get<double>(), l["p99_ms"].get<double>(), l["p999_ms"].get<double>(), l["max_ms"].get<double>());
      if (many_calls > 0) {
        const auto& d = out["streams"]["send_delay"];
        fmt::print("           of which in the load generator (due -> write) p50 {:.3f} ms  p99 {:.3f} ms  max {:.3f} ms\n",
                   d["p50_ms"].get<double>(), d["p99_ms"].get<double>(), d["max_ms"].get<double>());
      }
      if (o.warmup_seconds > 0) {
        const auto& w = out["streams"]["warmup_frame_latency"];
        fmt::print("           warm-up ({:.1f} s, not counted above) p50 {:.3f} ms  p99 {:.3f} ms  max {:.3f} ms\n",
                   o.warmup_seconds, w["p50_ms"].get<double>(), w["p99_ms"].get<double>(), w["max_ms"].get<double>());
      }
    }
    if (o.unary > 0) {
      const auto& l = out["unary"]["request_latency"];
      fmt::print("  unary    {:5d} clients: {} requests ({:.1f}/s), {} errors; latency p50 {:.2f} ms  p99 {:.2f} ms  p999 {:.2f} ms\n",
                 o.unary, l["count"].get<size_t>(), l["per_second"].get<double>(), unary_err.load(), l["p50_ms"].get<double>(),
                 l["p99_ms"].get<double>(), l["p999_ms"].get<double>());
    }
    if (!first_error.empty()) fmt::print("  first error: {}\n", first_error);
  }
  return errors == 0 ? kExitOk : kExitUnnatural;
}

}  // namespace

void AddBenchLoadCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<BenchLoadOptions>();
  CLI::App* cmd = app.add_subcommand(
      "bench-load", "Load a natmo-server with N concurrent streams (and/or unary clients) for a bounded time; "
                    "report throughput, p50/p99/p999 latency and errors (exit 0 no errors, 1 errors, 2 failure)");
  cmd->add_option("file", o->file, "Motion file each client sends (looped)")->required();
  AddRemoteOptions(cmd, &o->remote);
  o->remote.client.deadline_seconds = 60;
  cmd->add_option("--streams", o->streams, "Concurrent streams: StreamScore calls, or logical streams with --multiplex")
      ->capture_default_str();
  cmd->add_option("--unary", o->unary, "Closed-loop ScoreSequence clients")->capture_default_str();
  cmd->add_option("--rate", o->rate, "Frames per second each stream sends")->capture_default_str();
  cmd->add_option("--seconds", o->seconds, "How long to send and measure (after any warm-up)")->capture_default_str();
  cmd->add_option("--warmup-seconds", o->warmup_seconds,
                  "Send for this long first; those frames' latencies are reported apart (warmup_frame_latency)")
      ->capture_default_str();
  cmd->add_option("--connections", o->channels,
                  "TCP connections (default: one per multiplexed call, else one per 100 clients)");
  cmd->add_option("--multiplex", o->multiplex,
                  "Logical streams per StreamScoreMany call (0: one StreamScore call per stream)")
      ->capture_default_str();
  cmd->add_option("--tick-ms", o->tick_ms,
                  "With --multiplex: frames that fall due within a tick go in one message; latency counts from "
                  "when each fell due")
      ->capture_default_str();
  cmd->add_option("--phases", o->phases,
                  "With --multiplex: 'grouped' gives each call streams that fall due close together (one message a "
                  "tick, on one call at a time); 'spread' spreads every call's streams over the frame period (a "
                  "message a tick on every call)")
      ->check(CLI::IsMember({"grouped", "spread"}))
      ->capture_default_str();
  cmd->add_flag("--in-step", o->in_step,
                "StreamScore streams all send their frame on the same tick (a burst of --streams frames every "
                "period) instead of each at its own phase of it");
  AddMotionFileOptions(cmd, &o->motion);
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->callback([o, exit_code] { *exit_code = RunBenchLoad(*o); });
}

}  // namespace natmo::cli
