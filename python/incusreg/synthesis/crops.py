"""Training samples of the coordinate-map network from prepared real cases (``ground_truth``):
dynamic-zoom crops, 2D augmentation carried exactly in 3D, 3D-aware re-rendering with randomised
appearance, occluders, and the appearance randomisation applied to every sample.

Every sample is generated from ``numpy.random.default_rng([seed, index])``, so a data set is a pure
function of (cases, map, config, seed) and can be generated in any order or in parallel.

Three sources (fractions in ``SynthConfig``):

* ``real``: a crop of a real frame. The in-plane rotation and flip are applied to the *camera*
  (``geometry.virtual_view``), so the label is rendered exactly for the crop instead of being warped
  (no label interpolation across the incus border), and the image is resampled through the same map.
* ``transfer``: the case's mesh re-rendered at a perturbed pose (tens of degrees out of plane,
  depth 400–950 mm), coloured with the frame's colours transferred onto the vertices seen in the
  ground-truth view; vertices the frame never saw get a procedural bone texture instead of a flat
  median colour, and everything is re-shaded under a random light.
* ``procedural``: the same re-rendering with an entirely procedural albedo (random bone-like hue,
  3D band-limited noise), so appearance cannot identify the patient and the net must read shape.

Occluders (the patient's facial nerve and chorda, rendered with the ossicles, and random tissue-like
blobs) hide parts of the incus; samples whose visible part is a sliver (< ``min_visible_frac`` of the
crop) are rejected and redrawn.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from incusreg.data import geometry
from incusreg.data.atlas import CoordMap
from incusreg.data.cases import Case
from incusreg.data.crop import CROP_SCALE, PAPER_WINDOW_PX, CropWindow, bbox_of_mask, sample_affine
from incusreg.synthesis.appearance import (
    band_noise,
    procedural_albedo,
    random_bone_colour,
    randomise_appearance,
    shade,
    tissue_texture,
)
from incusreg.synthesis.ground_truth import PreparedCase, render_map
from incusreg.synthesis.occluders import blob_field, random_blobs, random_wall


@dataclass
class SynthConfig:
    size: int = 64
    crop_scale: float = CROP_SCALE
    crop_mode: str = "zoom"  # zoom (dynamic zoom-in) | paper (fixed 640 px window = 64 px at 192×108)
    scale_jitter: float = 0.2  # crop side × exp(U(−j, j))
    centre_jitter: float = 0.08  # × crop side
    p_real: float = 0.4
    p_transfer: float = 0.3  # the rest is procedural
    max_tilt_deg: float = 40.0  # out-of-plane perturbation of the ground-truth pose
    max_roll_deg: float = 180.0  # roll about the optical axis of re-rendered views
    depth_mm: tuple[float, float] = (400.0, 950.0)
    min_visible_frac: float = 0.04
    p_blob: float = 0.6
    # re-rendered views: probability of a canal-wall-like occluder, a nearly straight edge across the
    # incus hiding most of it or a little (the blobs hide its border; 6742's wall hides 93 %)
    p_wall: float = 0.0
    p_mirror: float = 0.5
    appearance: str = "strong"  # strong | paper (jitter, blur, noise only) | none
    # re-rendered views: the patient's anatomy stretched along random axes by exp(U(−j, j)) (the
    # training cases are two or three incus shapes; an unseen patient's is a different one)
    shape_jitter: float = 0.0
    # a fourth target channel: the mapped region rendered at the true pose, tissue or not (the amodal
    # silhouette; docs/pose_refinement.md, "The amodal silhouette")
    amodal: bool = False
    # re-rendered views show the patient's own anatomy (``prepare_case(..., patient=)``) in place of
    # the training case's with this probability: the patient's CT is there before surgery (measured
    # with the held-out patient's meshes and no better, docs/results.md)
    p_patient: float = 0.0
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Sample:
    image: np.ndarray  # S×S×3 uint8
    mask: np.ndarray  # S×S bool, visible incus
    mu: np.ndarray  # S×S float32 (0 outside mask)
    nu: np.ndarray
    source: str
    case: str
    K: np.ndarray  # crop camera
    R: np.ndarray  # virtual pose (mirrored mesh when mirror)
    t: np.ndarray
    mirror: bool
    A: np.ndarray | None  # real crops: 3×3, crop pixel coords → original frame pixel coords
    # re-rendered views with shape jitter: (B, c), the mesh was X → B (X − c) + c before mirroring
    stretch: tuple[np.ndarray, np.ndarray] | None = None
    # S×S bool: the mapped region as rendered (with the nerve and chorda as occluders), including
    # what tissue hides in the image
    region: np.ndarray | None = None
    # re-rendered views of a patient's anatomy (``PreparedCase.patient``): its name; the vertices
    # rendered are that shape's, not the case's
    anatomy: str | None = None


def crop_window_for(bbox, cfg: SynthConfig, rng) -> CropWindow:
    x, y, w, h = bbox
    if cfg.crop_mode == "paper":
        s = PAPER_WINDOW_PX
    else:
        s = cfg.crop_scale * max(w, h) * np.exp(rng.uniform(-cfg.scale_jitter, cfg.scale_jitter))
    cx = x + w / 2 + rng.uniform(-cfg.centre_jitter, cfg.centre_jitter) * s
    cy = y + h / 2 + rng.uniform(-cfg.centre_jitter, cfg.centre_jitter) * s
    return CropWindow(cx - s / 2, cy - s / 2, s)


def _frame_patch(pc: PreparedCase, S: int, rng, avoid_incus: bool = True) -> np.ndarray:
    """A random rotated, scaled patch of the case's frame (float, S×S×3)."""
    fr = pc.case.frame
    H, W = fr.shape[:2]
    s = rng.uniform(60, 500)
    ang = rng.uniform(0, 2 * np.pi)
    cx, cy = pc.visible_px.mean(axis=0)
    for _ in range(10):
        px, py = rng.uniform(s, W - s), rng.uniform(s, H - s)
        if not avoid_incus or np.hypot(px - cx, py - cy) > s:
            break
    c, si = np.cos(ang) * s / S, np.sin(ang) * s / S
    A = np.array([[c, -si, px - (c - si) * S / 2], [si, c, py - (si + c) * S / 2]])
    return sample_affine(fr, A, S) / 255.0


