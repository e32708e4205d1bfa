"""python3 -m natmo score FILE... : scores motion files with a running natmo-server.

Exit status: 0 all natural, 1 some unnatural, 2 an error (as `natmo score`)."""
from __future__ import annotations

import argparse
import json
import sys

import natmo


def _score(args) -> int:
    client = natmo.Client(args.server, tls=natmo.TLS(args.tls_ca, args.tls_cert, args.tls_key, args.tls_server_name)
                          if args.tls_ca else False, timeout=args.deadline)
    status, out = 0, []
    for path in args.files:
        try:
            r = client.score(path, args.model or None, frames=args.frames, member_frames=False, asf=args.asf)
        except (natmo.NatmoError, OSError, ValueError) as e:
            status = 2
            name = type(e).__name__
            out.append({"file": path, "error": str(e), "error_type": name})
            if not args.json:
                print(f"{path}: {name}: {e}", file=sys.stderr)
            continue
        if not r.natural:
            status = max(status, 1)
        entry = {"file": path, "model": r.model_name, "model_version": r.model_version, "score": r.score,
                 "threshold": r.threshold, "natural": r.natural, "worst_member": r.worst_member,
                 "flagged": [{"name": f.name, "kind": f.kind, "score": f.score, "span": list(f.span)} for f in r.flags()],
                 "frames_scored": r.frames_scored, "warnings": r.warnings}
        if args.frames:
            entry["frame_scores"] = r.frame_scores.tolist()
        out.append(entry)
        if not args.json:
            flagged = ", ".join(f"{f['name']} (frames {f['span'][0]}-{f['span'][1]})" for f in entry["flagged"])
            print(f"{path}: {r.verdict.upper() if not r.natural else r.verdict} score {r.score:.2f} "
                  f"(threshold {r.threshold:.2f}), worst {r.worst_member}" + (f"; flagged {flagged}" if flagged else ""))
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
    return status


def _models(args) -> int:
    try:
        models = natmo.Client(args.server, timeout=args.deadline).models()
    except natmo.NatmoError as e:
        print(f"{type(e).__name__}: {e}", file=sys.stderr)
        return 2
    if args.json:
        json.dump([{"name": m.name, "version": m.version, "method": m.method, "default": m.is_default,
                    "threshold": m.threshold, "provenance": m.provenance} for m in models], sys.stdout, indent=2)
        print()
    else:
        for m in models:
            print(f"{m.name} v{m.version} ({m.method}){' default' if m.is_default else ''}: threshold "
                  f"{m.threshold:.2f}, {m.provenance['training_minutes']:.1f} min of "
                  f"{m.provenance['training_performers']} performers")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m natmo", description="natmo's Python client")
    sub = ap.add_subparsers(dest="command", required=True)
    for name in ("score", "models"):
        p = sub.add_parser(name, help={"score": "score motion files", "models": "list the server's models"}[name])
        p.add_argument("--server", default="127.0.0.1:50051", help="natmo-server host:port")
        p.add_argument("--deadline", type=float, default=30.0, help="seconds per call")
        p.add_argument("--json", action="store_true", help="print JSON")
        if name == "score":
            p.add_argument("files", nargs="+", help="motion files (.bvh .amc .fbx .gltf .glb .dae .npz)")
            p.add_argument("--model", default="", help="model name (default: the server's default)")
            p.add_argument("--asf", help="skeleton for .amc files (default: the .asf beside each)")
            p.add_argument("--frames", action="store_true", help="include per-frame scores")
            p.add_argument("--tls-ca", help="PEM CA to verify the server (enables TLS)")
            p.add_argument("--tls-cert", help="PEM client certificate (mutual TLS)")
            p.add_argument("--tls-key", help="PEM client key (mutual TLS)")
            p.add_argument("--tls-server-name", help="name expected in the server certificate")
    args = ap.parse_args(argv)
    return _score(args) if args.command == "score" else _models(args)


if __name__ == "__main__":
    sys.exit(main())
