"""What the amodal plane gets wrong on a held-out frame (docs/results.md, "What limits the pose").

For each shared case, in the contract's crop of the visible incus's box (scale 1.5, 64 × 64), one row:
the crop; the visible incus (the mapped region rendered at the ground-truth pose ∩ the hand mask); the
true amodal silhouette (the region as rendered with the nerve and chorda as the only occluders); the
fold model's visibility and amodal planes (one pass, no TTA); and the crop with the truth's pixels that
the plane (> 0.5) misses in green, the plane's pixels outside the truth in red, both in yellow. Each
fold model was trained without the case (leave one case out).

    .venv/bin/python docs/probes/amodal_plane.py MODEL_PREFIX OUT.png
    # MODEL_PREFIX_<case>/coordmap.onnx, e.g. runs/fold → runs/fold_5997/coordmap.onnx
"""

import sys

import numpy as np
import onnxruntime as ort
from PIL import Image

from incusreg.data.atlas import atlas_map
from incusreg.data.cases import load_case
from incusreg.data.crop import CROP_SCALE
from incusreg.data.shared import cases_dir
from incusreg.synthesis.ground_truth import prepare_case, real_eval_crop, render_map

CASES = cases_dir()


def grey(a: np.ndarray) -> np.ndarray:
    return np.repeat((np.clip(a, 0, 1) * 255).astype(np.uint8)[..., None], 3, 2)


def row(case_name: str, prefix: str, cmap) -> np.ndarray:
    case = load_case(CASES / case_name, atlas_F=cmap.F)
    img, visible, _, _, win = real_eval_crop(prepare_case(case, cmap), cmap, 64, CROP_SCALE)
    region, _, _, _ = render_map(case.V, case.F, win.camera(case.K, 64), case.R, case.t, cmap, 64,
                                 extra=case.occluders)
    so = ort.SessionOptions()
    so.log_severity_level = 3  # the amodal switch's constant-folding warning
    sess = ort.InferenceSession(f"{prefix}_{case_name}/coordmap.onnx", so, providers=["CPUExecutionProvider"])
    x = ((img.astype(np.float32) / 255 - 0.5) / 0.5).transpose(2, 0, 1)[None]
    out = sess.run(["output"], {"image": x})[0][0]
    if out.shape[0] != 4:
        raise SystemExit(f"{prefix}_{case_name}/coordmap.onnx: no amodal plane (layout mask,mu,nu)")
    plane = out[3] > 0.5
    both = img.astype(float)
    both[region & ~plane] = [0, 255, 0]
    both[plane & ~region] = [255, 0, 0]
    both[plane & region] = both[plane & region] * 0.5 + np.array([255, 255, 0]) * 0.5
    iou = (plane & region).sum() / max(1, (plane | region).sum())
    print(f"{case_name}: amodal IoU {iou:.2f}; true region {region.sum()} px (visible {visible.sum()}), "
          f"plane {plane.sum()} px, missed {(region & ~plane).sum()}, spilled {(plane & ~region).sum()}")
    tiles = [img, grey(visible), grey(region), grey(out[0]), grey(out[3]), both.astype(np.uint8)]
    return np.concatenate([np.pad(t, ((2, 2), (2, 2), (0, 0)), constant_values=255) for t in tiles], 1)


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    cmap, _ = atlas_map()
    im = np.concatenate([row(c, sys.argv[1], cmap) for c in ("5997", "6088", "6742")], 0)
    Image.fromarray(im).resize((im.shape[1] * 3, im.shape[0] * 3), Image.NEAREST).save(sys.argv[2])


if __name__ == "__main__":
    main()
