"""What the server answers, as plain objects with numpy arrays."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

from natmo.v1 import naturalness_pb2 as pb


@dataclass
class MemberResult:
    """One ensemble member (a joint, the root, a limb, the full body) of a scored clip."""
    name: str
    kind: str            # joint | root | limb | full_body | all
    score: float         # normalized: standard deviations of natural motion
    log_likelihood_per_frame: float
    flagged: bool        # below the model's threshold
    active: bool         # False: the rig lacks this group's joints


@dataclass
class Flag:
    """A flagged member and the frames (30 Hz, end exclusive) where it is worst."""
    name: str
    kind: str
    score: float
    span: Tuple[int, int]
    worst_frame: int


@dataclass
class FrameResult:
    """One streamed frame's scores."""
    frame: int
    score: float
    worst_member: str
    running_score: float
    member_scores: Optional[np.ndarray] = None


@dataclass
class ScoreResult:
    """A scored clip: the verdict, every member, and the per-frame scores (30 Hz).

    frame_scores[t] is the windowed score of frame t (the minimum over members of the
    trailing-window score); member_frames is the member x frame matrix of those windowed
    scores (when asked for, member_frames=True), rows in `members` order.
    """
    model_name: str
    model_version: int
    score: float
    threshold: float
    natural: bool
    worst_member: str
    members: List[MemberResult]
    # The windowed frame score below which a frame's window alone makes the clip unnatural.
    frame_threshold: float
    flagged: List[str]
    frames_scored: int
    frame_scores: np.ndarray
    running_scores: np.ndarray
    frame_worst_members: List[str]
    member_frames: Optional[np.ndarray]
    warnings: List[str]
    sequence_score: float
    window_score: float
    window_frames: int
    tempo_z: float
    coordination_z: float
    coordination_joint: str
    coordination_frame: int
    smoothness_z: float
    dip_z: float
    dip_member: str
    dip_frame: int
    burst_z: float
    splice_z: float
    burst_joint: str
    burst_frame: int
    pop: float
    pop_z: float
    pop_joint: str
    pop_frame: int
    dynamics_z: float
    dynamics_member: str
    dynamics_frame: int
    decided_by: str
    place: str
    place_frame: int
    raw: pb.ScoreSequenceResponse = field(repr=False)

    @property
    def verdict(self) -> str:
        return "natural" if self.natural else "unnatural"

    @property
    def worst_frame(self) -> int:
        """The frame with the lowest windowed score (-1 without per-frame scores)."""
        return int(np.argmin(self.frame_scores)) if self.frame_scores.size else -1

    def member(self, name: str) -> MemberResult:
        for m in self.members:
            if m.name == name:
                return m
        raise KeyError(f"no member '{name}' (members: {', '.join(m.name for m in self.members)})")

    def flags(self) -> List[Flag]:
        """Each flagged member, worst first, with the frame span where it is worst: the run of
        frames around its lowest windowed score that stay below the threshold (from
        member_frames when present, else from the frames it is the worst member of)."""
        out = []
        index = {m.name: i for i, m in enumerate(self.members)}
        for name in self.flagged:
            m = self.members[index[name]] if name in index else None
            span, worst = (0, 0), -1
            if self.member_frames is not None and name in index and self.member_frames.shape[1]:
                row = self.member_frames[index[name]]
                worst = int(np.argmin(row))
                span = _run_around(row < self.frame_threshold, worst)
            elif self.frame_scores.size:
                mine = np.array([w == name for w in self.frame_worst_members])
                if mine.any():
                    scores = np.where(mine, self.frame_scores, np.inf)
                    worst = int(np.argmin(scores))
                    span = _run_around(mine & (self.frame_scores < self.frame_threshold), worst)
            out.append(Flag(name, m.kind if m else "", m.score if m else float("nan"), span, worst))
        return out

    def flagged_joints(self) -> List[Flag]:
        return [f for f in self.flags() if f.kind in ("joint", "root")]

    def flagged_limbs(self) -> List[Flag]:
        return [f for f in self.flags() if f.kind == "limb"]

    def unnatural_spans(self) -> List[Tuple[int, int]]:
        """Runs of frames (30 Hz, end exclusive) whose window alone makes the clip unnatural
        (windowed score below frame_threshold), past the start-up windows."""
        below = self.frame_scores < self.frame_threshold
        below[:self.window_frames + 1] = False
        spans, start = [], None
        for t, b in enumerate(below):
            if b and start is None:
                start = t
            elif not b and start is not None:
                spans.append((start, t))
                start = None
        if start is not None:
            spans.append((start, len(below)))
        return spans


