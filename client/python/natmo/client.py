"""natmo.Client: scores motion with a running natmo-server over gRPC."""
from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from typing import Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import grpc
import numpy as np

from natmo import errors
from natmo.motion import ClipLike, Motion, to_clip
from natmo.results import (FrameResult, ModelInfo, ScoreResult, TransitionResult, frame_result, model_info,
                           score_result)
from natmo.v1 import naturalness_pb2 as pb
from natmo.v1 import naturalness_pb2_grpc as pb_grpc

_END = object()  # closes a request queue


@dataclass
class TLS:
    """TLS settings: a CA to verify the server (None: the system's roots), and for mutual
    TLS a client certificate and key (PEM paths); server_name overrides the name checked."""
    ca: Optional[str] = None
    cert: Optional[str] = None
    key: Optional[str] = None
    server_name: Optional[str] = None


def _read(path: Optional[str]) -> Optional[bytes]:
    if path is None:
        return None
    with open(path, "rb") as f:
        return f.read()


def _model_spec(model: Union[str, Tuple[str, int], None]) -> pb.ModelSpec:
    if model is None:
        return pb.ModelSpec()
    if isinstance(model, tuple):
        return pb.ModelSpec(name=model[0], version=int(model[1]))
    return pb.ModelSpec(name=model)


def _frame(frame) -> pb.Frame:
    """A wire Frame from a pb.Frame or (root_position[3], root_rotation[4] wxyz, joints[18][4])."""
    if isinstance(frame, pb.Frame):
        return frame
    position, rotation, joints = frame
    return Motion(np.asarray(position, dtype=np.float64)[None], np.asarray(rotation, dtype=np.float64)[None],
                  np.asarray(joints, dtype=np.float64)[None], 30.0).frame(0)


class _Call:
    """One streaming call: requests from a queue, answers read on a thread into a queue."""

    def __init__(self, method, timeout, metadata):
        self._requests: "queue.Queue" = queue.Queue()
        self.answers: "queue.Queue" = queue.Queue()
        self.error: Optional[errors.NatmoError] = None
        self._call = method(iter(self._requests.get, _END), timeout=timeout, metadata=metadata)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        try:
            for answer in self._call:
                self.answers.put(answer)
        except grpc.RpcError as e:
            self.error = errors.from_rpc_error(e)
        finally:
            self.answers.put(_END)

    def send(self, request):
        self._requests.put(request)

    def half_close(self):
        self._requests.put(_END)

    def cancel(self):
        self._call.cancel()
        self.half_close()

    def join(self):
        self._reader.join()


class Stream:
    """Frames in, frame scores out as soon as the server has them (StreamScore).

        with client.stream(frame_rate=120) as s:
            for frame in frames:
                s.send(frame)
                for score in s.poll():      # frame t arrives once frame t+1 was sent
                    ...
        summary = s.summary                 # a ScoreResult, after the with-block

    send() takes a pb.Frame or (root_position, root_rotation, joint_rotations) on the
    canonical body (see natmo.Motion); send_motion() sends every frame of a Motion.
    """

    def __init__(self, stub, start: pb.StreamStart, timeout: Optional[float], metadata):
        self._call = _Call(stub.StreamScore, timeout, metadata)
        self._call.send(pb.StreamScoreRequest(start=start))
        self.frames: List[FrameResult] = []
        self.summary: Optional[ScoreResult] = None
        self._done = False

    def send(self, frame) -> None:
        self._raise_if_failed()
        self._call.send(pb.StreamScoreRequest(frame=_frame(frame)))

    def send_motion(self, motion: Motion) -> None:
        for i in range(motion.num_frames):
            self.send(motion.frame(i))

    def _take(self, answer) -> Optional[FrameResult]:
        if answer is _END:
            self._done = True
            return None
        if answer.HasField("summary"):
            self.summary = score_result(answer.summary)
            return None
        f = frame_result(answer.frame)
        self.frames.append(f)
        return f

    def poll(self) -> List[FrameResult]:
        """The frame scores that arrived since the last poll, without waiting."""
        out = []
        while not self._done:
            try:
                f = self._take(self._call.answers.get_nowait())
            except queue.Empty:
                break
            if f is not None:
                out.append(f)
        self._raise_if_failed()
        return out

    def __iter__(self) -> Iterator[FrameResult]:
        """Frame scores as they come, until the stream ends (call close() from another
        thread, or iterate after the last send and close)."""
        while not self._done:
            f = self._take(self._call.answers.get())
            if f is not None:
                yield f
        self._raise_if_failed()

    def close(self) -> ScoreResult:
        """Half-closes: the last frame's score and the summary follow; returns the summary."""
        self._call.half_close()
        for _ in self:
            pass
        self._call.join()
        self._raise_if_failed()
        if self.summary is None:
            raise errors.NatmoError("the server ended the stream without a summary")
        return self.summary

    def cancel(self) -> None:
        self._call.cancel()

    def _raise_if_failed(self):
        if self._call.error is not None:
            raise self._call.error

    def __enter__(self) -> "Stream":
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.close()
        else:
            self.cancel()
        return False


