#!/usr/bin/python3
"""scripts/testset2, the second test-set generator, on three real Bandai-Namco clips: every
category is written, each clip is a BVH natmo reads and scores (offline, the embedded
default model), and each recipe did what its parameters say (lengths, which frames moved).
  testset2_test.py SOURCE_DIR BUILD_DIR      (exit 77: shared data absent)"""
import csv
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

SRC, BUILD = sys.argv[1], sys.argv[2]
DATA = os.path.join(SRC, "..", "shared", "data", "bandai-namco", "dataset-1", "data")
if not os.path.isdir(DATA):
    print(f"SKIPPED: shared data {DATA} is absent")
    sys.exit(77)

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from script_checks import Checks, load_script  # noqa: E402

ts2 = load_script(os.path.join(SRC, "scripts", "testset2"), "testset2")
check = Checks()


sources = [os.path.join(DATA, f) for f in ("dataset-1_walk_normal_001.bvh", "dataset-1_run_normal_001.bvh",
                                           "dataset-1_bow_normal_001.bvh")]
with tempfile.TemporaryDirectory() as out:
    subprocess.run([os.path.join(SRC, "scripts", "testset2"), "--data"] + sources +
                   ["--out", out, "--seed", "3", "--max-clips", "0"], check=True)
    with open(os.path.join(out, "manifest.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    cats = {r["category"] for r in rows}
    check(cats >= set(ts2.CATEGORIES) - {"good_transition"}, f"categories written: {sorted(cats)}")
    check(all(r["label"] == ("natural" if r["category"] in ts2.NATURAL else "unnatural") for r in rows), "labels")
    # Same draws for the same seed.
    with tempfile.TemporaryDirectory() as again:
        subprocess.run([os.path.join(SRC, "scripts", "testset2"), "--data"] + sources +
                       ["--out", again, "--seed", "3", "--max-clips", "0"], check=True, stderr=subprocess.DEVNULL)
        for r in rows:
            with open(os.path.join(out, r["path"]), "rb") as a, open(os.path.join(again, r["path"]), "rb") as b:
                check(a.read() == b.read(), f"{r['path']} differs between two runs of one seed")
    # natmo reads and scores every clip.
    paths = [os.path.join(out, r["path"]) for r in rows]
    model = os.path.join(SRC, "server", "default_model", "cmu-hmm-ensemble.natmo")
    res = subprocess.run([os.path.join(BUILD, "client", "natmo"), "score", "--model-file", model, "--json"] + paths,
                         capture_output=True, text=True)
    check(res.returncode in (0, 1), f"natmo score exit {res.returncode}: {res.stderr[-500:]}")
    scored = {e["file"]: e for e in json.loads(res.stdout)} if res.stdout else {}
    check(len(scored) == len(paths), f"{len(scored)} of {len(paths)} clips scored")
    # Each recipe against its source, through the generator's own reader.
    for r in rows:
        src = next(s for s in sources if os.path.splitext(os.path.basename(s))[0] == r["source"])
        a, b = ts2.Bvh(src), ts2.Bvh(os.path.join(out, r["path"]))
        p = dict(kv.split("=", 1) for kv in r["parameters"].split() if "=" in kv)
        qa, qb = ts2.to_quats(a, a.data), ts2.to_quats(b, b.data)
        if r["category"] in ("glitch", "edited", "keyframed", "natural", "natural_noise", "noise"):
            check(len(b.data) == len(a.data), f"{r['path']}: {len(b.data)} frames, source {len(a.data)}")
            angle = 2 * np.degrees(np.arccos(np.abs(np.sum(qa * qb, axis=2)).clip(0, 1)))  # frames x joints
        if r["category"] == "glitch":
            s, n = int(p["start"]), int(p["frames"])
            moved = np.where(angle.max(axis=1) > 1.0)[0]
            check(len(moved) and moved.min() == s and moved.max() == s + n - 1,
                  f"{r['path']}: moved frames {moved.tolist()}, parameters say {s}..{s + n - 1}")
            check(abs(angle.max() - float(p["amp_deg"])) < 0.5, f"{r['path']}: largest change {angle.max():.1f} deg")
        if r["category"] == "natural":
            check(angle.max() < 3.0, f"{r['path']}: a natural clip moved a joint {angle.max():.2f} deg")
        if r["category"] == "noise":
            check(np.sqrt(np.mean(angle ** 2)) > 1.0, f"{r['path']}: noise RMS {np.sqrt(np.mean(angle ** 2)):.2f} deg")
        if r["category"] == "slow":
            f = float(p["factor"])
            check(abs(len(b.data) - (len(a.data) - 1) * f) <= 2, f"{r['path']}: {len(b.data)} frames at {f}x of {len(a.data)}")
        if r["category"] == "keyframed":
            k = int(p["every"])
            check(np.allclose(b.data[::k], a.data[::k], atol=1e-3) or p["interpolation"] != "linear-euler",
                  f"{r['path']}: keys differ from the source")
            check(angle[::k].max() < 1e-3, f"{r['path']}: key frames moved {angle[::k].max():.4f} deg")
        if r["category"] == "bad_transition":
            check(len(b.data) > int(p["from"]), f"{r['path']}: shorter than its splice point")
    # The perturbed clips score below their natural twins on average.
    by = {}
    for r in rows:
        e = scored.get(os.path.join(out, r["path"]))
        if e:
            by.setdefault(r["label"], []).append(e["score"])
    if "natural" in by and "unnatural" in by:
        check(np.median(by["unnatural"]) < np.median(by["natural"]),
              f"median unnatural {np.median(by['unnatural']):.2f} not below natural {np.median(by['natural']):.2f}")
check.exit(f"testset2: {len(rows)} clips checked")
