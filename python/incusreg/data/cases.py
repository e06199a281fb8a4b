"""Loading a real case folder (frame, meshes, ground-truth pose, hand mask) with clear errors.

A case folder holds ``frame.png``, ``ossicles.obj``, ``gt_cam_T_obj.txt``, ``hand_mask.png`` and
optionally ``facial_nerve.obj`` / ``chorda.obj`` (occluders for synthesis); the intrinsics come from
``camera.json`` in the folder or in one of its two parents (the shared data keeps one for all cases).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from incusreg._incusreg import load_mesh
from incusreg.data.atlas import CoordMap, atlas_map

REQUIRED = ("frame.png", "ossicles.obj", "gt_cam_T_obj.txt", "hand_mask.png")
ATLAS_VERTICES = 2454
ATLAS_TRIANGLES = 4908


class CaseError(ValueError):
    """A case folder that cannot be used; the message names the case and the file."""


@dataclass
class Case:
    name: str
    path: Path
    frame: np.ndarray  # H×W×3 uint8 RGB
    hand_mask: np.ndarray  # H×W bool
    V: np.ndarray  # ossicles vertices, mm, object frame
    F: np.ndarray  # triangles
    K: np.ndarray  # 3×3
    R: np.ndarray  # 3×3, X_cam = R X_obj + t
    t: np.ndarray  # 3, mm
    occluders: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (V, F) of nerve, chorda

    @property
    def size(self) -> tuple[int, int]:
        return self.frame.shape[1], self.frame.shape[0]


def _err(case: str, file: Path | str, problem: str, kind: str = "case") -> CaseError:
    return CaseError(f"{kind} {case}: {file}: {problem}")


def read_pose_txt(path: Path, case: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        rows = [ln.split("#")[0].split() for ln in path.read_text().splitlines()]
        M = np.array([[float(x) for x in r] for r in rows if r], dtype=np.float64)
    except (OSError, ValueError) as e:
        raise _err(case, path, f"cannot read a 4x4 pose matrix ({e})") from None
    if M.shape != (4, 4):
        raise _err(case, path, f"expected a 4x4 matrix, found shape {M.shape}")
    R, t = M[:3, :3], M[:3, 3]
    if not np.all(np.isfinite(M)) or abs(np.linalg.det(R) - 1) > 1e-3 or np.abs(R.T @ R - np.eye(3)).max() > 1e-3:
        raise _err(case, path, "the 3x3 block is not a rotation")
    return R, t


def find_camera(case_dir: Path) -> Path | None:
    for d in (case_dir, case_dir.parent, case_dir.parent.parent):
        if (d / "camera.json").is_file():
            return d / "camera.json"
    return None


def read_camera(path: Path, case: str) -> tuple[np.ndarray, tuple[int, int]]:
    try:
        cam = json.loads(path.read_text())
        K = np.array(cam["K"], dtype=np.float64)
        size = tuple(int(x) for x in cam["image_size_wh"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise _err(case, path, f"cannot read intrinsics K and image_size_wh ({e})") from None
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise _err(case, path, "K is not a valid 3x3 intrinsics matrix")
    return K, size


def read_image(path: Path, case: str, mode: str) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert(mode))
    except OSError as e:
        raise _err(case, path, f"cannot read the image ({e})") from None


def read_mesh(path: Path, case: str, kind: str = "case") -> tuple[np.ndarray, np.ndarray]:
    try:
        V, F = load_mesh(str(path))
    except Exception as e:  # the binding raises ValueError/OSError naming the problem
        raise _err(case, path, f"cannot load the mesh ({e})", kind) from None
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


def load_case(case_dir: str | Path, atlas_F: np.ndarray | None = None, with_occluders: bool = True) -> Case:
    """Load and validate one case folder. ``atlas_F``: the atlas triangle list the ossicles mesh must
    match (same vertex order and triangles), so that the per-vertex coordinate map applies."""
    d = Path(case_dir)
    name = d.name
    if not d.is_dir():
        raise CaseError(f"case {name}: {d}: not a directory")
    for f in REQUIRED:
        if not (d / f).is_file():
            raise _err(name, d / f, "missing (a case folder needs " + ", ".join(REQUIRED) + ")")
    cam = find_camera(d)
    if cam is None:
        raise _err(name, d / "camera.json", "missing (looked in the case folder and its two parents)")
    K, (W, H) = read_camera(cam, name)
    frame = read_image(d / "frame.png", name, "RGB")
    if frame.shape[:2] != (H, W):
        raise _err(name, d / "frame.png", f"is {frame.shape[1]}x{frame.shape[0]}, but {cam} says {W}x{H}")
    mask = read_image(d / "hand_mask.png", name, "L")
    if mask.shape != frame.shape[:2]:
        raise _err(name, d / "hand_mask.png", f"is {mask.shape[1]}x{mask.shape[0]}, the frame is {W}x{H}")
    hand = mask > 127
    if not hand.any():
        raise _err(name, d / "hand_mask.png", "is empty (no pixel > 127): no visible incus to learn from")
    R, t = read_pose_txt(d / "gt_cam_T_obj.txt", name)
    if t[2] <= 0:
        raise _err(name, d / "gt_cam_T_obj.txt", f"the object is behind the camera (t_z = {t[2]:.3g} mm)")
    V, F = _read_ossicles(d, name, atlas_F)
    occ = _read_occluders(d, name) if with_occluders else []
    return Case(name, d, frame, hand, V, F, K, R, t, occ)


def _read_ossicles(d: Path, name: str, atlas_F: np.ndarray | None, kind: str = "case") -> tuple[np.ndarray, np.ndarray]:
    V, F = read_mesh(d / "ossicles.obj", name, kind)
    if atlas_F is not None and (F.shape != np.asarray(atlas_F).shape or not np.array_equal(F, atlas_F)):
        raise _err(
            name,
            d / "ossicles.obj",
            f"not in atlas correspondence ({len(V)} vertices / {len(F)} triangles; the atlas has "
            f"{np.asarray(atlas_F).max() + 1} / {len(atlas_F)} with one shared triangle list)",
            kind,
        )
    return V, F


def _read_occluders(d: Path, name: str, kind: str = "case") -> list[tuple[np.ndarray, np.ndarray]]:
    return [read_mesh(d / f, name, kind) for f in ("facial_nerve.obj", "chorda.obj") if (d / f).is_file()]


@dataclass
class Anatomy:
    """A patient's CT meshes without a frame: the ossicles (in atlas correspondence) and the facial
    nerve and chorda where present. What ``incusreg pose`` is given for a patient, and all that
    patient-specific training (``train --patient``) reads of them."""

    name: str
    path: Path
    V: np.ndarray
    F: np.ndarray
    occluders: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


def load_anatomy(folder: str | Path, atlas_F: np.ndarray | None = None) -> Anatomy:
    """``ossicles.obj`` (required) and ``facial_nerve.obj`` / ``chorda.obj`` (optional) of a folder.
    Nothing else in it is read: a case folder may be given without its frame, mask or pose being
    used."""
    d = Path(folder)
    name = d.name
    if not d.is_dir():
        raise CaseError(f"patient {name}: {d}: not a directory")
    if not (d / "ossicles.obj").is_file():
        raise _err(name, d / "ossicles.obj", "missing (the patient's ossicles mesh, in atlas correspondence)",
                   "patient")
    V, F = _read_ossicles(d, name, atlas_F, "patient")
    return Anatomy(name, d, V, F, _read_occluders(d, name, "patient"))


def load_inputs(case_dirs, map_path: Path | None) -> tuple[CoordMap, list[Case]]:
    """The atlas map (``map_path``, a map-mesh JSON, or the project's atlas map) and the validated
    cases, each in atlas correspondence with the map."""
    if map_path is not None:
        first = load_case(case_dirs[0], with_occluders=False)
        cmap = CoordMap.from_json(map_path, first.F)
    else:
        cmap, _ = atlas_map()
    cases = [load_case(d, atlas_F=cmap.F) for d in case_dirs]
    return cmap, cases
