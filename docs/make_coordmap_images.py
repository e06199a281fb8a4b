"""Render the geodesic coordinate map as vertex colours (R = latitude mu, G = longitude nu) on case
5997, in its microscope view, for docs/coordinate_map.md and the README.

The map is computed once on the authors' atlas (`coordmap/ossiclesCoordinateMapping_v2.json`) with
`incusreg map-mesh` and applied to the case's mesh through the shared vertex order. A small z-buffer
rasteriser in numpy + PIL (perspective with the case's K and ground-truth pose) draws it.

    .venv/bin/python docs/make_coordmap_images.py [--bin target/release/incusreg]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from incusreg.data.shared import data_root

REPO = Path(__file__).resolve().parents[1]
DATA = data_root()
CASE = "5997"


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    v, f = [], []
    for line in path.read_text().splitlines():
        w = line.split()
        if w and w[0] == "v":
            v.append([float(x) for x in w[1:4]])
        elif w and w[0] == "f":
            f.append([int(x.split("/")[0]) - 1 for x in w[1:4]])
    return np.asarray(v), np.asarray(f)


def run_map(binary: str, obj: Path, out: Path, *extra: str) -> dict:
    subprocess.run([binary, "map-mesh", str(obj), "--north", "2315", "--south", "1084", "-o", str(out), *extra],
                   check=True, capture_output=True, text=True)
    return json.loads(out.read_text())


def colours(m: dict) -> np.ndarray:
    lat = np.asarray([np.nan if x is None else x for x in m["latitude"]])
    lon = np.asarray([np.nan if x is None else x for x in m["longitude"]])
    c = np.stack([lat, lon, np.zeros_like(lat)], axis=1)
    c[np.isnan(lat)] = 0.55
    return c


def render(v_cam: np.ndarray, f: np.ndarray, col: np.ndarray, k: np.ndarray, box, scale: float):
    """Z-buffered triangles with interpolated vertex colours and two-sided Lambert shading."""
    (u0, v0), (w, h) = box
    uv = (v_cam[:, :2] / v_cam[:, 2:3]) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
    px = (uv - [u0, v0]) * scale
    img = np.ones((h, w, 3))
    depth = np.full((h, w), np.inf)
    n = np.cross(v_cam[f[:, 1]] - v_cam[f[:, 0]], v_cam[f[:, 2]] - v_cam[f[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    view = -v_cam[f].mean(axis=1)
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    shade = 0.35 + 0.65 * np.abs(np.einsum("ij,ij->i", n, view))
    for t, tri in enumerate(f):
        p = px[tri]
        lo = np.floor(p.min(axis=0)).astype(int)
        hi = np.ceil(p.max(axis=0)).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w - 1, h - 1])
        if np.any(hi < lo):
            continue
        xs, ys = np.meshgrid(np.arange(lo[0], hi[0] + 1) + 0.5, np.arange(lo[1], hi[1] + 1) + 0.5)
        a, b, c = p
        den = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
        if abs(den) < 1e-12:
            continue
        l0 = ((b[1] - c[1]) * (xs - c[0]) + (c[0] - b[0]) * (ys - c[1])) / den
        l1 = ((c[1] - a[1]) * (xs - c[0]) + (a[0] - c[0]) * (ys - c[1])) / den
        l2 = 1 - l0 - l1
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        if not inside.any():
            continue
        z = l0 * v_cam[tri[0], 2] + l1 * v_cam[tri[1], 2] + l2 * v_cam[tri[2], 2]
        iy, ix = np.nonzero(inside)
        gy, gx = iy + lo[1], ix + lo[0]
        zz = z[iy, ix]
        closer = zz < depth[gy, gx]
        gy, gx, iy, ix, zz = gy[closer], gx[closer], iy[closer], ix[closer], zz[closer]
        depth[gy, gx] = zz
        cc = (l0[iy, ix, None] * col[tri[0]] + l1[iy, ix, None] * col[tri[1]] + l2[iy, ix, None] * col[tri[2]])
        img[gy, gx] = cc * shade[t]
    return (np.clip(img, 0, 1) * 255).astype(np.uint8), np.isfinite(depth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "incusreg"))
    args = ap.parse_args()
    atlas = json.loads((DATA / "coordmap" / "ossiclesCoordinateMapping_v2.json").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        obj = tmp / "atlas.obj"
        obj.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in atlas["verts"])
                       + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in atlas["faces"]))
        patch = tmp / "patch.txt"
        patch.write_text("\n".join(str(i) for i, x in enumerate(atlas["latitude"]) if x >= 0))
        whole = run_map(args.bin, obj, tmp / "whole.json")
        region = run_map(args.bin, obj, tmp / "patch.json", "--region", str(patch))
    v, f = read_obj(DATA / "cases" / CASE / "ossicles.obj")
    pose = np.loadtxt(DATA / "cases" / CASE / "gt_cam_T_obj.txt", comments="#")
    k = np.asarray(json.loads((DATA / "camera.json").read_text())["K"])
    v_cam = v @ pose[:3, :3].T + pose[:3, 3]
    uv = (v_cam[:, :2] / v_cam[:, 2:3]) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
    pad = 30
    u0, v0 = np.floor(uv.min(axis=0)) - pad
    size = (np.ceil(uv.max(axis=0)) + pad - [u0, v0]).astype(int)
    frame = np.asarray(Image.open(DATA / "cases" / CASE / "frame.png").convert("RGB"))
    x0, y0 = int(max(u0, 0)), int(max(v0, 0))
    crop = frame[y0:y0 + size[1], x0:x0 + size[0]]
    out = REPO / "docs" / "images"
    out.mkdir(parents=True, exist_ok=True)
    for name, m in (("whole", whole), ("patch", region)):
        img, mask = render(v_cam, f, colours(m), k, ((x0, y0), (crop.shape[1], crop.shape[0])), 1.0)
        blend = crop.copy()
        blend[mask] = (0.75 * img[mask] + 0.25 * crop[mask]).astype(np.uint8)
        pair = Image.fromarray(np.concatenate([img, blend], axis=1))
        # Half size keeps the repository small (the frame is 1920 x 1080).
        pair = pair.resize((pair.width // 2, pair.height // 2), Image.LANCZOS)
        pair.save(out / f"coordmap_{CASE}_{name}.png", optimize=True)
    print("wrote", *(out / f"coordmap_{CASE}_{n}.png" for n in ("whole", "patch")))


if __name__ == "__main__":
    main()
