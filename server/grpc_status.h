// The one place natmo's Status becomes a grpc::Status (STYLE.md §8).
#pragma once

#include <grpcpp/support/status.h>

#include "core/common/status.h"

namespace natmo::server {

grpc::Status ToGrpcStatus(const Status& status);

}  // namespace natmo::server
