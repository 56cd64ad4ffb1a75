"""Train PixelNav's traversability segmentation network on simulator frames and export it to ONNX.

The network is small (about a quarter GMAC at 320x240) so that it runs at 20 Hz or more on a CPU,
and SegFormer-compatible at its interface: input `pixel_values` (N, 3, H, W), normalised with the
ImageNet mean and standard deviation as Hugging Face's SegformerImageProcessor does; output `logits`
(N, 2, H/4, W/4), class 1 = traversable. A SegFormer exported from Hugging Face therefore drops in
with a class -> traversable map in the configuration.

Data: `pixelnav sim dataset` frames with ground-truth masks, from the training worlds only
(config/worlds/training/); the evaluation worlds (space1, space2) are never seen in training.

    .venv-torch/bin/python scripts/models/train_traversability.py --data DIR --out models/traversability-tiny.onnx
"""
import argparse
import csv
import json
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


def conv(cin, cout, k=3, s=1, d=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, k, s, padding=d * (k // 2), dilation=d, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class TinySeg(nn.Module):
    """Encoder to 1/16, decoder back to 1/4 with skips; logits at 1/4 like SegFormer."""

    def __init__(self, classes=2):
        super().__init__()
        self.s2 = conv(3, 16, s=2)                                    # 1/2
        self.s4 = nn.Sequential(conv(16, 32, s=2), conv(32, 32))     # 1/4
        self.s8 = nn.Sequential(conv(32, 64, s=2), conv(64, 64))     # 1/8
        self.s16 = nn.Sequential(conv(64, 96, s=2), conv(96, 96, d=2), conv(96, 96, d=4))  # 1/16
        self.up8 = nn.Sequential(conv(96 + 64, 64, k=1), conv(64, 64))
        self.up4 = nn.Sequential(conv(64 + 32, 32, k=1), conv(32, 32))
        self.head = nn.Conv2d(32, classes, 1)

    def forward(self, pixel_values):
        x4 = self.s4(self.s2(pixel_values))
        x8 = self.s8(x4)
        x16 = self.s16(x8)
        y = F.interpolate(x16, size=x8.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up8(torch.cat([y, x8], 1))
        y = F.interpolate(y, size=x4.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up4(torch.cat([y, x4], 1))
        return self.head(y)


def load(data):
    rows = list(csv.DictReader(open(os.path.join(data, "index.csv"))))
    xs, ys = [], []
    for r in rows:
        img = np.asarray(Image.open(os.path.join(data, r["image"])).convert("RGB"), dtype=np.float32) / 255.0
        m = np.asarray(Image.open(os.path.join(data, r["mask"])).convert("L")) > 127
        xs.append(((img - MEAN) / STD).transpose(2, 0, 1))
        ys.append(m.astype(np.int64))
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys))


def iou(logits, y, threshold):
    p = torch.softmax(F.interpolate(logits, size=y.shape[-2:], mode="bilinear", align_corners=False), 1)[:, 1]
    pred = p >= threshold
    t = y.bool()
    inter = (pred & t).sum().item()
    union = (pred | t).sum().item()
    return inter / max(union, 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    random.seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(a.threads)

    x, y = load(a.data)
    n = len(x)
    perm = torch.randperm(n)
    nval = max(1, n // 10)
    val, tr = perm[:nval], perm[nval:]
    net = TinySeg()
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=1e-4)
    steps = a.epochs * ((len(tr) + a.batch - 1) // a.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.lr, total_steps=steps, pct_start=0.1)
    # Traversable pixels matter more at the mask border; weight the classes by their rarity.
    frac = y.float().mean().item()
    weight = torch.tensor([0.5 / (1 - frac), 0.5 / frac])
    t0 = time.time()
    for ep in range(a.epochs):
        net.train()
        order = tr[torch.randperm(len(tr))]
        total = 0.0
        for i in range(0, len(order), a.batch):
            idx = order[i : i + a.batch]
            xb, yb = x[idx], y[idx]
            if random.random() < 0.5:
                xb, yb = xb.flip(-1), yb.flip(-1)
            # Extra photometric jitter on top of the rendered appearance changes.
            xb = xb * (1 + 0.2 * (torch.rand(len(idx), 1, 1, 1) - 0.5)) + 0.2 * (torch.rand(len(idx), 3, 1, 1) - 0.5)
            logits = F.interpolate(net(xb), size=yb.shape[-2:], mode="bilinear", align_corners=False)
            loss = F.cross_entropy(logits, yb, weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        net.eval()
        with torch.no_grad():
            lv = net(x[val])
            v95, v50 = iou(lv, y[val], 0.95), iou(lv, y[val], 0.5)
        print(f"epoch {ep + 1}/{a.epochs} loss {total / len(tr):.4f} val IoU@0.95 {v95:.4f} @0.5 {v50:.4f} ({time.time() - t0:.0f}s)", flush=True)

    net.eval()
    dummy = torch.zeros(1, 3, 240, 320)
    torch.onnx.export(
        net,
        (dummy,),
        a.out,
        dynamo=False,
        opset_version=17,
        input_names=["pixel_values"],
        output_names=["logits"],
        dynamic_axes={"pixel_values": {0: "batch", 2: "height", 3: "width"}, "logits": {0: "batch", 2: "h4", 3: "w4"}},
    )
    import onnxruntime as ort

    sess = ort.InferenceSession(a.out, providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = net(x[val[:4]]).numpy()
    got = sess.run(None, {"pixel_values": x[val[:4]].numpy()})[0]
    err = float(np.abs(got - ref).max())
    print(json.dumps({"out": a.out, "val_iou_at_0.95": v95, "val_iou_at_0.5": v50, "max_abs_onnx_minus_torch": err,
                      "params": sum(p.numel() for p in net.parameters()), "frames": n, "epochs": a.epochs}))
    if err > 1e-3:
        sys.exit("export mismatch")


if __name__ == "__main__":
    main()
