"""(μ, ν) → 3D point on a patient's mesh: the inverse of the coordinate map, for evaluation in Python.

The map is a bijection of the region (a topological disk) onto part of [0, 1]²; a predicted (μ, ν) is
located in the triangle of the region whose (μ, ν) image contains it, and its barycentric coordinates
there give the 3D point (the same piecewise-linear inverse the Rust pipeline uses).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class MapDecoder:
    def __init__(self, lat: np.ndarray, lon: np.ndarray, F: np.ndarray, k: int = 12):
        ok = np.isfinite(lat) & np.isfinite(lon)
        self.F = np.asarray(F)[ok[F].all(axis=1)]
        uv = np.stack([lat, lon], axis=1)
        self.tri_uv = uv[self.F]  # T×3×2
        self.tree = cKDTree(self.tri_uv.mean(axis=1))
        self.k = min(k, len(self.F))

    def locate(self, mu: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(triangle index into self.F, barycentric N×3, distance outside the triangle in map units)."""
        q = np.stack([np.asarray(mu, float), np.asarray(nu, float)], axis=1)
        _, cand = self.tree.query(q, k=self.k)
        cand = cand.reshape(len(q), -1)
        tri = self.tri_uv[cand]  # N×k×3×2
        a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
        v0, v1, v2 = b - a, c - a, q[:, None, :] - a
        d00 = (v0 * v0).sum(-1)
        d01 = (v0 * v1).sum(-1)
        d11 = (v1 * v1).sum(-1)
        d20 = (v2 * v0).sum(-1)
        d21 = (v2 * v1).sum(-1)
        den = d00 * d11 - d01 * d01
        den = np.where(np.abs(den) < 1e-18, 1e-18, den)
        w1 = (d11 * d20 - d01 * d21) / den
        w2 = (d00 * d21 - d01 * d20) / den
        w0 = 1 - w1 - w2
        bary = np.stack([w0, w1, w2], axis=-1)
        outside = -np.minimum(bary.min(-1), 0.0)  # 0 inside the triangle
        best = outside.argmin(axis=1)
        rows = np.arange(len(q))
        bary = np.clip(bary[rows, best], 0, None)
        bary /= bary.sum(1, keepdims=True)
        return cand[rows, best], bary, outside[rows, best]

    def points(self, V: np.ndarray, mu: np.ndarray, nu: np.ndarray, max_outside: float = 0.05):
        """3D points on mesh V for each (μ, ν), and a validity flag (inside the map's image)."""
        t, bary, out = self.locate(mu, nu)
        P = (np.asarray(V)[self.F[t]] * bary[..., None]).sum(axis=1)
        return P, out <= max_outside
