"""Helpers shared by natmo's evaluation scripts (cmu-subject-eval, cross-database)."""
import collections
import csv
import hashlib
import json
import os
import re
import subprocess
import sys
import time


def logger(tool):
    def log(msg):
        print(f"[{tool} {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)
    return log


def run(cmd, log, **kw):
    log("$ " + " ".join(cmd))
    return subprocess.run(cmd, check=True, **kw)


def score_offline(natmo, model, paths):
    """{path: (score, threshold)} for each file, scored offline with `model`."""
    out = {}
    for i in range(0, len(paths), 40):
        batch = paths[i:i + 40]
        r = subprocess.run([natmo, "score", "--model-file", model, "--json"] + batch, capture_output=True, text=True)
        if r.returncode not in (0, 1):
            raise SystemExit(f"natmo score failed ({r.returncode}): {r.stderr[-2000:]}")
        for entry in json.loads(r.stdout):
            out[entry["file"]] = (entry["score"], entry["threshold"])
    return out


def flag_table(rows):
    """rows: (group, flagged) -> {group: {takes, flagged, share}} plus 'all'."""
    table = collections.defaultdict(lambda: {"takes": 0, "flagged": 0})
    for group, flagged in rows:
        for key in (group, "all"):
            table[key]["takes"] += 1
            table[key]["flagged"] += int(flagged)
    for v in table.values():
        v["share"] = v["flagged"] / v["takes"] if v["takes"] else 0.0
    return dict(table)


# Activity from a CMU index description: the first rule that matches wins, so "jumping
# jacks, jog" is exercise and "run, leap" a jump.
RULES = [
    ("dance", r"dance|lindy|salsa|charleston|lambada|pirouette|ballet|jete|arabesque"),
    ("climbing", r"climb|playground|ladder"),
    ("pantomime", r"pantomime|mime"),
    ("sports", r"basketball|soccer|golf|sword|boxing|punch|strike|gymnast|cartwheel|flip|martial|kick|acrobat"),
    ("exercise", r"jumping jacks|squat|stretch|exercise|side twist"),
    ("everyday", r"\bsit\b|stand up|drink|wash|mop|laugh|traffic|bend over|scoop|lift|zombie"),
    ("jump", r"jump|hop|leap"),
    ("run", r"\brun|jog|sprint"),
    ("walk", r"walk|navigate|turn|veer"),
]
# cmu/ has no descriptions: its folders say what they hold (../shared/data/README.md).
CMU_FOLDER_ACTIVITY = {
    "01": "climbing", "02": "walk", "05-moderndance": "dance", "07": "walk", "09": "run", "13": "jump",
    "131": "dance", "135": "sports", "35": "walk", "49": "dance", "golf": "sports", "backflip": "sports",
    "charleston": "dance", "lambada": "dance", "pirouette": "dance", "zombie": "pantomime",
}


def activity(description):
    d = description.lower()
    for name, rule in RULES:
        if re.search(rule, d):
            return name
    return "everyday"


def performer_key(asf_path):
    """The subject: the .asf's bone data, without line endings, comments or header names."""
    keep = []
    with open(asf_path, "rb") as f:
        for raw in f.read().decode("latin-1").splitlines():
            line = raw.strip()
            if not line or line.startswith("#") or line.startswith(":name") or line.startswith(":namespace"):
                continue
            keep.append(" ".join(line.split()))
    return hashlib.sha256("\n".join(keep).encode()).hexdigest()[:12]


def collect_takes(shared, cmu_more):
    """Every CMU take of shared/cmu and the unpacked cmu-more, with its subject (the .asf's
    bone data) and activity."""
    descriptions = {}
    with open(os.path.join(cmu_more, "TRIALS.tsv"), newline="") as f:
        for row in csv.reader(f, delimiter="\t"):
            if row and row[0] != "trial":
                descriptions[row[0]] = row[2]
    takes = []
    for root, source in ((os.path.join(shared, "cmu"), "cmu"), (cmu_more, "cmu-more")):
        for folder in sorted(os.listdir(root)):
            d = os.path.join(root, folder)
            if not os.path.isdir(d):
                continue
            asfs = [x for x in sorted(os.listdir(d)) if x.lower().endswith(".asf")]
            if len(asfs) != 1:
                continue
            subject = performer_key(os.path.join(d, asfs[0]))
            for name in sorted(os.listdir(d)):
                if not name.lower().endswith(".amc"):
                    continue
                trial = name[:-4]
                if source == "cmu-more":
                    act, desc = activity(descriptions.get(trial, "")), descriptions.get(trial, "")
                else:
                    act, desc = CMU_FOLDER_ACTIVITY.get(folder, "everyday"), f"cmu/{folder}"
                takes.append({"path": os.path.join(d, name), "asf": os.path.join(d, asfs[0]), "folder": folder,
                              "source": source, "subject": subject, "activity": act, "description": desc})
    return takes
