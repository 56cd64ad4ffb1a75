#!/usr/bin/env bash
# A small Python environment with the independent MCAP reader (the `mcap` package, with its ROS 2
# CDR decoder) that tests/record_mcap.rs and scripts/record/check_mcap.py open recordings with.
# Idempotent: does nothing when the pinned versions are there.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv-mcap/bin/python
if [ -x "$PY" ] && "$PY" -c 'import importlib.metadata as m, sys; sys.exit(0 if (m.version("mcap"), m.version("mcap-ros2-support")) == ("1.6.0", "0.6.0") else 1)' 2>/dev/null; then
  exit 0
fi
python3 -m venv .venv-mcap
.venv-mcap/bin/pip install -q 'mcap==1.6.0' 'mcap-ros2-support==0.6.0' 'lz4==4.4.5' 'zstandard==0.25.0'
echo "ready: .venv-mcap"
