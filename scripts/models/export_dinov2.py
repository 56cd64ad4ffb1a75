"""Export DINOv2 (AnyLoc's backbone, the paper's place-recognition features) to ONNX for
[features.global].model: input `image` (1, 3, H, W) ImageNet-normalised, output `descriptors`
(1, D, H/14, W/14), the patch features that pixelnav-features pools with GeM.

Needs internet ONCE, to fetch the weights from the Hugging Face hub (`pip install transformers`);
PixelNav never downloads at run time. This machine has no internet: the script is provided for
users who have it, and was not run here. Licence of the weights: DINOv2 is Apache-2.0.

    python scripts/models/export_dinov2.py --variant small --height 224 --width 308 --out models/dinov2-small.onnx
"""
import argparse

import torch
from transformers import AutoModel

VARIANTS = {"small": "facebook/dinov2-small", "base": "facebook/dinov2-base", "large": "facebook/dinov2-large"}


class PatchFeatures(torch.nn.Module):
    def __init__(self, model, h, w):
        super().__init__()
        self.model, self.h, self.w = model, h // 14, w // 14

    def forward(self, image):
        tokens = self.model(pixel_values=image).last_hidden_state[:, 1:, :]  # drop the CLS token
        b, n, d = tokens.shape
        return tokens.transpose(1, 2).reshape(b, d, self.h, self.w)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", default="small", choices=sorted(VARIANTS))
    ap.add_argument("--height", type=int, default=224)
    ap.add_argument("--width", type=int, default=308)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if a.height % 14 or a.width % 14:
        raise SystemExit("height and width must be multiples of 14 (DINOv2 patches)")
    net = PatchFeatures(AutoModel.from_pretrained(VARIANTS[a.variant]).eval(), a.height, a.width).eval()
    x = torch.zeros(1, 3, a.height, a.width)
    with torch.no_grad():
        torch.onnx.export(net, (x,), a.out, dynamo=False, opset_version=17, input_names=["image"], output_names=["descriptors"])
    print(f"wrote {a.out}; set [features.global].model to it")


if __name__ == "__main__":
    main()
