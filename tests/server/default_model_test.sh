#!/usr/bin/env bash
# The embedded default model is reproducible from scripts/train-default-model:
#   default_model_test.sh SOURCE_DIR BUILD_DIR
# retrains it in full (the 62 CMU takes of ../shared/data/cmu, one fit, ~25 s on 2 cores)
# and the bytes must equal the committed server/default_model/cmu-hmm-ensemble.natmo, so
# CI catches any change to what the script or the trainer make.
set -euo pipefail
SRC=$1; BUILD=$2
if [ ! -d "$SRC/../shared/data/cmu" ]; then
  echo "SKIPPED: shared data $SRC/../shared/data/cmu is absent; cannot retrain the default model"
  exit 0
fi
OUT=$(mktemp -d)/model.natmo
trap 'rm -rf "$(dirname "$OUT")"' EXIT
BUILD_DIR=$BUILD "$SRC/scripts/train-default-model" "$OUT" -q
if cmp "$OUT" "$SRC/server/default_model/cmu-hmm-ensemble.natmo"; then
  echo "default model reproduced bit for bit ($(stat -c %s "$OUT") bytes, sha256 $(sha256sum "$OUT" | cut -c1-16)...)"
else
  echo "retrained default model differs from server/default_model/cmu-hmm-ensemble.natmo: rerun scripts/train-default-model and commit it"
  exit 1
fi
