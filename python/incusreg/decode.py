"""(μ, ν) → 3D point on a patient's mesh: the inverse of the coordinate map, for evaluation in Python.

The map is a bijection of the region (a topological disk) onto part of [0, 1]²; a predicted (μ, ν) is
located in the triangle of the region whose (μ, ν) image contains it, and its barycentric coordinates
there give the 3D point. The work is the Rust pipeline's own index (`incusreg.map_to_points`), so
Python evaluation and `incusreg pose` decode identically.
"""

from __future__ import annotations

import numpy as np

from incusreg import _incusreg


class MapDecoder:
    def __init__(self, lat: np.ndarray, lon: np.ndarray, F: np.ndarray, north: int, south: int):
        self.lat = np.asarray(lat, float)
        self.lon = np.asarray(lon, float)
        self.F = np.asarray(F)
        self.north, self.south = int(north), int(south)

    def points(self, V: np.ndarray, mu: np.ndarray, nu: np.ndarray, max_outside: float = 0.05):
        """3D points on mesh V for each (μ, ν), and a validity flag (inside the map's image, or within
        `max_outside` of it in map units)."""
        return _incusreg.map_to_points(
            V, self.F, self.lat, self.lon, self.north, self.south,
            np.asarray(mu, float).ravel(), np.asarray(nu, float).ravel(), tolerance=max_outside,
        )
