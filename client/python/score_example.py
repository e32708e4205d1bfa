#!/usr/bin/python3
"""Scores a motion file with a running natmo-server from Python, using the stubs that the
build generates into build/python (Debian's python3-grpcio and python3-protobuf).
  PYTHONPATH=build/python client/python/score_example.py --server 127.0.0.1:50051 clip.bvh"""
import argparse
import os
import sys

import grpc

from natmo.v1 import naturalness_pb2, naturalness_pb2_grpc


def clip_from_file(path, asf=None):
    clip = naturalness_pb2.Clip()
    clip.file.name = path  # its extension tells the server the format
    with open(path, "rb") as f:
        clip.file.data = f.read()  # bytes: any format natmo reads, any text encoding
    if path.lower().endswith(".amc"):
        clip.file.format = "amc"
        if asf is None:
            d = os.path.dirname(path) or "."
            asfs = [f for f in os.listdir(d) if f.lower().endswith(".asf")]
            if len(asfs) != 1:
                sys.exit(f"{path}: give --asf (found {len(asfs)} .asf files beside it)")
            asf = os.path.join(d, asfs[0])
        with open(asf, "rb") as f:
            clip.file.asf_data = f.read()
    return clip


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--server", default="127.0.0.1:50051")
    ap.add_argument("--model", default="")
    ap.add_argument("--asf")
    ap.add_argument("files", nargs="+")
    args = ap.parse_args()
    channel = grpc.insecure_channel(args.server)
    grpc.channel_ready_future(channel).result(timeout=5)
    stub = naturalness_pb2_grpc.NaturalnessStub(channel)
    for m in stub.ListModels(naturalness_pb2.ListModelsRequest(), timeout=5).models:
        print(f"model {m.name} v{m.version} ({m.method}, profile {m.profile}){' default' if m.is_default else ''}")
    worst = 0
    for path in args.files:
        req = naturalness_pb2.ScoreSequenceRequest(clip=clip_from_file(path, args.asf))
        req.model.name = args.model
        req.options.omit_frames = True
        try:
            r = stub.ScoreSequence(req, timeout=30)
        except grpc.RpcError as e:
            print(f"{path}: {e.code().name}: {e.details()}")
            worst = 2
            continue
        verdict = "natural" if r.natural else "UNNATURAL"
        print(f"{path}: {verdict} score {r.score:.2f} (threshold {r.threshold:.2f}), worst {r.worst_member}, "
              f"flagged {list(r.flagged)}")
        if not r.natural:
            worst = max(worst, 1)
    return worst


if __name__ == "__main__":
    sys.exit(main())
