"""Appearance of synthetic samples: procedural bone albedo and tissue textures, shading under the
microscope's near-coaxial light, and the colour / sensor randomisation applied to every sample."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np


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
