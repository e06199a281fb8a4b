"""Occluders drawn over the incus in 2D: tissue-like blobs and a canal-wall-like edge, evaluated at
frame coordinates (> 0.5 inside)."""

from __future__ import annotations

import numpy as np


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
        blobs.append((cx0 + dist * np.cos(ang), cy0 + dist * np.sin(ang), a, b, rng.uniform(0, np.pi),
                      rng.uniform(4, 20)))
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
