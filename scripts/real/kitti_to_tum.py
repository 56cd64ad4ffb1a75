#!/usr/bin/env python3
"""KITTI odometry poses (one row-major 3x4 camera-to-world [R|t] per line, camera convention
x right, y down, z forward, metres) -> a TUM trajectory (t tx ty tz qx qy qz qw), the input of
`pixelnav traversability learn --plane xz`. Standard library only.

    python3 scripts/real/kitti_to_tum.py POSES.txt [TIMES.txt] > trajectory.tum
"""
import math
import sys


def quaternion(r):
    """Rotation matrix (3x3 nested list) -> (qx, qy, qz, qw)."""
    t = r[0][0] + r[1][1] + r[2][2]
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        return ((r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s, 0.25 * s)
    i = max(range(3), key=lambda k: r[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + r[i][i] - r[j][j] - r[k][k]) * 2
    q = [0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (r[j][i] + r[i][j]) / s
    q[k] = (r[k][i] + r[i][k]) / s
    return (q[0], q[1], q[2], (r[k][j] - r[j][k]) / s)


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    lines = [l.split() for l in open(sys.argv[1]) if l.strip()]
    times = [float(l) for l in open(sys.argv[2]) if l.strip()] if len(sys.argv) == 3 else None
    for n, v in enumerate(lines):
        if len(v) != 12:
            sys.exit(f"{sys.argv[1]}: line {n + 1}: {len(v)} values, a KITTI pose has 12")
        m = [float(x) for x in v]
        r = [m[0:3], m[4:7], m[8:11]]
        qx, qy, qz, qw = quaternion(r)
        t = times[n] if times else n * 0.1
        print(f"{t:.6f} {m[3]:.6f} {m[7]:.6f} {m[11]:.6f} {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}")


if __name__ == "__main__":
    main()
