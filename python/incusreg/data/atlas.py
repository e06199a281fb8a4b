"""The atlas coordinate map: poles, region, per-vertex (μ, ν), its identity hash, the map file.

Poles 2315 (north, μ = 0) and 1084 (south, μ = 1) and the region (the 721 vertices with latitude ≥ 0
in the authors' ``ossiclesCoordinateMapping_v2.json``: the incus body and short process) follow the
authors' v2 patch; (μ, ν) themselves come from the project's fast-marching map
(``incusreg.coordinate_map``), computed on the atlas geometry of that file. Every patient mesh shares
the atlas vertex order, so the per-vertex map applies to each of them unchanged.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from incusreg._incusreg import coordinate_map, map_to_points
from incusreg.data import shared

NORTH = 2315
SOUTH = 1084
V2_NAME = "ossiclesCoordinateMapping_v2.json"
# How far outside the map's image, in map units, a (μ, ν) still decodes (Rust:
# EstimatorOptions::default().uv_tolerance, the `uv_tolerance` of incusreg.Estimator).
UV_TOLERANCE = 0.01
# The atlas map the shipped models were trained on, in the map-mesh JSON format.
SHIPPED_MAP = shared.REPO / "models" / "atlas_map.json"


@dataclass
class CoordMap:
    north: int
    south: int
    lat: np.ndarray  # per vertex, NaN outside the region
    lon: np.ndarray
    F: np.ndarray  # the triangle list the map belongs to
    source: str = ""  # where the map came from (a file, or the authors' v2 map it was computed on)

    @property
    def region(self) -> np.ndarray:
        return np.flatnonzero(np.isfinite(self.lat) & np.isfinite(self.lon))

    @property
    def face_in_region(self) -> np.ndarray:
        ok = np.isfinite(self.lat) & np.isfinite(self.lon)
        return ok[self.F].all(axis=1)

    @property
    def id(self) -> str:
        return coordmap_id(self.F, self.north, self.south, self.region)

    def points(self, V: np.ndarray, mu: np.ndarray, nu: np.ndarray, tolerance: float = UV_TOLERANCE):
        """The inverse of the map on a patient's mesh ``V`` (atlas triangles): the 3D point of each
        (μ, ν) and whether it lies in the map's image (or within ``tolerance`` of it). The work is
        the pipeline's own index (``incusreg.map_to_points``), so Python and ``incusreg pose``
        decode identically."""
        return map_to_points(
            V, self.F, self.lat, self.lon, self.north, self.south,
            np.asarray(mu, float).ravel(), np.asarray(nu, float).ravel(), tolerance=tolerance,
        )

    def to_json(self, path: Path, meridian: np.ndarray | None = None) -> None:
        """The `map-mesh` JSON format (docs/model_contract.md)."""
        def vals(a):
            return [None if not np.isfinite(x) else round(float(x), 7) for x in a]

        doc = {
            "north": int(self.north),
            "south": int(self.south),
            "latitude": vals(self.lat),
            "longitude": vals(self.lon),
            "meridian": [] if meridian is None else np.asarray(meridian, dtype=float).round(6).tolist(),
        }
        Path(path).write_text(json.dumps(doc, allow_nan=False))

    @staticmethod
    def from_json(path: Path, F: np.ndarray) -> "CoordMap":
        doc = json.loads(Path(path).read_text())
        lat = np.array([np.nan if x is None else x for x in doc["latitude"]], dtype=np.float64)
        lon = np.array([np.nan if x is None else x for x in doc["longitude"]], dtype=np.float64)
        if len(lat) != np.asarray(F).max() + 1:
            raise ValueError(f"{path}: {len(lat)} map entries but the mesh has {np.asarray(F).max() + 1} vertices")
        return CoordMap(int(doc["north"]), int(doc["south"]), lat, lon, np.asarray(F, dtype=np.int64), str(path))


def coordmap_id(F: np.ndarray, north: int, south: int, region: np.ndarray) -> str:
    """FNV-1a 64-bit over north, south, |region|, sorted region, |F|, F (all u32 little-endian), per
    docs/model_contract.md; the Rust side (``incusreg.coordmap_id``) implements the same bytes."""
    region = np.sort(np.asarray(region, dtype=np.uint32))
    F = np.asarray(F, dtype=np.uint32)
    buf = struct.pack("<III", north, south, len(region)) + region.astype("<u4").tobytes()
    buf += struct.pack("<I", len(F)) + F.astype("<u4").tobytes()
    return f"{fnv1a64(buf):016x}"


def fnv1a64(buf: bytes) -> int:
    """FNV-1a, 64 bit (Fowler, Noll, Vo): per byte, xor then multiply by the prime, modulo 2^64."""
    h = 0xCBF29CE484222325
    for b in buf:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def find_v2(data_root: Path | None = None) -> Path:
    cands = []
    if data_root is not None:
        cands += [Path(data_root) / "coordmap" / V2_NAME, Path(data_root) / V2_NAME]
    cands.append(shared.data_root() / "coordmap" / V2_NAME)
    for c in cands:
        if c.is_file():
            return c
    raise FileNotFoundError(f"{V2_NAME} not found (looked at {', '.join(map(str, cands))})")


def load_v2(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(atlas V, F, latitude, longitude) of the authors' v2 map; -1 marks vertices outside the patch."""
    d = json.loads(Path(path).read_text())
    return (
        np.asarray(d["verts"], dtype=np.float64),
        np.asarray(d["faces"], dtype=np.int64),
        np.asarray(d["latitude"], dtype=np.float64),
        np.asarray(d["longitude"], dtype=np.float64),
    )


def atlas_map(v2_path: Path | None = None) -> tuple[CoordMap, np.ndarray]:
    """The project's atlas map on the v2 region; returns (map, atlas vertices)."""
    v2 = v2_path or find_v2()
    V, F, lat2, _ = load_v2(v2)
    region = np.flatnonzero(lat2 >= 0)
    lat, lon = coordinate_map(V, F, NORTH, SOUTH, region=region)
    cmap = CoordMap(NORTH, SOUTH, np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64), F,
                    f"computed on {v2}")
    return cmap, V


def v2_beside(case_dirs) -> Path | None:
    """The authors' v2 map beside the case folders (``CASE/../../coordmap/``, the shared data's
    layout: ``ossicles/cases/5997`` → ``ossicles/coordmap/``), where one exists."""
    for d in case_dirs:
        # lexically (os.path.abspath): a case folder linked elsewhere is looked for where it is named
        c = Path(os.path.abspath(d)).parent.parent / "coordmap" / V2_NAME
        if c.is_file():
            return c
    return None

