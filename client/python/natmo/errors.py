"""natmo's errors: one class per gRPC status the server uses, each with the server's message.

    try:
        client.score("clip.bvh")
    except natmo.WrongSkeleton as e:   # FAILED_PRECONDITION: the rig cannot be mapped
        print(e)                       # the server's own words, naming file and joint
"""
from __future__ import annotations

from typing import Optional

import grpc


class NatmoError(Exception):
    """Base of every natmo error. `code` is the grpc.StatusCode, `details` the server's message."""

    code: Optional[grpc.StatusCode] = None

    def __init__(self, details: str, code: Optional[grpc.StatusCode] = None):
        super().__init__(details)
        self.details = details
        if code is not None:
            self.code = code


class InvalidMotion(NatmoError):
    """INVALID_ARGUMENT: a malformed or truncated file, NaN, a bad field."""
    code = grpc.StatusCode.INVALID_ARGUMENT


class WrongSkeleton(NatmoError):
    """FAILED_PRECONDITION: the skeleton cannot be mapped onto the model's body."""
    code = grpc.StatusCode.FAILED_PRECONDITION


class ModelNotFound(NatmoError):
    """NOT_FOUND: no such model (or version) on the server."""
    code = grpc.StatusCode.NOT_FOUND


class ResourceExhausted(NatmoError):
    """RESOURCE_EXHAUSTED: frames, bytes or streams over the server's limits."""
    code = grpc.StatusCode.RESOURCE_EXHAUSTED


class Unavailable(NatmoError):
    """UNAVAILABLE: no server at the address, or it is shutting down."""
    code = grpc.StatusCode.UNAVAILABLE


class DeadlineExceeded(NatmoError):
    """DEADLINE_EXCEEDED: the call took longer than its timeout."""
    code = grpc.StatusCode.DEADLINE_EXCEEDED


class Cancelled(NatmoError):
    """CANCELLED: the call was cancelled."""
    code = grpc.StatusCode.CANCELLED


_BY_CODE = {c.code: c for c in (InvalidMotion, WrongSkeleton, ModelNotFound, ResourceExhausted, Unavailable,
                                DeadlineExceeded, Cancelled)}


def from_code(code: grpc.StatusCode, details: str) -> NatmoError:
    """The natmo error for a status code (NatmoError itself for the others)."""
    cls = _BY_CODE.get(code)
    return cls(details) if cls else NatmoError(details, code)


def from_rpc_error(error: grpc.RpcError) -> NatmoError:
    code = error.code() if hasattr(error, "code") else None
    details = error.details() if hasattr(error, "details") else str(error)
    return from_code(code, details or (code.name if code else str(error)))


def from_stream_error(code: int, message: str) -> NatmoError:
    """A StreamScoreMany StreamError (numeric code) as a natmo error."""
    by_value = {c.value[0]: c for c in grpc.StatusCode}
    return from_code(by_value.get(code, grpc.StatusCode.UNKNOWN), message)