class ManyStreams:
    """Many logical streams over one call (StreamScoreMany): a crowd, a motion-graph search.

        with client.stream_many() as many:
            for c in characters: many.open(c.id, frame_rate=30)
            ...each tick: many.send(c.id, frame) for every c; many.flush()
            for stream_id, answer in many.poll(): ...   # FrameResult, ScoreResult or NatmoError
            for c in characters: many.end(c.id)
        many.summaries[c.id]   # ScoreResult, or the NatmoError that ended that stream

    Items are batched until flush() (one message per tick, not per frame).
    """

    def __init__(self, stub, timeout: Optional[float], metadata):
        self._call = _Call(stub.StreamScoreMany, timeout, metadata)
        self._items: List[pb.StreamItem] = []
        self.frames: Dict[int, List[FrameResult]] = {}
        self.summaries: Dict[int, Union[ScoreResult, errors.NatmoError]] = {}
        self._pending: List[Tuple[int, object]] = []
        self._done = False

    def open(self, stream_id: int, frame_rate: float = 30.0, model: Union[str, Tuple[str, int], None] = None,
             profile: str = "", member_frames: bool = False) -> None:
        self.frames.setdefault(stream_id, [])
        self._items.append(pb.StreamItem(stream=stream_id, start=pb.StreamStart(
            model=_model_spec(model), profile=profile, frame_rate=frame_rate, member_frames=member_frames)))

    def send(self, stream_id: int, frame) -> None:
        self._items.append(pb.StreamItem(stream=stream_id, frame=_frame(frame)))

    def end(self, stream_id: int) -> None:
        self._items.append(pb.StreamItem(stream=stream_id, end=True))

    def flush(self) -> None:
        if self._call.error is not None:
            raise self._call.error
        if self._items:
            self._call.send(pb.StreamManyRequest(items=self._items))
            self._items = []

    def _take(self, response) -> None:
        if response is _END:
            self._done = True
            return
        for a in response.answers:
            which = a.WhichOneof("message")
            if which == "frame":
                f = frame_result(a.frame)
                self.frames.setdefault(a.stream, []).append(f)
                self._pending.append((a.stream, f))
            elif which == "summary":
                self.summaries[a.stream] = score_result(a.summary)
                self._pending.append((a.stream, self.summaries[a.stream]))
            elif which == "error":
                self.summaries[a.stream] = errors.from_stream_error(a.error.code, a.error.message)
                self._pending.append((a.stream, self.summaries[a.stream]))

    def poll(self) -> List[Tuple[int, object]]:
        """(stream id, FrameResult | ScoreResult | NatmoError) that arrived since the last poll."""
        while not self._done:
            try:
                self._take(self._call.answers.get_nowait())
            except queue.Empty:
                break
        out, self._pending = self._pending, []
        return out

    def close(self) -> Dict[int, Union[ScoreResult, errors.NatmoError]]:
        """Sends what is buffered, half-closes (ending every open stream) and waits for the
        summaries."""
        self.flush()
        self._call.half_close()
        while not self._done:
            self._take(self._call.answers.get())
        self._call.join()
        if self._call.error is not None:
            raise self._call.error
        return self.summaries

    def __enter__(self) -> "ManyStreams":
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.close()
        else:
            self._call.cancel()
        return False


