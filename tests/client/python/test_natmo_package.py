"""The natmo Python package against a real natmo-server on loopback (issue 28).

Run by ctest (tests/client/python_package_test.sh installs the package into a fresh
virtual environment first); by hand:
  NATMO_BUILD_DIR=build python3 -m pytest tests/client/python
Tests on shared clips say SKIPPED when ../shared/data is absent; the rest use fixtures
written here."""
import json
import math
import os
import socket
import subprocess
import tempfile
import time

import numpy as np
import pytest

import natmo

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.normpath(os.path.join(HERE, "..", "..", ".."))
BUILD = os.path.abspath(os.environ.get("NATMO_BUILD_DIR", os.path.join(SOURCE, "build")))
SHARED = os.path.normpath(os.path.join(SOURCE, "..", "shared", "data"))
CMU_CLIP = os.path.join(SHARED, "cmu", "02", "02_01.amc")
BANDAI_DIR = os.path.join(SHARED, "bandai-namco", "dataset-1", "data")


def start_server(tmp, *flags):
    port_file = os.path.join(tmp, f"port{len(os.listdir(tmp))}")
    log = open(os.path.join(tmp, "server.log"), "ab")
    proc = subprocess.Popen([os.path.join(BUILD, "server", "natmo-server"), "--listen", "127.0.0.1:0", "--port-file",
                             port_file, "--metrics-listen", "", *flags], stdout=log, stderr=log)
    deadline = time.monotonic() + 60  # the sanitizer tree beside a parallel ctest starts slowly
    while time.monotonic() < deadline:
        if os.path.exists(port_file) and os.path.getsize(port_file):
            return proc, f"127.0.0.1:{open(port_file).read().strip()}"
        if proc.poll() is not None:
            break
        time.sleep(0.025)
    proc.kill()
    raise RuntimeError("natmo-server did not start: " + open(os.path.join(tmp, "server.log")).read()[-2000:])


@pytest.fixture(scope="module")
def server():
    with tempfile.TemporaryDirectory() as tmp:
        proc, address = start_server(tmp)
        yield address
        proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture(scope="module")
def client(server):
    with natmo.Client(server, timeout=60) as c:
        c.wait_ready()
        yield c


def require(path):
    if not os.path.exists(path):
        pytest.skip(f"SKIPPED: {path} is absent (the shared data, ../shared/data)")


def cli_score(server, path):
    r = subprocess.run([os.path.join(BUILD, "client", "natmo"), "score", "--server", server, "--json", path],
                       capture_output=True, text=True)
    assert r.returncode in (0, 1), r.stderr
    return json.loads(r.stdout)[0]


