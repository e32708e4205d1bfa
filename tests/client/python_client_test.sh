#!/usr/bin/env bash
# The Python example against a real daemon on loopback (embedded default model), using
# the stubs generated at build time. BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$1; SRC=$2
TMP=$(mktemp -d); trap 'kill $PID 2>/dev/null; wait $PID 2>/dev/null; rm -rf "$TMP"' EXIT
"$BUILD/server/natmo-server" --listen 127.0.0.1:0 --port-file "$TMP/port" --metrics-listen "" >"$TMP/log" 2>&1 &
PID=$!
for _ in $(seq 100); do [ -s "$TMP/port" ] && break; sleep 0.05; done
PORT=$(cat "$TMP/port")
# A wrong-skeleton clip: the Python path and the error mapping are the point, not a verdict.
cat > "$TMP/bad.bvh" <<'BVH'
HIERARCHY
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
BVH
set +e
OUT=$(PYTHONPATH="$BUILD/python" /usr/bin/python3 "$SRC/client/python/score_example.py" --server "127.0.0.1:$PORT" "$TMP/bad.bvh" 2>&1)
RC=$?
set -e
echo "$OUT"
grep -q "model cmu-hmm-ensemble v1 (hmm, profile canonical) default" <<<"$OUT"
grep -q "FAILED_PRECONDITION: .*wrong skeleton" <<<"$OUT"
[ "$RC" -eq 2 ]
echo "python client: ok"
