"""Ground truth of a real case for synthesis and evaluation: the coordinate map rendered at the
ground-truth pose, the visible incus (that render ∩ the hand mask), the colours transferred from the
frame onto the mesh, and a patient's anatomy placed in the case's CT frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from incusreg._incusreg import mesh_side
from incusreg.data import geometry
from incusreg.data.atlas import CoordMap
from incusreg.data.cases import Anatomy, Case
from incusreg.data.crop import PAPER_WINDOW_PX, CropWindow, bbox_of_mask, sample_bilinear
from incusreg.synthesis.appearance import procedural_albedo


@dataclass
class PreparedCase:
    """Per-case data computed once: the map rendered at the ground-truth pose and the transfer
    texture."""

    case: Case
    visible_px: np.ndarray  # N×2 frame pixel centres of the visible incus (render ∩ hand mask)
    gt_visible: np.ndarray | None  # H×W bool, full frame
    normals: np.ndarray
    colours: np.ndarray  # per-vertex RGB in [0, 1], transferred where seen, procedural elsewhere
    seen: np.ndarray  # per-vertex bool
    occluders: list = field(default_factory=list)  # (V, F, normals)
    hand_f: np.ndarray | None = None  # the hand mask as float32 (sampled bilinearly, > 0.5 inside)
    patient: Shape | None = None  # the patient's anatomy placed in this case's CT frame


@dataclass
class Shape:
    """Anatomy to re-render a case's views with: ossicles vertices (atlas triangles), their normals and
    the occluders (V, F, normals), all in the case's CT frame."""

    name: str
    V: np.ndarray
    normals: np.ndarray
    occluders: list


def place_anatomy(anatomy: Anatomy, case: Case) -> Shape:
    """A patient's anatomy in a training case's CT frame, so that the case's ground-truth pose views it
    as it views the case: mirrored through x when the two are different ears (``incusreg.mesh_side``,
    the sign of the enclosed volume), then the rigid motion that best maps its ossicles onto the case's,
    vertex to vertex (Kabsch; both meshes are in atlas correspondence). No scaling: the patient's size is its own."""
    S = geometry.MIRROR if mesh_side(anatomy.V, anatomy.F) != mesh_side(case.V, case.F) else np.eye(3)
    P = anatomy.V @ S
    pc, qc = P.mean(axis=0), case.V.mean(axis=0)
    U, _, Wt = np.linalg.svd((P - pc).T @ (case.V - qc))
    d = np.sign(np.linalg.det(Wt.T @ U.T))
    Rk = Wt.T @ np.diag([1.0, 1.0, d]) @ U.T

    def move(X):
        return (X @ S - pc) @ Rk.T + qc

    V = move(anatomy.V)
    occ = []
    for Vo, Fo in anatomy.occluders:
        Vm = move(Vo)
        occ.append((Vm, Fo, geometry.vertex_normals(Vm, Fo)))
    return Shape(anatomy.name, V, geometry.vertex_normals(V, case.F), occ)


def render_map(V, F, K, R, t, cmap: CoordMap, size, extra=()):
    """Render the ossicles (+ extra occluder meshes) and return (region mask, μ, ν, mesh_id, attrs)."""
    lat = np.nan_to_num(cmap.lat, nan=-1.0)
    lon = np.nan_to_num(cmap.lon, nan=-1.0)
    meshes = [(V, F, R, t, np.stack([lat, lon], axis=1))]
    for Vo, Fo in extra:
        meshes.append((Vo, Fo, R, t, np.full((len(Vo), 2), -1.0)))
    mesh_id, face_id, attrs, _ = geometry.render_scene(meshes, K, size)
    in_region = np.zeros(mesh_id.shape, bool)
    oss = mesh_id == 0
    in_region[oss] = cmap.face_in_region[face_id[oss]]
    return in_region, attrs[..., 0], attrs[..., 1], mesh_id


def ground_truth_full(case: Case, cmap: CoordMap, margin: int = 16):
    """The visible incus of a case at full resolution: the region rendered at the GT pose ∩ the hand
    mask. Rendered only inside the hand mask's box (plus a margin) through a crop camera."""
    bb = bbox_of_mask(case.hand_mask)
    x, y, w, h = bb
    side = int(max(w, h)) + 2 * margin
    x0, y0 = int(x + w / 2 - side / 2), int(y + h / 2 - side / 2)
    win = CropWindow(float(x0), float(y0), float(side))
    region, mu, nu, _ = render_map(case.V, case.F, win.camera(case.K, side), case.R, case.t, cmap, side,
                                   extra=case.occluders)
    full = np.zeros(case.hand_mask.shape, bool)
    mu_full = np.full(case.hand_mask.shape, np.nan, np.float32)
    nu_full = np.full(case.hand_mask.shape, np.nan, np.float32)
    H, W = full.shape
    ys, xs = np.nonzero(region)
    fx, fy = xs + x0, ys + y0
    ok = (fx >= 0) & (fx < W) & (fy >= 0) & (fy < H)
    full[fy[ok], fx[ok]] = True
    mu_full[fy[ok], fx[ok]] = mu[ys[ok], xs[ok]]
    nu_full[fy[ok], fx[ok]] = nu[ys[ok], xs[ok]]
    vis = full & case.hand_mask
    return vis, mu_full, nu_full


