#!/usr/bin/env bash
# Issue 28's bar for the Python package: `pip install client/python` into a fresh virtual
# environment (--system-site-packages: Debian's grpcio, protobuf, numpy) with no network
# (PIP_NO_INDEX: pip may not even try an index), then pytest against a real natmo-server.
#   BUILD_DIR SOURCE_DIR
set -euo pipefail
BUILD=$(cd "$1" && pwd); SRC=$(cd "$2" && pwd)
VENV=$(mktemp -d); trap 'rm -rf "$VENV"' EXIT
/usr/bin/python3 -m venv --system-site-packages "$VENV"
PIP_NO_INDEX=1 PIP_DISABLE_PIP_VERSION_CHECK=1 "$VENV/bin/pip" install -q "$SRC/client/python"
# Run from outside the source tree, so `import natmo` can only find the installed package.
cd "$VENV"
NATMO_BUILD_DIR="$BUILD" NATMO_PYTHON="$VENV/bin/python" "$VENV/bin/python" -m pytest -q -rs -p no:cacheprovider \
  "$SRC/tests/client/python"
