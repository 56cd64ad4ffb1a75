"""Side-by-side check of PixelNav's relative yaw against OpenCV on a real photo pair.

The pair: scikit-image's Middlebury stereo pair (`stereo_motorcycle`, real photos), and the same
pair with the right image re-rendered as if the camera had turned by a known yaw (a pure rotation
warp K R K^-1, so the true answer is known). For each pair, `pixelnav inspect match --json` gives
PixelNav's matches and yaw; OpenCV's findEssentialMat + recoverPose runs on the SAME matched
points; the two yaws must agree within 1 degree.

    bash scripts/setup-compare-env.sh
    .venv-compare/bin/python scripts/compare/opencv_yaw.py            # after cargo build --release
"""
import json
import math
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np
from skimage import data

PIXELNAV = os.environ.get("PIXELNAV", "target/release/pixelnav")


def yaw_of(R):
    # Same convention as PixelNav: positive = camera B turned left of camera A.
    return math.degrees(math.atan2(R[0, 2], R[0, 0]))


def check(a_path, b_path, K, label, expected=None):
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    out = subprocess.run(
        [PIXELNAV, "inspect", "match", a_path, b_path, "--fx", str(fx), "--fy", str(fy), "--cx", str(cx), "--cy", str(cy), "--json"],
        check=True, capture_output=True, text=True,
    )
    r = json.loads(out.stdout)
    p1 = np.array(r["points_a"], dtype=np.float64)
    p2 = np.array(r["points_b"], dtype=np.float64)
    E, inl = cv2.findEssentialMat(p1, p2, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    _, R, t, _ = cv2.recoverPose(E, p1, p2, K, mask=inl)
    ours, theirs = r["yaw_deg"], yaw_of(R)
    diff = abs(ours - theirs)
    exp = f", truth {expected:+.2f}" if expected is not None else ""
    print(f"{label}: {len(p1)} matches; PixelNav yaw {ours:+.3f} deg ({r['inliers']} inliers), "
          f"OpenCV {theirs:+.3f} deg ({int(inl.sum())} inliers){exp}; difference {diff:.3f} deg")
    return diff


def main():
    left, right, _ = data.stereo_motorcycle()
    h, w = left.shape[:2]
    # Middlebury 2014 Motorcycle calibration (cam0), scaled from 2964 x 2000 to this image.
    s = w / 2964.0
    K = np.array([[3979.911 * s, 0, 1244.772 * s], [0, 3979.911 * s, 1019.507 * s], [0, 0, 1]])
    tmp = tempfile.mkdtemp()
    a, b, c = (os.path.join(tmp, n) for n in ("left.png", "right.png", "right_yaw.png"))
    cv2.imwrite(a, cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
    cv2.imwrite(b, cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
    # The right camera turned left by 4 degrees about its vertical axis: x2 = R x1 with
    # R = Rot_y(+4 deg) in the camera frame (y down), pixels move by K R K^-1.
    yaw = math.radians(4.0)
    R = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    H = K @ R @ np.linalg.inv(K)
    cv2.imwrite(c, cv2.warpPerspective(cv2.cvtColor(right, cv2.COLOR_RGB2BGR), H, (w, h)))
    worst = max(check(a, b, K, "stereo pair"), check(a, c, K, "stereo pair, right turned 4 deg left", expected=4.0))
    if worst > 1.0:
        sys.exit(f"PixelNav and OpenCV disagree by {worst:.2f} degrees")
    print("agree within 1 degree")


if __name__ == "__main__":
    main()
