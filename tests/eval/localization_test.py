#!/usr/bin/python3
"""scripts/localization on a manifest and a natmo-eval scores.json the test writes: where
each generator says its corruption is (natmo-testset's ';' parameters with a splice 1.5 s
into the clip, testset2's Bandai-Namco joint names), what natmo names (the deciding
statistic's member and frame), and the counts: a hit, a wrong joint, a wrong time, a
full-body member (never a joint hit), a missed clip (no location), a toe (invisible).
  localization_test.py SOURCE_DIR"""
import csv
import json
import os
import subprocess
import sys
import tempfile

SRC = sys.argv[1]
SCRIPT = os.path.join(SRC, "scripts", "localization")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from script_checks import Checks, load_script  # noqa: E402

loc = load_script(SCRIPT, "localization")
check = Checks()


# Where the corruption is.
check(loc.truth("glitch", loc.params("pops=lradius@38x1+lowerback@28x3"), 1.0, True) ==
      ({"lradius", "lowerback"}, [(38, 38), (28, 30)]), "natmo-testset pops")
check(loc.truth("glitch", loc.params("joint=UpperArm_L frames=3 amp_deg=35 start=34"), 1.0, False) ==
      ({"lhumerus"}, [(34, 36)]), "testset2 glitch on a Bandai-Namco joint")
check(loc.truth("edited", loc.params("shape=bump joints=Chest amp_deg=30 start=6 frames=32"), 1.0, False) ==
      ({"upperback", "thorax"}, [(6, 37)]), "testset2 edit on a shared joint")
# natmo-testset's transition clip starts 1.5 s before the splice: frame 200 of A is 44 here.
check(loc.truth("bad_transition", loc.params("from=200;to=4;blend=3"), 1.0, True) == (None, [(41, 48)]),
      "natmo-testset splice frame")
check(loc.truth("bad_transition", loc.params("from=26 to=41 blend=1"), 1.0, False) == (None, [(25, 28)]),
      "testset2 splice frame")
# 120 Hz files: frames scaled to the 30 Hz features.
check(loc.truth("edited", loc.params("joints=rhumerus;start=40;frames=41"), 0.25, True) == ({"rhumerus"}, [(10, 20)]),
      "120 Hz frames")
check(loc.truth("keyframed", loc.params("every=7"), 1.0, True) == (None, None), "whole-clip corruption")
check(loc.truth("bad_cleaning", loc.params("kind=knee_no_extend;side=right;min_flexion_deg=30"), 1.0, True) ==
      ({"rtibia"}, None), "knee artifact: a joint, no time")
# What natmo names.
base = {"coordination_z": 0.0, "window_z": -1.0, "sequence_score": -0.5, "tempo_z": 0.0, "smoothness_z": 0.0,
        "coordination_joint": "lfemur", "coordination_frame": 3, "worst_frame": 10, "worst_frame_member": "rtibia",
        "flagged": ["rtibia"], "dip_z": 0.0, "dip_member": "", "dip_frame": -1}
check(loc.named(dict(base, dip_z=-9.0, dip_member="left_arm", dip_frame=40)) == ("left_arm", (38, 40), "dip"),
      "the dip decides")
check(loc.named(dict(base, coordination_z=-9.0)) == ("lfemur", (3, 17), "coordination"), "coordination decides")
check(loc.named(base) == ("rtibia", (8, 10), "window"), "the window decides")
# Scores of this natmo name the place themselves.
check(loc.named(dict(base, decided_by="splice", place="lradius", place_frame=50)) == ("lradius", (49, 51), "splice"),
      "the splice test decides, named by natmo")
check(loc.named(dict(base, decided_by="smoothness", place="left_arm", place_frame=-1)) == ("left_arm", None, "smoothness"),
      "a whole-clip test names no time")
check(loc.member_joints("full_body") == set() and loc.member_joints("slds:all") == set(), "full-body members name no joint")
check(loc.member_joints("right_leg") == {"rfemur", "rtibia", "rmetatarsal"}, "a limb names its joints")

# The whole script on files.
with tempfile.TemporaryDirectory() as d:
    os.makedirs(os.path.join(d, "clips"))
    rows = [("glitch__a.bvh", "unnatural", "glitch", "joint=LowerArm_L frames=2 amp_deg=40 start=50"),  # hit
            ("glitch__b.bvh", "unnatural", "glitch", "joint=LowerArm_L frames=2 amp_deg=40 start=50"),  # wrong joint
            ("glitch__c.bvh", "unnatural", "glitch", "joint=LowerArm_L frames=2 amp_deg=40 start=50"),  # wrong time
            ("glitch__d.bvh", "unnatural", "glitch", "joint=LowerArm_L frames=2 amp_deg=40 start=50"),  # missed
            ("glitch__e.bvh", "unnatural", "glitch", "joint=Toes_R frames=2 amp_deg=40 start=50"),  # invisible
            ("glitch__f.bvh", "unnatural", "glitch", "joint=LowerArm_L frames=2 amp_deg=40 start=50"),  # full body
            ("natural__a.bvh", "natural", "natural", "")]
    with open(os.path.join(d, "manifest.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["path", "label", "category", "source", "parameters"])
        for name, label, cat, p in rows:
            w.writerow([f"clips/{name}", label, cat, "a", p])
            with open(os.path.join(d, "clips", name), "w") as clip:
                clip.write("HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.0333333\n0\n")
    named = {"a": ("lradius", 51), "b": ("rradius", 51), "c": ("lradius", 90), "d": ("lradius", 51),
             "e": ("lradius", 51), "f": ("full_body", 51)}
    clips = []
    for name, label, cat, _ in rows:
        key = name.split("__")[1][0]
        member, frame = named.get(key, ("", -1))
        clips.append(dict(base, method="m", path=f"clips/{name}", dip_z=-9.0, dip_member=member, dip_frame=frame,
                          verdict="natural" if key == "d" or label == "natural" else "unnatural"))
    with open(os.path.join(d, "scores.json"), "w") as f:
        json.dump(clips, f)
    out = subprocess.run(["/usr/bin/python3", SCRIPT, "--manifest", os.path.join(d, "manifest.csv"), "--scores",
                          os.path.join(d, "scores.json"), "--json"], capture_output=True, text=True)
    check(out.returncode == 0, "script runs: " + out.stderr)
    if out.returncode == 0:
        c = json.loads(out.stdout)[f"{os.path.basename(d)}|m"]["glitch"]
        check(c["clips"] == 6 and c["invisible"] == 1 and c["detected"] == 4, f"counts {c}")
        check(c["joint_hit"] == 2 and c["joint_checked"] == 4, f"joint hits {c}")  # a and c
        check(c["time_hit"] == 3 and c["both_hit"] == 1, f"time hits {c}")  # a, b, f; both: a

check.exit("localization")