def sample_real(pc: PreparedCase, cmap: CoordMap, cfg: SynthConfig, rng) -> Sample | None:
    case = pc.case
    S = cfg.size
    mirror = rng.random() < cfg.p_mirror
    theta = rng.uniform(-np.pi, np.pi)
    Rv, tv, D, H = geometry.virtual_view(case.K, case.R, case.t, mirror, theta)
    pts = pc.visible_px @ H[:2, :2].T + H[:2, 2]
    lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    win = crop_window_for((lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]), cfg, rng)
    Kc = win.camera(case.K, S)
    occ = [(Vo @ D, Fo) for Vo, Fo in case.occluders]
    region, mu, nu, _ = render_map(case.V @ D, case.F, Kc, Rv, tv, cmap, S, extra=occ)
    C = np.array([[win.s / S, 0, win.x0], [0, win.s / S, win.y0], [0, 0, 1.0]])
    A = np.linalg.inv(H) @ C  # crop pixel coords → original frame coords
    img = sample_affine(case.frame, A[:2], S) / 255.0
    hand = sample_affine(pc.hand_f, A[:2], S) > 0.5
    mask = region & hand
    if cfg.p_blob > 0 and rng.random() < cfg.p_blob * 0.5:
        bb = bbox_of_mask(mask)
        if bb is not None:
            mask, img = _apply_blobs(img, mask, bb, pc, rng, S)
    if mask.sum() < cfg.min_visible_frac * S * S * 0.5:
        return None
    img = randomise_appearance(img, rng, mask, cfg.appearance)
    return _finish(img, mask, mu, nu, "real", case.name, Kc, Rv, tv, mirror, A, region=region)


def _apply_blobs(img, mask, bb, pc, rng, S):
    """2D tissue blobs (in crop pixels) over the image; the mask loses the covered pixels."""
    blobs = random_blobs(rng, bb)
    jj, ii = np.mgrid[0:S, 0:S] + 0.5
    f = blob_field(ii, jj, blobs)[..., None]
    tex = tissue_texture(S, rng, _frame_patch(pc, S, rng))
    wider = [(b[0], b[1], b[2] * 1.3, b[3] * 1.3, b[4], b[5]) for b in blobs]
    shadow = 1 - rng.uniform(0, 0.5) * np.clip(blob_field(ii, jj, wider), 0, 1)[..., None]
    img = (img * shadow) * (1 - f) + tex * f
    return mask & (f[..., 0] < 0.5), img


