"""What the client sends: a motion file (path or bytes) or arrays on natmo's canonical body."""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from natmo.v1 import naturalness_pb2 as pb

# The 18 canonical joints, in the order Frame.joints carries them (proto/natmo/v1).
CANONICAL_JOINTS = (
    "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head",
    "lhumerus", "lradius", "lwrist", "rhumerus", "rradius", "rwrist",
    "lfemur", "ltibia", "lmetatarsal", "rfemur", "rtibia", "rmetatarsal",
)

# Formats the server reads, by extension (MotionFile.format).
FORMATS = {".bvh": "bvh", ".amc": "amc", ".fbx": "fbx", ".gltf": "gltf", ".glb": "glb", ".dae": "dae", ".npz": "npz"}


@dataclass
class Motion:
    """Motion as arrays: N frames at `frame_rate` Hz.

    root_positions: (N, 3) world metres; root_rotations: (N, 4) world unit quaternions
    (w, x, y, z); joint_rotations: (N, 18, 4) local rotations of CANONICAL_JOINTS. For the
    default models (the canonical body, feature layout 2) they are each segment's frame
    relative to its canonical parent's, identity in natmo's T-pose (docs/DESIGN.md);
    `profile` is then "canonical" (or empty). A layout-1 model takes its profile's joint
    frames instead.
    """
    root_positions: np.ndarray
    root_rotations: np.ndarray
    joint_rotations: np.ndarray
    frame_rate: float
    profile: str = "canonical"

    def __post_init__(self):
        self.root_positions = np.asarray(self.root_positions, dtype=np.float64)
        self.root_rotations = np.asarray(self.root_rotations, dtype=np.float64)
        self.joint_rotations = np.asarray(self.joint_rotations, dtype=np.float64)
        n = self.root_positions.shape[0] if self.root_positions.ndim == 2 else -1
        if self.root_positions.shape != (n, 3) or n < 1:
            raise ValueError(f"root_positions must be (N, 3), got {self.root_positions.shape}")
        if self.root_rotations.shape != (n, 4):
            raise ValueError(f"root_rotations must be ({n}, 4) (w, x, y, z), got {self.root_rotations.shape}")
        if self.joint_rotations.shape != (n, len(CANONICAL_JOINTS), 4):
            raise ValueError(f"joint_rotations must be ({n}, {len(CANONICAL_JOINTS)}, 4), got {self.joint_rotations.shape}")
        if not self.frame_rate > 0:
            raise ValueError(f"frame_rate must be positive, got {self.frame_rate}")

    @property
    def num_frames(self) -> int:
        return self.root_positions.shape[0]

    def frame(self, i: int) -> pb.Frame:
        """Frame i as the wire's Frame."""
        f = pb.Frame()
        p, q = self.root_positions[i], self.root_rotations[i]
        f.root_position.x, f.root_position.y, f.root_position.z = (float(v) for v in p)
        f.root_rotation.w, f.root_rotation.x, f.root_rotation.y, f.root_rotation.z = (float(v) for v in q)
        for j in self.joint_rotations[i]:
            f.joints.add(w=float(j[0]), x=float(j[1]), y=float(j[2]), z=float(j[3]))
        return f

    def to_proto(self) -> pb.StructuredMotion:
        return pb.StructuredMotion(profile=self.profile, frame_rate=float(self.frame_rate),
                                   frames=[self.frame(i) for i in range(self.num_frames)])


def _find_asf(path: str) -> str:
    d = os.path.dirname(path) or "."
    asfs = sorted(f for f in os.listdir(d) if f.lower().endswith(".asf"))
    if len(asfs) != 1:
        raise ValueError(f"{path}: give asf= (found {len(asfs)} .asf files beside it)")
    return os.path.join(d, asfs[0])


def file_clip(data: bytes, name: str, format: Optional[str] = None, asf: Union[str, bytes, None] = None,
              amc_frame_rate: float = 0.0, animation: str = "", sample_rate: float = 0.0) -> pb.Clip:
    """A Clip of a file's bytes. `name` names it in errors and, without `format`, gives the
    format by its extension. For .amc, `asf` is the skeleton (a path or its bytes)."""
    clip = pb.Clip()
    f = clip.file
    f.name = name
    f.data = data
    if format:
        f.format = format
    if isinstance(asf, str):
        with open(asf, "rb") as fh:
            asf = fh.read()
    if asf is not None:
        f.asf_data = asf
    if amc_frame_rate:
        f.amc_frame_rate = amc_frame_rate
    f.animation = animation
    f.sample_rate = sample_rate
    return clip


def path_clip(path: str, asf: Optional[str] = None, **options) -> pb.Clip:
    """A Clip of the file at `path`; an .amc's skeleton is `asf` or the one .asf beside it."""
    with open(path, "rb") as fh:
        data = fh.read()
    if path.lower().endswith(".amc") and asf is None:
        asf = _find_asf(path)
    return file_clip(data, os.path.basename(path), asf=asf, **options)


ClipLike = Union[str, os.PathLike, bytes, Motion, pb.Clip]


def to_clip(clip: ClipLike, name: Optional[str] = None, **options) -> pb.Clip:
    """Anything the client takes as motion, as a Clip: a path, bytes (give `name` or
    `format`), a Motion, or a Clip."""
    if isinstance(clip, pb.Clip):
        return clip
    if isinstance(clip, Motion):
        return pb.Clip(frames=clip.to_proto())
    if isinstance(clip, (bytes, bytearray, memoryview)):
        if not name and not options.get("format"):
            raise ValueError("motion given as bytes needs name= (its extension gives the format) or format=")
        return file_clip(bytes(clip), name or "", **options)
    if isinstance(clip, (str, os.PathLike)):
        return path_clip(os.fspath(clip), **options)
    raise TypeError(f"cannot score a {type(clip).__name__}: give a path, bytes, natmo.Motion or Clip")
