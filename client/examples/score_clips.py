#!/usr/bin/python3
"""Scores motion files with a running natmo-server through the natmo package
(pip install client/python; see the README's Python section).
  client/examples/score_clips.py --server 127.0.0.1:50051 clip.bvh walk.fbx"""
import argparse
import sys

import natmo


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--model", default=None)
    ap.add_argument("files", nargs="+")
    args = ap.parse_args()
    client = natmo.Client(args.server)
    for m in client.models():
        print(f"model {m.name} v{m.version} ({m.method}, profile {m.profile}){' default' if m.is_default else ''}")
    worst = 0
    for path in args.files:
        try:
            r = client.score(path, args.model)
        except natmo.NatmoError as e:  # the server's message, naming file and joint
            print(f"{path}: {type(e).__name__} ({e.code.name}): {e}")
            worst = 2
            continue
        print(f"{path}: {r.verdict} score {r.score:.2f} (threshold {r.threshold:.2f}), worst {r.worst_member}, "
              f"flagged {[(f.name, f.span) for f in r.flags()]}")
        worst = max(worst, 0 if r.natural else 1)
    return worst


if __name__ == "__main__":
    sys.exit(main())
