#!/usr/bin/env bash
# A small Python environment with the independent MCAP reader (the `mcap` package, with its ROS 2
# CDR decoder) that tests/record_mcap.rs and scripts/record/check_mcap.py open recordings with.
# Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
exec bash scripts/pinned-venv.sh .venv-mcap 'mcap==1.6.0' 'mcap-ros2-support==0.6.0' 'lz4==4.4.5' 'zstandard==0.25.0'