def walking_motion(frames=120, rate=30.0, seed=1):
    """A smooth synthetic motion on the canonical body: every joint swinging a little."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / rate
    axes = rng.normal(size=(18, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, size=18)
    angle = 0.25 * np.sin(2 * np.pi * 1.0 * t[:, None] + phase[None, :])  # (N, 18)
    joints = np.concatenate([np.cos(angle / 2)[..., None], np.sin(angle / 2)[..., None] * axes[None]], axis=2)
    root_pos = np.stack([1.2 * t, np.full_like(t, 0.95), np.zeros_like(t)], axis=1)
    root_rot = np.tile([1.0, 0, 0, 0], (frames, 1))
    return natmo.Motion(root_pos, root_rot, joints, rate)


BAD_SKELETON_BVH = b"""HIERARCHY
ROOT pelvis
{
  OFFSET 0 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0
1 1 1
"""


def test_shared_cmu_and_bandai_clips_score_as_the_cli_says(server, client):
    require(CMU_CLIP)
    require(BANDAI_DIR)
    bandai = os.path.join(BANDAI_DIR, sorted(f for f in os.listdir(BANDAI_DIR) if f.endswith(".bvh"))[0])
    for path in (CMU_CLIP, bandai):
        mine, cli = client.score(path), cli_score(server, path)
        assert math.isclose(mine.score, cli["score"], abs_tol=1e-9), path
        assert math.isclose(mine.threshold, cli["threshold"], abs_tol=1e-9)
        assert mine.natural == cli["natural"]
        assert mine.worst_member == cli["worst_member"]
        assert mine.frames_scored == mine.frame_scores.size > 0
        assert mine.member_frames.shape == (len(mine.members), mine.frames_scored)
        # The same clip as bytes scores the same.
        with open(path, "rb") as f:
            data = f.read()
        asf = None
        if path.endswith(".amc"):
            asf = os.path.join(os.path.dirname(path), [x for x in os.listdir(os.path.dirname(path)) if x.endswith(".asf")][0])
        again = client.score(data, name=os.path.basename(path), asf=asf, frames=False)
        assert again.score == mine.score


def test_motion_arrays_stream_and_sequence_agree(client):
    motion = walking_motion(frames=90)
    whole = client.score(motion)
    assert whole.frames_scored == 90
    with client.stream(frame_rate=motion.frame_rate) as s:
        s.send_motion(motion)
    assert len(s.frames) == 90
    assert [f.frame for f in s.frames] == list(range(90))
    assert math.isclose(s.summary.score, whole.score, rel_tol=1e-9, abs_tol=1e-9)
    np.testing.assert_allclose([f.score for f in s.frames], whole.frame_scores, rtol=1e-9, atol=1e-9)


def test_a_stream_of_1000_frames_returns_1000_frame_scores_as_they_come(client):
    motion = walking_motion(frames=1000)
    early = []
    with client.stream(frame_rate=30.0, member_frames=True) as s:
        for i in range(motion.num_frames):
            s.send((motion.root_positions[i], motion.root_rotations[i], motion.joint_rotations[i]))
            if i == 500:
                deadline = time.time() + 10
                while not early and time.time() < deadline:  # answers come while the stream is open
                    early += s.poll()
                    time.sleep(0.01)
        summary = s.close()
    assert early, "no frame score arrived before the stream ended"
    assert len(s.frames) == 1000
    assert s.frames[-1].member_scores.shape == (len(summary.members),)
    assert summary.frames_scored == 1000


def test_many_streams_over_one_call(client):
    motions = {7: walking_motion(60, seed=2), 9: walking_motion(45, seed=3)}
    with client.stream_many() as many:
        for sid in motions:
            many.open(sid, frame_rate=30.0)
        for i in range(60):
            for sid, m in motions.items():
                if i < m.num_frames:
                    many.send(sid, m.frame(i))
            many.flush()
        for sid in motions:
            many.end(sid)
        many.open(11, frame_rate=30.0, model="no-such-model")
    for sid, m in motions.items():
        assert len(many.frames[sid]) == m.num_frames
        assert math.isclose(many.summaries[sid].score, client.score(m).score, rel_tol=1e-9, abs_tol=1e-9)
    assert isinstance(many.summaries[11], natmo.ModelNotFound)


def test_transitions_and_models(client):
    a, b = walking_motion(120, seed=4), walking_motion(120, seed=5)
    results = client.transitions([a, b], [(0, 60, 1, 30), {"from_clip": 0, "from_frame": 40, "to_clip": 1,
                                                          "to_frame": 80, "blend_frames": 5}, (0, 500, 1, 10)])
    assert len(results) == 3
    assert all(math.isfinite(r.score) for r in results[:2]) and not results[0].error
    assert results[2].error  # frame 500 of a 120-frame clip
    models = client.models()
    default = [m for m in models if m.is_default]
    assert len(default) == 1 and default[0].provenance["training_frames"] > 0
    assert client.model().name == default[0].name
    assert client.health() == "SERVING"


def test_flags_name_the_frames_of_a_glitch(client):
    require(CMU_CLIP)
    clean = client.score(CMU_CLIP)
    assert clean.natural, clean.flagged
    # A 3-frame pop of the right elbow, as structured frames: the flag's span must cover it.
    motion = walking_motion(150, seed=6)
    joints = motion.joint_rotations.copy()
    k = natmo.CANONICAL_JOINTS.index("rradius")
    joints[70:73, k] = [math.cos(1.2), math.sin(1.2), 0, 0]
    glitched = client.score(natmo.Motion(motion.root_positions, motion.root_rotations, joints, 30.0))
    assert not glitched.natural
    spans = glitched.unnatural_spans()
    assert any(lo <= 72 and hi >= 70 for lo, hi in spans), spans
    flags = glitched.flags()
    assert flags and all(f.span[0] < f.span[1] for f in flags)
    assert any(f.span[0] <= 72 and f.span[1] >= 70 for f in flags), flags


def test_every_error_class_comes_from_a_real_bad_request(server, client):
    with pytest.raises(natmo.InvalidMotion, match="truncated|expected|HIERARCHY|bvh"):
        client.score(b"HIERARCHY\nROOT hips\n{\n OFFSET 0 0", name="cut.bvh")
    with pytest.raises(natmo.WrongSkeleton, match="skeleton"):
        client.score(BAD_SKELETON_BVH, name="one-joint.bvh")
    with pytest.raises(natmo.ModelNotFound, match="no-such-model"):
        client.score(walking_motion(10), model="no-such-model")
    with pytest.raises(natmo.DeadlineExceeded):
        natmo.Client(server, timeout=1e-4).score(walking_motion(3000))
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    with pytest.raises(natmo.Unavailable):
        natmo.Client(f"127.0.0.1:{free}", timeout=2).models()
    stream = client.stream()
    stream.send_motion(walking_motion(5))
    stream.cancel()
    with pytest.raises(natmo.Cancelled):
        stream.close()
    with pytest.raises(ValueError, match="root_rotations"):
        natmo.Motion(np.zeros((3, 3)), np.zeros((2, 4)), np.zeros((3, 18, 4)), 30)
    with tempfile.TemporaryDirectory() as tmp:
        proc, small = start_server(tmp, "--max-frames", "50")
        try:
            with pytest.raises(natmo.ResourceExhausted, match="50"):
                natmo.Client(small, timeout=30).score(walking_motion(200))
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def test_command_line(server, tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_bytes(BAD_SKELETON_BVH)
    run = lambda *a: subprocess.run([os.environ.get("NATMO_PYTHON", "python3"), "-m", "natmo", *a],
                                    capture_output=True, text=True)
    r = run("score", "--server", server, "--json", str(bad))
    assert r.returncode == 2, r.stderr
    assert json.loads(r.stdout)[0]["error_type"] == "WrongSkeleton"
    r = run("models", "--server", server)
    assert r.returncode == 0 and "default" in r.stdout, r.stderr
    # The README's example script, on the same bad file.
    r = subprocess.run([os.environ.get("NATMO_PYTHON", "python3"), os.path.join(SOURCE, "client", "examples", "score_clips.py"),
                        "--server", server, str(bad)], capture_output=True, text=True)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "default" in r.stdout and "WrongSkeleton (FAILED_PRECONDITION)" in r.stdout, r.stdout
    r = run("--help")
    assert r.returncode == 0 and "score" in r.stdout
    if os.path.exists(CMU_CLIP):
        r = run("score", "--server", server, "--json", CMU_CLIP)
        assert r.returncode == 0, r.stdout + r.stderr
        assert math.isclose(json.loads(r.stdout)[0]["score"], cli_score(server, CMU_CLIP)["score"], abs_tol=1e-9)
