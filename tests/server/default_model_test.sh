#!/usr/bin/env bash
# The embedded default model is reproducible from scripts/train-default-model.
#   default_model_test.sh SOURCE_DIR BUILD_DIR full   retrains it in full (two fits of the
#       286 CMU takes, ~3 minutes on 2 cores) and the bytes must equal the committed file;
#       labelled "reproduce", left out of CI: ctest --test-dir build -L reproduce
#   default_model_test.sh SOURCE_DIR BUILD_DIR subset the same script, data and flags with
#       20 states a member (seconds): its sha256 must equal server/default_model/subset.sha256,
#       so CI catches any change to what the script or the trainer make.
set -euo pipefail
SRC=$1; BUILD=$2; MODE=${3:-full}
if [ ! -d "$SRC/../shared/data/cmu" ] || [ ! -f "$SRC/../shared/data/cmu-more/cmu-more.tar.xz" ]; then
  echo "SKIPPED: shared data $SRC/../shared/data/cmu or cmu-more is absent; cannot retrain the default model"
  exit 0
fi
OUT=$(mktemp -d)/model.natmo
trap 'rm -rf "$(dirname "$OUT")"' EXIT
if [ "$MODE" = subset ]; then
  BUILD_DIR=$BUILD "$SRC/scripts/train-default-model" "$OUT" --states 20 -q
  GOT=$(sha256sum "$OUT" | cut -d' ' -f1)
  WANT=$(cut -d' ' -f1 "$SRC/server/default_model/subset.sha256")
  if [ "$GOT" = "$WANT" ]; then
    echo "20-state retrain reproduced: sha256 $GOT"
  else
    echo "20-state retrain gives sha256 $GOT, server/default_model/subset.sha256 says $WANT:"
    echo "if the change is meant, retrain the default model (scripts/train-default-model) and update both"
    exit 1
  fi
  exit 0
fi
BUILD_DIR=$BUILD "$SRC/scripts/train-default-model" "$OUT" -q
if cmp "$OUT" "$SRC/server/default_model/cmu-hmm-ensemble.natmo"; then
  echo "default model reproduced bit for bit ($(stat -c %s "$OUT") bytes, sha256 $(sha256sum "$OUT" | cut -c1-16)...)"
else
  echo "retrained default model differs from server/default_model/cmu-hmm-ensemble.natmo: rerun scripts/train-default-model and commit it"
  exit 1
fi