def prepare_case(case: Case, cmap: CoordMap, seed: int = 0, patient: Anatomy | None = None) -> PreparedCase:
    """Per-case data for synthesis; with ``patient``, that anatomy placed in the case's CT frame for
    re-rendered views (``SynthConfig.p_patient``), wearing the case's transferred colours."""
    vis, _, _ = ground_truth_full(case, cmap)
    if vis.sum() == 0:
        raise ValueError(f"case {case.name}: {case.path / 'hand_mask.png'}: no hand-mask pixel lies on the mapped "
                         "region")
    ys, xs = np.nonzero(vis)
    normals = geometry.vertex_normals(case.V, case.F)
    # colour transfer: vertices whose projection falls in the visible incus and that are the front
    # surface there (their depth matches the rendered depth at that pixel)
    uv, z = geometry.project(case.K, case.R, case.t, case.V)
    bb = bbox_of_mask(vis)
    side = int(max(bb[2], bb[3])) + 8
    win = CropWindow(bb[0] + bb[2] / 2 - side / 2, bb[1] + bb[3] / 2 - side / 2, float(side))
    _, _, _, depth = geometry.render_scene([(case.V, case.F, case.R, case.t, None)], win.camera(case.K, side), side)
    ci, cj = win.frame_to_pixel(uv[:, 0], uv[:, 1], side)
    ii, jj = np.floor(ci).astype(int), np.floor(cj).astype(int)
    inside = (ii >= 0) & (ii < side) & (jj >= 0) & (jj < side)
    seen = np.zeros(len(case.V), bool)
    d = np.full(len(case.V), np.inf)
    d[inside] = depth[jj[inside], ii[inside]]
    H, W = vis.shape
    fu, fv = np.clip(uv[:, 0].astype(int), 0, W - 1), np.clip(uv[:, 1].astype(int), 0, H - 1)
    seen = inside & np.isfinite(d) & (np.abs(z - d) < 0.15) & vis[fv, fu]
    frame01 = case.frame.astype(np.float64) / 255
    colours = np.zeros((len(case.V), 3))
    if seen.any():
        colours[seen] = sample_bilinear(frame01, uv[seen, 0], uv[seen, 1])
        base = np.median(colours[seen], axis=0)
    else:
        base = np.median(frame01[vis], axis=0)
    rng = np.random.default_rng([seed, 7919])
    colours[~seen] = procedural_albedo(case.V, rng, base=base)[~seen]
    occ = [(Vo, Fo, geometry.vertex_normals(Vo, Fo)) for Vo, Fo in case.occluders]
    return PreparedCase(case, np.stack([xs + 0.5, ys + 0.5], axis=1), vis, normals, colours, seen, occ,
                        case.hand_mask.astype(np.float32),
                        place_anatomy(patient, case) if patient is not None else None)


def real_eval_crop(pc: PreparedCase, cmap: CoordMap, size: int, crop_scale: float, crop_mode: str = "zoom"):
    """The evaluation crop of a real case: the contract's crop from the hand-mask box (a perfect
    locator), no augmentation. Returns (image uint8, mask, μ, ν, window)."""
    case = pc.case
    if crop_mode == "paper":
        bb = bbox_of_mask(pc.gt_visible)
        cx, cy = bb[0] + bb[2] / 2, bb[1] + bb[3] / 2
        win = CropWindow(cx - PAPER_WINDOW_PX / 2, cy - PAPER_WINDOW_PX / 2, PAPER_WINDOW_PX)
    else:
        win = CropWindow.from_bbox(bbox_of_mask(pc.gt_visible), crop_scale)
    region, mu, nu, _ = render_map(case.V, case.F, win.camera(case.K, size), case.R, case.t, cmap, size,
                                   extra=case.occluders)
    j, i = np.mgrid[0:size, 0:size]
    u, v = win.pixel_to_frame(i, j, size)
    hand = sample_bilinear(case.hand_mask.astype(np.float64), u, v) > 0.5
    img = sample_bilinear(case.frame, u, v)
    mask = region & hand
    return (img + 0.5).clip(0, 255).astype(np.uint8), mask, np.where(mask, mu, 0), np.where(mask, nu, 0), win
