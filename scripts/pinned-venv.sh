#!/usr/bin/env bash
# A Python virtual environment at DIR holding exactly the pinned packages given
# (`NAME==VERSION` each). Idempotent: returns at once when every pin is installed.
# Usage: scripts/pinned-venv.sh DIR NAME==VERSION...
set -euo pipefail
dir=$1
shift
if [ -x "$dir/bin/python" ] && "$dir/bin/python" - "$@" <<'PY' 2>/dev/null; then
import importlib.metadata as m, sys
sys.exit(0 if all(m.version(p.split("==")[0]) == p.split("==")[1] for p in sys.argv[1:]) else 1)
PY
  exit 0
fi
python3 -m venv "$dir"
"$dir/bin/pip" install -q "$@"
echo "ready: $dir"
