#!/usr/bin/env bash
# Issue 28's bar for the Blender add-on, with Debian's blender (3.4) and a real natmo-server
# on loopback: tests/blender/addon_test.py in headless Blender (markers on the injected
# glitch's frames, none on the clean clip, flagged bones coloured), then the panel's
# screenshot from Blender's own UI under Xvfb (checked not blank).  BUILD_DIR SOURCE_DIR
# Exit 77 (SKIPPED) without blender, xvfb-run or the shared data.
set -euo pipefail
BUILD=$(cd "$1" && pwd); SRC=$(cd "$2" && pwd)
DATA="$SRC/../shared/data/bandai-namco/dataset-1/data"
command -v blender >/dev/null || { echo "SKIPPED: blender is not installed (scripts/install-deps installs it)"; exit 77; }
command -v xvfb-run >/dev/null || { echo "SKIPPED: xvfb-run is not installed (Debian's xvfb)"; exit 77; }
[ -d "$DATA" ] || { echo "SKIPPED: $DATA is absent (the shared data)"; exit 77; }
TMP=$(mktemp -d); trap 'kill $PID 2>/dev/null; wait $PID 2>/dev/null; rm -rf "$TMP"' EXIT
# Blender's user config in the temp dir: the add-on install touches nothing of the user's.
export BLENDER_USER_CONFIG="$TMP/config" BLENDER_USER_SCRIPTS="$TMP/scripts"
"$BUILD/server/natmo-server" --listen 127.0.0.1:0 --port-file "$TMP/port" --metrics-listen "" >"$TMP/server.log" 2>&1 &
PID=$!
for _ in $(seq 200); do [ -s "$TMP/port" ] && break; sleep 0.05; done
SERVER="127.0.0.1:$(cat "$TMP/port")"
(cd "$SRC/client/blender" && /usr/bin/python3 -c "import shutil; shutil.make_archive('$TMP/natmo_blender', 'zip', '.', 'natmo_blender')")
# The first 150 frames of the first dataset-1 clip the default model calls natural.
CLIP=""
for f in $(ls "$DATA"/*.bvh | sort); do
  awk -v n=150 '/^Frames:/{print "Frames: " n; next} /^Frame Time/{print; m=1; next} m{if(++k>n) exit} {print}' "$f" > "$TMP/clip.bvh"
  if "$BUILD/client/natmo" score --server "$SERVER" "$TMP/clip.bvh" >/dev/null 2>&1; then CLIP=$f; break; fi
done
[ -n "$CLIP" ] || { echo "no natural dataset-1 clip found"; exit 1; }
echo "clip: $CLIP (150 frames)"
mkdir -p "$TMP/out"
blender -b --factory-startup --python "$SRC/tests/blender/addon_test.py" -- "$TMP/natmo_blender.zip" "$TMP/clip.bvh" \
  "$SERVER" "$BUILD/client/natmo" "$TMP/out" >"$TMP/blender.log" 2>&1 || { tail -40 "$TMP/blender.log"; exit 1; }
if ! grep -q "^RESULT " "$TMP/blender.log"; then tail -40 "$TMP/blender.log"; exit 1; fi
grep "^RESULT " "$TMP/blender.log" | cut -c1-3000
# The panel, from Blender's UI (software OpenGL under Xvfb).
xvfb-run -a -s "-screen 0 1280x800x24" blender --factory-startup "$TMP/out/glitched.blend" \
  --python "$SRC/tests/blender/addon_screenshot.py" -- "$TMP/natmo_blender.zip" "$TMP/out/panel.png" \
  >"$TMP/shot.log" 2>&1 || { tail -40 "$TMP/shot.log"; exit 1; }
if ! grep "^SHOT " "$TMP/shot.log"; then tail -40 "$TMP/shot.log"; exit 1; fi
mkdir -p "$BUILD/blender"
cp "$TMP/out/panel.png" "$BUILD/blender/panel.png"
echo "blender add-on: ok (screenshot in $BUILD/blender/panel.png)"