class Client:
    """A connection to natmo-server.

        client = natmo.Client("127.0.0.1:50051")
        result = client.score("walk.bvh")
        print(result.verdict, result.score, [f.name for f in result.flags()])

    tls: False (plaintext), True (the system's CA roots), or natmo.TLS(ca=..., cert=...,
    key=..., server_name=...). timeout: seconds per call (streams: for the whole stream).
    """

    def __init__(self, address: str = "127.0.0.1:50051", tls: Union[bool, TLS] = False,
                 timeout: Optional[float] = 30.0, metadata: Sequence[Tuple[str, str]] = ()):
        self.address, self.timeout, self._metadata = address, timeout, list(metadata) or None
        options = [("grpc.max_receive_message_length", 256 << 20), ("grpc.max_send_message_length", 256 << 20)]
        if tls:
            t = tls if isinstance(tls, TLS) else TLS()
            credentials = grpc.ssl_channel_credentials(_read(t.ca), _read(t.key), _read(t.cert))
            if t.server_name:
                options.append(("grpc.ssl_target_name_override", t.server_name))
            self._channel = grpc.secure_channel(address, credentials, options=options)
        else:
            self._channel = grpc.insecure_channel(address, options=options)
        self._stub = pb_grpc.NaturalnessStub(self._channel)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _unary(self, method, request, timeout=None):
        try:
            return method(request, timeout=timeout or self.timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise errors.from_rpc_error(e) from None

    def score(self, motion: ClipLike, model: Union[str, Tuple[str, int], None] = None, *, frames: bool = True,
              member_frames: bool = True, name: Optional[str] = None, **file_options) -> ScoreResult:
        """Scores one clip: a file path, file bytes (with name= or format=), a natmo.Motion,
        or a Clip. model: a name, (name, version), or None for the server's default.
        file_options: asf= (for .amc), amc_frame_rate=, animation=, sample_rate=, format=."""
        request = pb.ScoreSequenceRequest(model=_model_spec(model), clip=to_clip(motion, name=name, **file_options),
                                          options=pb.ScoreOptions(omit_frames=not frames,
                                                                  member_frames=frames and member_frames))
        return score_result(self._unary(self._stub.ScoreSequence, request))

    def stream(self, frame_rate: float = 30.0, model: Union[str, Tuple[str, int], None] = None, profile: str = "",
               member_frames: bool = False) -> Stream:
        """A StreamScore call (a context manager): send frames, read frame scores as they come."""
        start = pb.StreamStart(model=_model_spec(model), profile=profile, frame_rate=frame_rate,
                               member_frames=member_frames)
        return Stream(self._stub, start, self.timeout, self._metadata)

    def stream_many(self) -> ManyStreams:
        """A StreamScoreMany call (a context manager) carrying many logical streams."""
        return ManyStreams(self._stub, self.timeout, self._metadata)

    def transitions(self, clips: Iterable[ClipLike], candidates: Iterable, model=None) -> List[TransitionResult]:
        """Scores candidate transitions between clips (motion-graph construction). Each
        candidate is a dict or tuple (from_clip, from_frame, to_clip, to_frame[,
        blend_frames[, context_frames]]), frames at 30 Hz."""
        request = pb.ScoreTransitionsRequest(model=_model_spec(model), clips=[to_clip(c) for c in clips])
        for c in candidates:
            if isinstance(c, dict):
                request.transitions.add(**c)
            else:
                keys = ("from_clip", "from_frame", "to_clip", "to_frame", "blend_frames", "context_frames")
                request.transitions.add(**dict(zip(keys, c)))
        r = self._unary(self._stub.ScoreTransitions, request)
        return [TransitionResult(t.index, t.score, t.natural, t.worst_member, t.window_score, t.sequence_score, t.error)
                for t in r.results]

    def models(self) -> List[ModelInfo]:
        return [model_info(m) for m in self._unary(self._stub.ListModels, pb.ListModelsRequest()).models]

    def model(self, model: Union[str, Tuple[str, int], None] = None) -> ModelInfo:
        return model_info(self._unary(self._stub.GetModel, pb.GetModelRequest(model=_model_spec(model))))

    def health(self, service: str = "", timeout: Optional[float] = None) -> str:
        """The standard gRPC health check: "SERVING", "NOT_SERVING", "UNKNOWN" or
        "SERVICE_UNKNOWN". Sent as raw protobuf bytes (its two one-field messages), so the
        package does not register grpc.health.v1 a second time beside grpcio-health-checking."""
        check = self._channel.unary_unary("/grpc.health.v1.Health/Check")
        request = (b"\x0a" + _varint(len(service.encode())) + service.encode()) if service else b""
        try:
            answer = check(request, timeout=timeout or self.timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise errors.from_rpc_error(e) from None
        status = _field1_varint(answer)
        return {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}.get(status, f"status {status}")

    def wait_ready(self, timeout: float = 10.0) -> None:
        """Blocks until the channel connects; natmo.Unavailable after `timeout` seconds."""
        try:
            grpc.channel_ready_future(self._channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise errors.Unavailable(f"no natmo-server answered at {self.address} within {timeout:g} s") from None


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b, n = n & 0x7F, n >> 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field1_varint(data: bytes) -> int:
    """Field 1 (varint) of a protobuf message; 0 when absent (proto3 default)."""
    i = 0
    while i < len(data):
        key, i = _read_varint(data, i)
        if key == 0x08:
            return _read_varint(data, i)[0]
        wire = key & 7
        if wire == 0:
            i = _read_varint(data, i)[1]
        elif wire == 2:
            n, i = _read_varint(data, i)
            i += n
        else:
            break
    return 0


def _read_varint(data: bytes, i: int) -> Tuple[int, int]:
    shift = value = 0
    while i < len(data):
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            break
        shift += 7
    return value, i
