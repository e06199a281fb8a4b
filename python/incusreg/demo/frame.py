"""The built-in demo frame of `incusreg demo`: one synthetic microscope frame of the ossicles phantom
(``python -m incusreg.demo_frame``). ``write_demo`` writes models/phantom_demo_frame.png (or .jpg when
the PNG would be large) and models/phantom_demo.json with the true pose (BOP convention:
x_cam = R x_obj + t, mm), the camera and the seed.

The frame is rendered exactly like the phantom locator's training frames
(``incusreg.demo.phantom.locator_data``), but at the full 1920×1080 of K_DEMO: a random view within the
phantom's training range (tilt ≤ 40°, roll ≤ 30°, 400–950 mm, never mirrored), procedural bone albedo
with shading over procedural tissue, then the "strong" colour / sensor randomisation. Deterministic for
the seed. Its random stream, default_rng([seed, 2026, 5]), is distinct from those of the phantom's
training samples (default_rng([seed, 77, k]) for the locator frames, the SynthConfig seed for the
crops), so the demo frame is not a training frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from incusreg.data import geometry
from incusreg.data.camera import FRAME_WH
from incusreg.demo.phantom import K_DEMO, phantom_case, phantom_map, prepare_phantom
from incusreg.synthesis.appearance import procedural_albedo, randomise_appearance, shade, tissue_texture
from incusreg.synthesis.crops import SynthConfig, random_pose

PNG_LIMIT = 1_500_000  # bytes; above this the frame is saved as a quality-95 JPEG (the binary embeds it)


def render_demo(seed: int, max_tilt_deg: float = 40.0, max_roll_deg: float = 30.0):
    """(frame H×W×3 uint8, R, t, visible-region pixel count, its tight bbox [x, y, w, h]) for the seed."""
    V, F, cmap = phantom_map()
    # the phantom models were trained with seed 0: the same background texture and albedo family
    case = phantom_case(V, F, 0)
    pc = prepare_phantom(case, cmap, 0)
    rng = np.random.default_rng([seed, 2026, 5])
    cfg = SynthConfig(max_tilt_deg=max_tilt_deg, max_roll_deg=max_roll_deg)
    R, t = random_pose(pc.case, cfg, rng)
    W, H = FRAME_WH
    lat = np.nan_to_num(cmap.lat, nan=-1.0)
    attrs = np.concatenate([lat[:, None], pc.normals, procedural_albedo(pc.case.V, rng)], 1)
    mesh_id, face_id, a, _ = geometry.render_scene([(pc.case.V, pc.case.F, R, t, attrs)], K_DEMO, (W, H))
    fg = mesh_id >= 0
    region = np.zeros((H, W), bool)
    region[fg] = cmap.face_in_region[face_id[fg]]
    img = np.where(fg[..., None], shade(a[..., 4:7], a[..., 1:4] @ R.T, rng),
                   tissue_texture(max(W, H), rng, None)[:H, :W])
    frame = (randomise_appearance(img, rng, region, "strong") * 255 + 0.5).astype(np.uint8)
    ys, xs = np.nonzero(region)
    bbox = None
    if len(xs):
        bbox = [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]
    return frame, R, t, int(region.sum()), bbox


def write_demo(out: Path, seed: int) -> Path:
    frame, R, t, visible, bbox = render_demo(seed)
    out.mkdir(parents=True, exist_ok=True)
    bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
    ok, png = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert ok, "PNG encoding failed"
    stale = [out / "phantom_demo_frame.png", out / "phantom_demo_frame.jpg"]
    for p in stale:
        p.unlink(missing_ok=True)
    if len(png) <= PNG_LIMIT:
        path = out / "phantom_demo_frame.png"
        path.write_bytes(png.tobytes())
    else:
        ok, jpg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok, "JPEG encoding failed"
        path = out / "phantom_demo_frame.jpg"
        path.write_bytes(jpg.tobytes())
    W, H = FRAME_WH
    truth = {
        "frame": path.name,
        "seed": seed,
        "cam_R_m2c": [float(x) for x in R.reshape(-1)],
        "cam_t_m2c": [float(x) for x in t],
        "camera": {"fx": K_DEMO[0, 0], "fy": K_DEMO[1, 1], "cx": K_DEMO[0, 2], "cy": K_DEMO[1, 2], "width": W,
                   "height": H},
        "visible_region_pixels": visible,
        # tight pixel-edge bbox of the visible mapped region (the contract's bbox convention)
        "region_bbox": bbox,
        "note": "synthetic frame of the procedural ossicles phantom (python -m incusreg.demo_frame); "
        "pose in the BOP convention x_cam = R x_obj + t, mm",
    }
    (out / "phantom_demo.json").write_text(json.dumps(truth, indent=1, allow_nan=False) + "\n")
    return path
