#!/usr/bin/env bash
# A Python environment with the rerun tools of the same version as the `rerun` crate the
# recorder's `rerun` feature links (0.36.3): `rerun rrd verify|print|stats` and the viewer, which
# tests/record_rerun.rs and scripts/record/check_rrd.py open recordings with; its dependencies
# pinned too. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
exec bash scripts/pinned-venv.sh .venv-rerun 'rerun-sdk==0.36.3' 'numpy==2.4.6' 'pyarrow==26.0.1' \
  'pillow==13.0.0' 'attrs==26.1.0' 'typing_extensions==4.16.0' 'psutil==7.2.2'
