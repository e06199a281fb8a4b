"""Training-data synthesis for the coordinate-map network: ground truth per real case, dynamic-zoom
crops, 2D augmentation carried exactly in 3D, 3D-aware re-rendering with randomised appearance,
occluders, and the appearance randomisation applied to every sample.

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

from dataclasses import asdict, dataclass, field

import numpy as np

from incusreg import geometry, mesh_side
from incusreg.atlas import CoordMap
from incusreg.cases import Anatomy, Case
from incusreg.crop import CropWindow, bbox_of_mask, sample_affine, sample_bilinear


@dataclass
class SynthConfig:
    size: int = 64
    crop_scale: float = 1.5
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


PAPER_WINDOW_PX = 640.0  # 64 px in the paper's 192×108 downscaled frame = 640 px at 1920×1080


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
    the sign of the enclosed volume), then the rigid motion that best maps its ossicles onto the case's, vertex to vertex
    (Kabsch; both meshes are in atlas correspondence). No scaling: the patient's size is its own."""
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


# --- ground truth ------------------------------------------------------------------------------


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
        raise ValueError(f"case {case.name}: {case.path / 'hand_mask.png'}: no hand-mask pixel lies on the mapped region")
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
                        case.hand_mask.astype(np.float32), place_anatomy(patient, case) if patient is not None else None)


# --- appearance ---------------------------------------------------------------------------------


def band_noise(X: np.ndarray, rng, n: int = 12, fmin: float = 0.2, fmax: float = 3.0) -> np.ndarray:
    """Smooth random field on points X (N×d): a sum of random plane waves with frequencies between
    fmin and fmax cycles per unit, normalised to roughly unit amplitude."""
    d = X.shape[1]
    dirs = rng.normal(size=(n, d))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    freq = np.exp(rng.uniform(np.log(fmin), np.log(fmax), n))
    amp = 1 / np.sqrt(freq)
    phase = rng.uniform(0, 2 * np.pi, n)
    f = np.sin(2 * np.pi * (X @ (dirs * freq[:, None]).T) + phase) @ amp
    return f / (np.sqrt((amp**2).sum() / 2) + 1e-9)


def random_bone_colour(rng) -> np.ndarray:
    """A pale yellow / ivory / pink / grey colour (HSV sampled), RGB in [0, 1]."""
    import colorsys

    h = rng.uniform(0.0, 0.17) if rng.random() < 0.85 else rng.uniform(0.85, 1.0)
    s = rng.uniform(0.05, 0.55)
    v = rng.uniform(0.45, 1.0)
    return np.array(colorsys.hsv_to_rgb(h, s, v))


def procedural_albedo(V: np.ndarray, rng, base: np.ndarray | None = None) -> np.ndarray:
    """Per-vertex albedo: a base colour modulated by 3D noise at a few scales (mm), plus tinted
    patches (blood, wet tissue remnants)."""
    base = random_bone_colour(rng) if base is None else np.asarray(base, float)
    X = V - V.mean(axis=0)
    lum = 1 + rng.uniform(0.05, 0.35) * band_noise(X, rng, fmin=0.1, fmax=1.5)
    tint = random_bone_colour(rng) * rng.uniform(0.5, 1.0)
    w = np.clip(band_noise(X, rng, n=8, fmin=0.1, fmax=0.8) * rng.uniform(0.2, 0.8) - rng.uniform(0.0, 0.4), 0, 1)
    col = base[None] * lum[:, None] * (1 - w[:, None]) + tint[None] * w[:, None]
    if rng.random() < 0.4:  # reddish stains
        red = np.clip(band_noise(X, rng, n=6, fmin=0.3, fmax=1.5) - 0.8, 0, 1)[:, None]
        col = col * (1 - red) + np.array([0.55, 0.12, 0.1]) * red
    return np.clip(col, 0, 1)


