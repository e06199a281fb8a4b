"""Thin adapters over the Rust bindings (rendering) plus small pose helpers used by synthesis.

All rasterisation is the Rust renderer's (``incusreg.render`` / ``incusreg.render_scene``); this module
only packs per-vertex attributes and unpacks the buffers into the shapes synthesis uses.
"""

from __future__ import annotations

import numpy as np

from incusreg import _incusreg


def rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector w (axis·angle, radians)."""
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = np.asarray(w, float) / th
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * Kx @ Kx


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


MIRROR = np.diag([-1.0, 1.0, 1.0])


def virtual_view(K: np.ndarray, R: np.ndarray, t: np.ndarray, mirror: bool, theta: float):
    """An image-plane rotation by ``theta`` about the principal point, then an optional horizontal
    flip about it, expressed exactly in 3D: the camera rolls about its optical axis (Rz), and a flip
    X → D X (D = diag(−1, 1, 1)) of the scene is the mirrored mesh V·D seen with the proper rotation
    D·Rz·R·D (D R D is a rotation, D R is not). Returns (R_v, t_v, D or I, H) where H (3×3, affine)
    maps original-frame pixels to virtual-frame pixels: H = K·D·Rz·K⁻¹."""
    D = MIRROR if mirror else np.eye(3)
    Rz = rot_z(theta)
    Rv = D @ Rz @ R @ D
    tv = D @ Rz @ t
    H = K @ D @ Rz @ np.linalg.inv(K)
    H[2] = (0.0, 0.0, 1.0)  # exact: the third rows of K, D and Rz are all e3
    return Rv, tv, D, H


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (orientation follows the file's winding, which is not consistent
    across files, so shading uses them two-sided)."""
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n = np.zeros_like(V)
    for k in range(3):
        np.add.at(n, F[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def project(K: np.ndarray, R: np.ndarray, t: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N×2, continuous, OpenCV u = fx x/z + cx) and depths of object points X."""
    Xc = X @ R.T + t
    uv = Xc[:, :2] / Xc[:, 2:3] * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
    uv[:, 0] += K[0, 1] * Xc[:, 1] / Xc[:, 2]
    return uv, Xc[:, 2]


def render_scene(meshes, K: np.ndarray, size: int | tuple[int, int]):
    """Render [(V, F, R, t, attrs N×k)] at size (S or (W, H)) with the Rust rasteriser.
    Returns (mesh_id H×W int, −1 background; face_id H×W int; attrs H×W×k float; depth H×W)."""
    wh = (size, size) if np.isscalar(size) else tuple(size)
    out = _incusreg.render_scene(
        meshes=[(np.ascontiguousarray(V, np.float64), np.ascontiguousarray(F, np.int64), np.asarray(R, np.float64),
                 np.asarray(t, np.float64), None if a is None else np.ascontiguousarray(a, np.float64))
                for V, F, R, t, a in meshes],
        K=np.asarray(K, np.float64),
        size=wh,
    )
    mesh_id = np.asarray(out["mesh_id"]).astype(np.int64)
    face_id = np.asarray(out["face_id"]).astype(np.int64)
    attrs = out.get("attributes")
    attrs = None if attrs is None else np.asarray(attrs, dtype=np.float64)
    depth = np.asarray(out["depth"], dtype=np.float64)
    fg = np.asarray(out["mask"]).astype(bool) if "mask" in out else mesh_id >= 0
    mesh_id = np.where(fg, mesh_id, -1)
    face_id = np.where(fg, face_id, -1)
    return mesh_id, face_id, attrs, depth
