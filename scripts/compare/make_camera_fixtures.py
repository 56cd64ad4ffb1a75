"""Recorded camera buffers for the V4L2 decoding tests, made from one simulator frame by encoders
independent of ours: libjpeg-turbo (Pillow) for MJPEG, the BT.601 formulas for YUYV.

  bash scripts/setup-compare-env.sh
  .venv-compare/bin/python scripts/compare/make_camera_fixtures.py \
      .cache/teach/space1/frames/000100.png tests/fixtures/camera

Writes reference.png (the RGB frame), frame.yuyv (YUYV 4:2:2, 2 bytes/pixel, BT.601 limited
range, as a UVC camera sends it), frame.jpg (4:2:2 JPEG with Huffman tables) and
frame_nodht.jpg (the same bytes without DHT segments, as many UVC MJPEG cameras send frames:
the decoder must supply the standard tables of JPEG Annex K.3).
"""

import sys
from pathlib import Path

import numpy as np
from PIL import Image


def rgb_to_yuyv(rgb: np.ndarray) -> bytes:
    r, g, b = (rgb[..., i].astype(np.float64) for i in range(3))
    y = 16 + (65.738 * r + 129.057 * g + 25.064 * b) / 256
    u = 128 + (-37.945 * r - 74.494 * g + 112.439 * b) / 256
    v = 128 + (112.439 * r - 94.154 * g - 18.285 * b) / 256
    # 4:2:2: one U and V per horizontal pixel pair, the mean of the pair.
    u2 = (u[:, 0::2] + u[:, 1::2]) / 2
    v2 = (v[:, 0::2] + v[:, 1::2]) / 2
    h, w = y.shape
    out = np.empty((h, w * 2), dtype=np.float64)
    out[:, 0::4] = y[:, 0::2]
    out[:, 1::4] = u2
    out[:, 2::4] = y[:, 1::2]
    out[:, 3::4] = v2
    return np.clip(np.round(out), 0, 255).astype(np.uint8).tobytes()


def strip_dht(jpeg: bytes) -> bytes:
    out = bytearray(jpeg[:2])
    i = 2
    while i < len(jpeg):
        assert jpeg[i] == 0xFF, f"marker expected at {i}"
        marker = jpeg[i + 1]
        if marker == 0xDA:  # start of scan: the rest is entropy-coded data
            out += jpeg[i:]
            break
        length = int.from_bytes(jpeg[i + 2 : i + 4], "big")
        if marker != 0xC4:
            out += jpeg[i : i + 2 + length]
        i += 2 + length
    return bytes(out)


def main() -> None:
    src, dst = Path(sys.argv[1]), Path(sys.argv[2])
    dst.mkdir(parents=True, exist_ok=True)
    img = Image.open(src).convert("RGB")
    img.save(dst / "reference.png")
    (dst / "frame.yuyv").write_bytes(rgb_to_yuyv(np.asarray(img)))
    img.save(dst / "frame.jpg", quality=90, subsampling=1, optimize=False)
    jpeg = (dst / "frame.jpg").read_bytes()
    (dst / "frame_nodht.jpg").write_bytes(strip_dht(jpeg))
    print(f"{img.size[0]}x{img.size[1]} from {src} -> {dst}")


if __name__ == "__main__":
    main()