def tissue_texture(S: int, rng, frame_patch: np.ndarray | None) -> np.ndarray:
    """A background / occluder texture: a (recoloured) patch of a real frame, or procedural tissue."""
    if frame_patch is not None and rng.random() < 0.6:
        tex = frame_patch
    else:
        j, i = np.mgrid[0:S, 0:S] / S
        P = np.stack([i.ravel(), j.ravel()], axis=1)
        base = np.array([rng.uniform(0.35, 0.85), rng.uniform(0.05, 0.35), rng.uniform(0.05, 0.3)])
        if rng.random() < 0.3:
            base = random_bone_colour(rng) * rng.uniform(0.4, 0.9)
        n1 = band_noise(P, rng, fmin=0.5, fmax=6).reshape(S, S)
        n2 = band_noise(P, rng, fmin=2, fmax=12).reshape(S, S)
        tex = base[None, None] * (1 + 0.25 * n1[..., None]) + 0.06 * n2[..., None]
        if rng.random() < 0.5:  # dark cavities
            dark = np.clip(band_noise(P, rng, n=6, fmin=0.5, fmax=3).reshape(S, S) - 0.6, 0, 1)
            tex = tex * (1 - 0.8 * dark[..., None])
    return np.clip(tex, 0, 1)


def blob_field(u: np.ndarray, v: np.ndarray, blobs) -> np.ndarray:
    """Occluder blobs evaluated at frame coordinates: soft union of anisotropic Gaussians, > 0.5
    inside. ``blobs``: list of (cx, cy, a, b, angle, sharpness)."""
    f = np.zeros(np.shape(u))
    for cx, cy, a, b, ang, sharp in blobs:
        c, s = np.cos(ang), np.sin(ang)
        du, dv = u - cx, v - cy
        x = (c * du + s * dv) / a
        y = (-s * du + c * dv) / b
        f = np.maximum(f, 1 / (1 + np.exp(np.clip(sharp * (x * x + y * y - 1), -50, 50))))
    return f


def random_blobs(rng, bbox, n_max: int = 3):
    """Blobs centred on the border region of the visible box, so that they hide part of the incus
    the way the canal wall and soft tissue do in surgery."""
    x, y, w, h = bbox
    r = max(w, h) / 2
    cx0, cy0 = x + w / 2, y + h / 2
    blobs = []
    for _ in range(rng.integers(1, n_max + 1)):
        ang = rng.uniform(0, 2 * np.pi)
        dist = rng.uniform(0.6, 1.5) * r
        a = rng.uniform(0.3, 1.0) * r
        b = a * rng.uniform(0.3, 1.0)
        blobs.append((cx0 + dist * np.cos(ang), cy0 + dist * np.sin(ang), a, b, rng.uniform(0, np.pi), rng.uniform(4, 20)))
    return blobs


def random_wall(rng, bbox):
    """One occluder like the canal wall: the edge of a disc five times the region's size, so nearly
    straight across it, passing between 1.0 of the region's radius beyond its centre (most of it
    hidden) and 0.4 short of it; in the blob format of ``blob_field`` (a sharp edge)."""
    x, y, w, h = bbox
    r = max(w, h) / 2
    ang = rng.uniform(0, 2 * np.pi)
    a = 5 * r
    d = a + rng.uniform(-1.0, 0.4) * r
    return (x + w / 2 + d * np.cos(ang), y + h / 2 + d * np.sin(ang), a, a * rng.uniform(0.8, 1.0),
            rng.uniform(0, np.pi), rng.uniform(40, 150))


def shade(albedo, normals_cam, rng):
    """Two-sided Lambert + Blinn–Phong under a light near the microscope's optical axis (coaxial
    illumination), with ambient; albedo H×W×3, normals H×W×3 (camera frame, unnormalised)."""
    n = normals_cam / np.maximum(np.linalg.norm(normals_cam, axis=-1, keepdims=True), 1e-9)
    n = np.where(n[..., 2:3] > 0, -n, n)  # face the camera (which looks along +z)
    tilt = np.radians(rng.uniform(0, 35))
    az = rng.uniform(0, 2 * np.pi)
    light = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), -np.cos(tilt)])
    view = np.array([0.0, 0.0, -1.0])
    half = (light + view) / np.linalg.norm(light + view)
    ndl = np.clip(n @ light, 0, 1)
    ndh = np.clip(n @ half, 0, 1)
    ka = rng.uniform(0.15, 0.45)
    kd = rng.uniform(0.5, 1.0)
    ks = rng.uniform(0.0, 0.6)
    p = rng.uniform(8, 80)
    spec = ks * ndh**p
    return np.clip(albedo * (ka + kd * ndl[..., None]) + spec[..., None], 0, 1.2)