def _run_around(mask: np.ndarray, at: int) -> Tuple[int, int]:
    """The run of True in mask containing `at` (just `at` when mask[at] is False)."""
    if at < 0:
        return (0, 0)
    if not mask[at]:
        return (at, at + 1)
    lo, hi = at, at + 1
    while lo > 0 and mask[lo - 1]:
        lo -= 1
    while hi < len(mask) and mask[hi]:
        hi += 1
    return (lo, hi)


def score_result(r: pb.ScoreSequenceResponse) -> ScoreResult:
    members = [MemberResult(m.name, m.kind, m.score, m.log_likelihood_per_frame, m.flagged, m.active) for m in r.members]
    member_frames = None
    if r.frames and len(r.frames[0].member_scores):
        member_frames = np.array([list(f.member_scores) for f in r.frames], dtype=np.float64).T
    return ScoreResult(
        model_name=r.model_name, model_version=r.model_version, score=r.score, threshold=r.threshold,
        natural=r.natural, worst_member=r.worst_member, members=members, frame_threshold=r.frame_threshold,
        flagged=list(r.flagged),
        frames_scored=r.frames_scored, frame_scores=np.array([f.score for f in r.frames], dtype=np.float64),
        running_scores=np.array([f.running_score for f in r.frames], dtype=np.float64),
        frame_worst_members=[f.worst_member for f in r.frames], member_frames=member_frames,
        warnings=list(r.warnings), sequence_score=r.sequence_score, window_score=r.window_score,
        window_frames=r.window_frames, tempo_z=r.tempo_z, coordination_z=r.coordination_z,
        coordination_joint=r.coordination_joint, coordination_frame=r.coordination_frame,
        smoothness_z=r.smoothness_z, dip_z=r.dip_z, dip_member=r.dip_member, dip_frame=r.dip_frame,
        burst_z=r.burst_z, splice_z=r.splice_z, burst_joint=r.burst_joint, burst_frame=r.burst_frame,
        pop=r.pop, pop_z=r.pop_z, pop_joint=r.pop_joint, pop_frame=r.pop_frame,
        dynamics_z=r.dynamics_z, dynamics_member=r.dynamics_member, dynamics_frame=r.dynamics_frame,
        decided_by=r.decided_by, place=r.place, place_frame=r.place_frame, raw=r)


def frame_result(f: pb.FrameScore) -> FrameResult:
    return FrameResult(f.frame, f.score, f.worst_member, f.running_score,
                       np.array(f.member_scores, dtype=np.float64) if len(f.member_scores) else None)


@dataclass
class TransitionResult:
    index: int
    score: float
    natural: bool
    worst_member: str
    window_score: float
    sequence_score: float
    error: str  # non-empty: this candidate could not be built (the others still were)


@dataclass
class ModelInfo:
    """A served model and where it came from (ModelInfo in proto/natmo/v1)."""
    name: str
    version: int
    method: str
    ensemble: bool
    profile: str
    threshold: float
    threshold_source: str
    is_default: bool
    feature_layout: int
    source: str
    members: List[str]
    provenance: Dict[str, object]
    raw: pb.ModelInfo = field(repr=False)


_PROVENANCE = ("data_digest", "training_frames", "training_files", "seed", "training_seconds", "code_version",
               "command_line", "training_performers", "calibration_files", "calibration_performers",
               "calibration_by_performer", "training_minutes", "calibration_minutes", "data_description")


def model_info(m: pb.ModelInfo) -> ModelInfo:
    provenance = {k: getattr(m, k) for k in _PROVENANCE}
    provenance["data_roots"] = list(m.data_roots)
    return ModelInfo(m.name, m.version, m.method, m.ensemble, m.profile, m.threshold, m.threshold_source,
                     m.is_default, m.feature_layout, m.source, [x.name for x in m.members], provenance, m)