def _finish(img, mask, mu, nu, source, name, K, R, t, mirror, A, stretch=None, region=None, anatomy=None):
    mu = np.where(mask, mu, 0).astype(np.float32)
    nu = np.where(mask, nu, 0).astype(np.float32)
    return Sample((np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8), mask, mu, nu, source, name, K, R, t, mirror, A,
                  stretch, region, anatomy)


def random_pose(case: Case, cfg: SynthConfig, rng):
    """A perturbation of the case's ground-truth pose about the ossicles' centroid: a random
    out-of-plane rotation of up to max_tilt_deg, any roll about the optical axis, depth in range."""
    c = case.V.mean(axis=0)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    ang = np.radians(cfg.max_tilt_deg) * np.sqrt(rng.uniform(0, 1))  # denser near the true pose
    roll = np.radians(cfg.max_roll_deg) * rng.uniform(-1, 1)
    Rs = geometry.rot_z(roll) @ geometry.rodrigues(axis * ang) @ case.R
    z = rng.uniform(*cfg.depth_mm)
    tc = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), z])
    return Rs, tc - Rs @ c


def random_stretch(rng, jitter: float) -> np.ndarray:
    """A 3×3 map ``Q diag(s) Qᵀ``: stretches by ``s_k = exp(U(−jitter, jitter))`` along random
    orthogonal axes Q (identity when jitter is 0)."""
    if jitter <= 0:
        return np.eye(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q @ np.diag(np.exp(rng.uniform(-jitter, jitter, 3))) @ q.T


def _frame_box(mask: np.ndarray, win: CropWindow, S: int):
    """The box (x, y, w, h) of a mask rendered through ``win`` at S × S, in frame pixels; None when
    the mask is empty."""
    bb = bbox_of_mask(mask)
    if bb is None:
        return None
    step = win.s / S
    u0, v0 = win.pixel_to_frame(np.array([bb[0]]), np.array([bb[1]]), S)
    return float(u0[0]) - 0.5 * step, float(v0[0]) - 0.5 * step, bb[2] * step, bb[3] * step


def sample_render(pc: PreparedCase, cmap: CoordMap, cfg: SynthConfig, rng, transfer: bool) -> Sample | None:
    case = pc.case
    S = cfg.size
    mirror = rng.random() < cfg.p_mirror
    D = geometry.MIRROR if mirror else np.eye(3)
    R0, t0 = random_pose(case, cfg, rng)
    Rv, tv = D @ R0 @ D, D @ t0
    # the patient's own anatomy in place of the case's (same CT frame and centroid, so the pose
    # applies unchanged); drawn only when there is one, so other runs keep their random stream
    shape = pc.patient if pc.patient is not None and rng.random() < cfg.p_patient else None
    V0, N0, occ0 = (shape.V, shape.normals, shape.occluders) if shape else (case.V, pc.normals, pc.occluders)
    # the anatomy stretched about the ossicles' centroid, the same for nerve and chorda (one CT);
    # (μ, ν) stay per vertex, so the labels follow the new shape
    A = random_stretch(rng, cfg.shape_jitter)
    c0 = V0.mean(axis=0)
    stretch = (lambda X: (X - c0) @ A.T + c0) if cfg.shape_jitter > 0 else (lambda X: X)
    V = stretch(V0) @ D
    normals = geometry.vertex_normals(stretch(V0), case.F) if cfg.shape_jitter > 0 else N0
    region_v = cmap.region
    uv, _ = geometry.project(case.K, Rv, tv, V[region_v])
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    side = 1.3 * max(hi - lo)
    win0 = CropWindow((lo[0] + hi[0]) / 2 - side / 2, (lo[1] + hi[1]) / 2 - side / 2, side)
    occ = [(stretch(Vo) @ D, Fo) for Vo, Fo, _ in occ0]
    region, _, _, _ = render_map(V, case.F, win0.camera(case.K, S), Rv, tv, cmap, S, extra=occ)
    blobs = []
    # the region's box in frame pixels, the blobs' and the wall's frame of reference (None: empty)
    box0 = _frame_box(region, win0, S)
    if rng.random() < cfg.p_blob and box0 is not None:
        blobs = random_blobs(rng, box0)
    # drawn only when asked, so that other runs keep their random stream
    if cfg.p_wall > 0 and rng.random() < cfg.p_wall and box0 is not None:
        blobs.append(random_wall(rng, box0))
    jj, ii = np.mgrid[0:S, 0:S]
    if blobs:
        fu, fv = win0.pixel_to_frame(ii, jj, S)
        region = region & (blob_field(fu, fv, blobs) < 0.5)
    bb_f = _frame_box(region, win0, S)
    if bb_f is None:
        return None
    win = crop_window_for(bb_f, cfg, rng)
    Kc = win.camera(case.K, S)
    albedo = pc.colours if transfer else procedural_albedo(V0, rng)
    latlon = np.stack([np.nan_to_num(cmap.lat, nan=-1.0), np.nan_to_num(cmap.lon, nan=-1.0)], 1)
    meshes = [(V, case.F, Rv, tv, np.concatenate([latlon, normals @ D, albedo], 1))]
    for Vo, Fo, No in occ0:
        if cfg.shape_jitter > 0:
            Vo = stretch(Vo)
            No = geometry.vertex_normals(Vo, Fo)
        col = np.clip(random_bone_colour(rng) * rng.uniform(0.6, 1.1) + rng.normal(0, 0.05, 3), 0, 1)
        alb = np.clip(col[None] * (1 + 0.2 * band_noise(Vo - Vo.mean(0), rng)[:, None]), 0, 1)
        meshes.append((Vo @ D, Fo, Rv, tv, np.concatenate([np.full((len(Vo), 2), -1.0), No @ D, alb], 1)))
    mesh_id, face_id, attrs, _ = geometry.render_scene(meshes, Kc, S)
    fg = mesh_id >= 0
    region = np.zeros((S, S), bool)
    oss = mesh_id == 0
    region[oss] = cmap.face_in_region[face_id[oss]]
    normals_cam = attrs[..., 2:5] @ Rv.T
    shaded = shade(attrs[..., 5:8], normals_cam, rng)
    bg = tissue_texture(S, rng, _frame_patch(pc, S, rng))
    if rng.random() < 0.5:  # the surgical cavity is darker around the bone
        bg = bg * rng.uniform(0.3, 0.9)
    img = np.where(fg[..., None], shaded, bg)
    amodal = region
    mask = region
    if blobs:
        fu, fv = win.pixel_to_frame(ii, jj, S)
        f = blob_field(fu, fv, blobs)[..., None]
        tex = tissue_texture(S, rng, _frame_patch(pc, S, rng))
        img = img * (1 - f) + tex * f
        mask = mask & (f[..., 0] < 0.5)
    if mask.sum() < cfg.min_visible_frac * S * S:
        return None  # a sliver: too few pixels for dense correspondences
    img = randomise_appearance(img, rng, mask, cfg.appearance)
    return _finish(img, mask, attrs[..., 0], attrs[..., 1], "transfer" if transfer else "procedural",
                   case.name, Kc, Rv, tv, mirror, None, (A, c0) if cfg.shape_jitter > 0 else None, amodal,
                   shape.name if shape else None)


def make_sample(prepared: list[PreparedCase], cmap: CoordMap, cfg: SynthConfig, index: int,
                max_tries: int = 20) -> Sample:
    rng = np.random.default_rng([cfg.seed, index])
    for _ in range(max_tries):
        pc = prepared[rng.integers(len(prepared))]
        r = rng.random()
        if r < cfg.p_real:
            s = sample_real(pc, cmap, cfg, rng)
        else:
            s = sample_render(pc, cmap, cfg, rng, transfer=r < cfg.p_real + cfg.p_transfer)
        if s is not None:
            return s
    raise RuntimeError(f"no usable sample in {max_tries} tries (sample {index}): every draw showed too little "
                       f"visible incus (under {cfg.min_visible_frac:.0%} of the {cfg.size}×{cfg.size} crop, half "
                       f"that for "
                       f"real crops; crop scale "
                       f"{cfg.crop_scale}: a larger scale shrinks the incus in the crop); is the visible incus empty?")


def generate(prepared, cmap, cfg: SynthConfig, n: int, start: int = 0, progress=None):
    """n samples as arrays: images N×S×S×3 uint8, targets N×C×S×S float16 (mask, μ, ν, and the amodal
    region when ``cfg.amodal``)."""
    S = cfg.size
    imgs = np.zeros((n, S, S, 3), np.uint8)
    tgts = np.zeros((n, 4 if cfg.amodal else 3, S, S), np.float16)
    for k in range(n):
        s = make_sample(prepared, cmap, cfg, start + k)
        imgs[k] = s.image
        tgts[k, 0] = s.mask
        tgts[k, 1] = s.mu
        tgts[k, 2] = s.nu
        if cfg.amodal:
            tgts[k, 3] = s.region
        if progress is not None:
            progress(k + 1)
    return imgs, tgts