def randomise_appearance(img: np.ndarray, rng, mask: np.ndarray | None, mode: str = "strong") -> np.ndarray:
    """Colour and sensor randomisation of a float image in [0, 1] (S×S×3)."""
    import cv2

    if mode == "none":
        return img
    x = img.astype(np.float32)
    if mode == "strong":
        M = np.eye(3) + rng.normal(0, 0.05, (3, 3))  # channel mixing: white balance / camera response
        x = x @ M.T.astype(np.float32)
        x = x * rng.uniform(0.8, 1.2, 3).astype(np.float32)
        gray = x.mean(axis=-1, keepdims=True)
        x = gray + (x - gray) * rng.uniform(0.4, 1.6)  # saturation
        x = np.clip(x, 0, None) ** rng.uniform(0.6, 1.6)  # gamma
        if rng.random() < 0.3:  # random monotone tone curve per channel, near the identity
            for c in range(3):
                xs = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
                ys = np.clip(xs + rng.uniform(-0.12, 0.12, 5) * np.array([0, 1, 1, 1, 0]), 0, 1)
                ys = np.maximum.accumulate(ys)
                x[..., c] = np.interp(np.clip(x[..., c], 0, 1), xs, ys)
    mean = x.mean()
    x = (x - mean) * rng.uniform(0.6, 1.4) + mean * rng.uniform(0.7, 1.3)  # contrast, brightness
    if mode == "strong" and mask is not None and mask.any() and rng.random() < 0.5:
        # specular highlights: small bright spots on the bone (wet surface under coaxial light)
        ys, xs = np.nonzero(mask)
        Hh, Ww = img.shape[:2]
        jj, ii = np.mgrid[0:Hh, 0:Ww]
        for _ in range(rng.integers(1, 4)):
            k = rng.integers(len(xs))
            r = rng.uniform(0.5, 0.05 * max(Hh, Ww) + 1)
            spot = np.exp(-((ii - xs[k]) ** 2 + (jj - ys[k]) ** 2) / (2 * r * r))
            x = x + rng.uniform(0.3, 1.0) * spot[..., None].astype(np.float32)
    if rng.random() < 0.5:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.3))
    x = x + rng.normal(0, rng.uniform(0, 0.04), x.shape).astype(np.float32)
    return np.clip(x, 0, 1)


# --- sampling -----------------------------------------------------------------------------------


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
    shadow = 1 - rng.uniform(0, 0.5) * np.clip(blob_field(ii, jj, [(b[0], b[1], b[2] * 1.3, b[3] * 1.3, b[4], b[5]) for b in blobs]), 0, 1)[..., None]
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
    meshes = [(V, case.F, Rv, tv, np.concatenate([np.stack([np.nan_to_num(cmap.lat, nan=-1.0), np.nan_to_num(cmap.lon, nan=-1.0)], 1), normals @ D, albedo], 1))]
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


def make_sample(prepared: list[PreparedCase], cmap: CoordMap, cfg: SynthConfig, index: int, max_tries: int = 20) -> Sample:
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
                       f"visible incus (under {cfg.min_visible_frac:.0%} of the {cfg.size}×{cfg.size} crop, half that for "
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
    region, mu, nu, _ = render_map(case.V, case.F, win.camera(case.K, size), case.R, case.t, cmap, size, extra=case.occluders)
    j, i = np.mgrid[0:size, 0:size]
    u, v = win.pixel_to_frame(i, j, size)
    hand = sample_bilinear(case.hand_mask.astype(np.float64), u, v) > 0.5
    img = sample_bilinear(case.frame, u, v)
    mask = region & hand
    return (img + 0.5).clip(0, 255).astype(np.uint8), mask, np.where(mask, mu, 0), np.where(mask, nu, 0), win
