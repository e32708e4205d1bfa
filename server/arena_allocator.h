// Unary requests and responses parsed into a protobuf arena (gRPC's callback-API message
// allocator): a clip sent as frames is ~20 messages a frame, 1.8 million mallocs for a
// 62 MiB request, which with the daemon's one malloc arena (server_main.cc) serialised
// every stream's allocations behind them. In an arena they are a few dozen blocks.
#pragma once

#include <google/protobuf/arena.h>
#include <grpcpp/support/message_allocator.h>

namespace natmo::server {

// Blocks for one unary call's messages: a small request fits the first, a 62 MiB one takes
// a few dozen.
inline google::protobuf::ArenaOptions UnaryArenaOptions() {
  google::protobuf::ArenaOptions o;
  o.start_block_size = 4 << 10;
  o.max_block_size = 8 << 20;
  return o;
}

template <class Request, class Response>
class ArenaMessageAllocator final : public grpc::MessageAllocator<Request, Response> {
 public:
  grpc::MessageHolder<Request, Response>* AllocateMessages() override { return new Holder; }

 private:
  class Holder final : public grpc::MessageHolder<Request, Response> {
   public:
    Holder() : arena_(Options()) {
      this->set_request(google::protobuf::Arena::CreateMessage<Request>(&arena_));
      this->set_response(google::protobuf::Arena::CreateMessage<Response>(&arena_));
    }
    void Release() override { delete this; }

   private:
    static google::protobuf::ArenaOptions Options() { return UnaryArenaOptions(); }
    google::protobuf::Arena arena_;
  };
};

}  // namespace natmo::server
