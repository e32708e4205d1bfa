"""natmo: how natural does this motion look? A client for natmo-server.

    import natmo
    client = natmo.Client("127.0.0.1:50051")
    print(client.score("walk.bvh").verdict)

Motion goes in as a file path (.bvh, .amc, .fbx, .gltf, .glb, .dae, .npz), file bytes, or a
natmo.Motion of arrays on the canonical body; results come back as plain objects with numpy
arrays; errors are natmo.NatmoError subclasses carrying the server's message.
"""
from natmo.client import Client, ManyStreams, Stream, TLS
from natmo.errors import (Cancelled, DeadlineExceeded, InvalidMotion, ModelNotFound, NatmoError, ResourceExhausted,
                          Unavailable, WrongSkeleton)
from natmo.motion import CANONICAL_JOINTS, FORMATS, Motion, file_clip, path_clip
from natmo.results import Flag, FrameResult, MemberResult, ModelInfo, ScoreResult, TransitionResult

__version__ = "0.6.0"
__all__ = ["Client", "Stream", "ManyStreams", "TLS", "Motion", "CANONICAL_JOINTS", "FORMATS", "file_clip", "path_clip",
           "ScoreResult", "MemberResult", "FrameResult", "Flag", "ModelInfo", "TransitionResult", "NatmoError",
           "InvalidMotion", "WrongSkeleton", "ModelNotFound", "ResourceExhausted", "Unavailable", "DeadlineExceeded",
           "Cancelled"]
