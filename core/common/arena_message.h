// A protobuf message in its own arena, reset before each reuse: the daemon parses
// streaming requests into one and builds answers in one; `natmo bench-load` builds its
// requests and parses the answers the same way. On the heap, a frame is a message per
// joint quaternion and an answer three objects (answer, frame score, worst member's name):
// ~30 mallocs a frame and their frees, ~8% of the daemon's CPU under 1,000 streams and a
// sixth of the load generator's. Reused, the arena's first block serves every message
// that fits it: no allocation.
#pragma once

#include <google/protobuf/arena.h>

#include <cstddef>
#include <memory>

namespace natmo {

// `kBlockBytes`: sized per message kind (one block per call or queued answer: small).
template <class Message, size_t kBlockBytes>
class ArenaMessage {
 public:
  ArenaMessage() : block_(new char[kBlockBytes]), arena_(Options(block_.get())) {
    message_ = google::protobuf::Arena::CreateMessage<Message>(&arena_);
  }
  // The message for the next use: the previous one's contents are gone.
  Message* Fresh() {
    arena_.Reset();
    message_ = google::protobuf::Arena::CreateMessage<Message>(&arena_);
    return message_;
  }
  Message* get() { return message_; }
  const Message* operator->() const { return message_; }

 private:
  static google::protobuf::ArenaOptions Options(char* block) {
    google::protobuf::ArenaOptions o;
    o.initial_block = block;
    o.initial_block_size = kBlockBytes;
    o.max_block_size = 1 << 20;  // a larger message grows it in few steps
    return o;
  }
  std::unique_ptr<char[]> block_;  // before arena_: the arena uses it until destroyed
  google::protobuf::Arena arena_;
  Message* message_;
};

}  // namespace natmo
