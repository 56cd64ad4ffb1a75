#!/usr/bin/env python3
"""Opens a rerun recording with the rerun tools of the pinned version (`rerun rrd verify` and
`rerun rrd print`, from the rerun-sdk wheel) and prints, as JSON, whether it verified, the SDK
version that wrote it, and every entity path with the rows logged per archetype (a `Clear` counts
under "Clear"). Set up with `bash scripts/setup-rerun-env.sh`, run with
`.venv-rerun/bin/python scripts/record/check_rrd.py FILE.rrd`.
"""
import json
import os
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows \([^)]*\) - (\S+) - data columns: \[(.*)\]$")
VERSION = re.compile(r"major: (\d+),\s*minor: (\d+),\s*patch: (\d+)", re.S)


def rerun(*args):
    exe = Path(sys.executable).with_name("rerun")
    # No usage data from a check.
    env = dict(os.environ, RERUN_ANALYTICS="false", CI="1")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, env=env)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: check_rrd.py FILE.rrd")
    path = sys.argv[1]
    verify = rerun("rrd", "verify", path)
    printed = rerun("rrd", "print", path)
    if printed.returncode != 0:
        sys.exit(f"rerun rrd print {path}: {printed.stderr.strip()}")
    entities = defaultdict(lambda: defaultdict(int))
    for line in printed.stdout.splitlines():
        m = CHUNK.match(line.strip())
        if not m:
            continue
        rows, entity, columns = int(m.group(1)), m.group(2), m.group(3)
        archetypes = sorted({c.split(":")[0] for c in columns.split()})
        for a in archetypes:
            entities[entity][a] += rows
    version = VERSION.search(printed.stdout)
    print(
        json.dumps(
            {
                "file": path,
                "verified": verify.returncode == 0,
                "verify_output": (verify.stdout + verify.stderr).strip().splitlines()[-1:],
                "written_by": ".".join(version.groups()) if version else None,
                "entities": {e: dict(a) for e, a in sorted(entities.items())},
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
