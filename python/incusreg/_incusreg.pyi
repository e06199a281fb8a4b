"""Type stubs of the compiled extension ``incusreg._incusreg``."""

import os

import numpy as np
import numpy.typing as npt

__version__: str

# --- mesh ---
def load_mesh(path: str | os.PathLike[str]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Read a mesh (.obj, .ply, .stl, .vtk or .mesh, by extension, any case) as (V (n, 3) float64,
    F (m, 3) int64), vertices in the file's order and units (mm). Raises FileNotFoundError /
    OSError when the file cannot be read and ValueError when its content is invalid; the message
    names the file."""

def save_mesh(
    path: str | os.PathLike[str],
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    colors: npt.ArrayLike | None = None,
) -> None:
    """Write (V, F) as .obj or .ply (binary little-endian, with per-vertex colours (n, 3) in
    0..=255 when given). Raises ValueError on invalid arrays, OSError when writing fails."""

def ossicles_phantom() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """The procedural ossicles phantom: one closed, manifold, genus-0 surface of ossicle size (mm)."""

def mesh_summary(V: npt.ArrayLike, F: npt.ArrayLike) -> dict[str, object]:
    """What `incusreg mesh-info` reports for (V, F): vertices, triangles, edges, components, genus,
    boundary_loops, closed, manifold, orientable, bbox_min_mm / bbox_max_mm, obtuse_fraction,
    degenerate_triangles, ..."""

# --- geodesic ---
def geodesic_distance(
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    sources: int | npt.ArrayLike | None = None,
    *,
    triangles: npt.ArrayLike | None = None,
    barycentric: npt.ArrayLike | None = None,
) -> npt.NDArray[np.float64]:
    """Geodesic distance (fast marching, Kimmel & Sethian 1998 with the obtuse-angle unfolding)
    from the source vertices (an int or a sequence) and/or points inside triangles (`triangles`
    (m,) with `barycentric` (m, 3)) to every vertex: float64 (n,), inf where unreachable. Any
    numeric dtypes in. Raises ValueError on bad input. The GIL is released while computing."""

class GeodesicSolver:
    """A fast-marching solver prepared once for a mesh (`GeodesicSolver(V, F)`), for many solves:
    `solver.distance(sources, *, triangles=None, barycentric=None)` as `geodesic_distance`."""

    def __init__(self, V: npt.ArrayLike, F: npt.ArrayLike) -> None: ...
    @property
    def num_vertices(self) -> int:
        """The number of vertices of the prepared mesh."""
        ...
    def distance(
        self,
        sources: int | npt.ArrayLike | None = None,
        *,
        triangles: npt.ArrayLike | None = None,
        barycentric: npt.ArrayLike | None = None,
    ) -> npt.NDArray[np.float64]:
        """As `geodesic_distance`, on the prepared mesh; the GIL is released while solving."""

def coordinate_map(
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    north: int | None = None,
    south: int | None = None,
    region: npt.ArrayLike | None = None,
    *,
    disk: tuple[int, float] | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The geodesic coordinate map (latitude mu, longitude nu), float64 (n,) each, NaN where
    undefined. mu = d_north / (d_north + d_south); nu = dl / (dl + dr) to the left/right sides
    of the prime meridian (or, on a region with a boundary, to the two boundary arcs between the
    points nearest the poles). Poles default to the ends of the geodesic diameter; `region` is a
    sequence of vertex indices, `disk=(centre, radius_mm)` a geodesic disk. Raises ValueError on
    bad input (see docs/coordinate_map.md). The GIL is released while computing."""

# --- fit ---

def fit_atlas(
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    template: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    side: str = "auto",
    scale: float = 1.0,
) -> tuple[npt.NDArray[np.float64], dict[str, object]]:
    """Fit the atlas-topology template to a patient's ossicles segmentation (V (n, 3) mm, F (m, 3),
    any topology, CT frame), as `incusreg fit-atlas`: returns (V_atlas (2454, 3) float64 — the
    template's vertex order, so its triangles are `atlas_template()[1]` — in the patient's CT
    frame, report: dict with the keys of `fit-atlas --report`: surface_distance_mm, stretch,
    alignment (side, scale), verdict, timings_ms, ...). `template`: (V, F) of an atlas-topology
    mesh instead of the built-in mean shape; `side`: "right", "left" or "auto"; `scale`
    multiplies V to reach millimetres. Raises ValueError for an unusable segmentation (open,
    non-manifold, metres, a single bone, empty) and RuntimeError for a fit refused by its checks."""

def atlas_template() -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """The built-in atlas-topology template (V (2454, 3) mm, F int64): the mean shape of the three
    shared cases, a right ear; F is the triangles of every mesh `fit_atlas` returns."""

# --- pnp ---

def solve_pnp(
    object_points: npt.ArrayLike,
    image_points: npt.ArrayLike,
    K: npt.ArrayLike,
    ransac: bool = True,
    threshold_px: float = 8.0,
    confidence: float = 0.999,
    max_iterations: int = 1000,
    seed: int = 0,
    loss: str = "squared",
    loss_scale_px: float | None = None,
    sample_size: int = 6,
    disambiguate_mirror: bool = True,
) -> dict[str, object]:
    """Pose ``X_cam = R X_obj + t`` (mm) from (n, 3) object points and (n, 2) pixel coordinates.

    EPnP (Lepetit et al. 2009) then Levenberg-Marquardt on SO(3) x R^3; with ``ransac`` inside
    RANSAC (MSAC scoring, adaptive iterations, LO, seeded PCG64). The mirrored pose of the
    near-orthographic microscope is refined too and the lower cost kept. ``loss`` ("squared",
    "huber", "cauchy"; scale ``loss_scale_px``, default threshold/2) applies to the final fit.
    The GIL is released while solving.

    Returns a dict, its keys those of a pose everywhere (``Estimator.estimate``, ``incusreg pose``'s
    JSON): ``cam_R_m2c`` (3, 3) float64, ``cam_t_m2c`` (3,) float64 (mm), ``inliers`` (their
    count), ``inlier_mask`` (n,) bool, ``inlier_ratio``, ``reprojection_rmse_px`` (over the
    inliers), ``std_rot_deg``, ``std_t_mm`` (3,), ``std_centroid_mm`` (3,), ``iterations``
    (RANSAC hypotheses, 0 without RANSAC), ``lm_iterations``, ``mirror_chosen``. Any numeric
    dtypes in. Raises ValueError on bad input (naming the argument) or when no pose is found."""

def pose_errors(
    R: npt.ArrayLike,
    t: npt.ArrayLike,
    R_gt: npt.ArrayLike,
    t_gt: npt.ArrayLike,
    points: npt.ArrayLike | None = None,
    K: npt.ArrayLike | None = None,
) -> dict[str, object]:
    """Errors of (R, t) against (R_gt, t_gt), the keys of ``incusreg eval``'s ``pose_errors``
    (docs/model_contract.md, "Outputs"): ``rotation_deg``; at the centroid of ``points`` (the
    origin without them) the signed camera-frame errors ``dx_mm``, ``dy_mm``, ``dz_mm`` and
    ``dz_percent`` (of the true depth), ``translation_norm_mm``; ``raw_translation_norm_mm``
    = |t - t_gt|; with ``points`` ``add_mm``, ``adds_mm``, ``mssd_mm`` (else None), with ``points``
    and ``K`` also ``mspd_px``; and ``centroid`` (3,). Raises ValueError on bad input."""

# --- render ---

def render(
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    K: npt.ArrayLike,
    R: npt.ArrayLike,
    t: npt.ArrayLike,
    size: tuple[int, int],
    attributes: npt.ArrayLike | None = None,
    roi: tuple[int, int, int, int] | None = None,
) -> dict[str, object]:
    """Render one mesh `(V, F)` at pose `(R, t)` (X_cam = R X + t, mm) with intrinsics `K` into an
    image of `size = (width, height)`, or into the window `roi = (x, y, w, h)` of it.

    Returns a dict of arrays over the window: `mask` (bool), `depth` (float32 camera z, 0 outside),
    `face_id` (int32, −1 outside), `barycentric` (float32 (h, w, 3), perspective-correct),
    `attributes` (float32 (h, w, c) interpolated from per-vertex `attributes` of shape (n,) or
    (n, c), NaN outside; None without attributes) and `roi`."""

def render_scene(
    meshes: list[tuple[npt.ArrayLike, npt.ArrayLike, npt.ArrayLike, npt.ArrayLike, npt.ArrayLike | None]],
    K: npt.ArrayLike,
    size: tuple[int, int],
    roi: tuple[int, int, int, int] | None = None,
) -> dict[str, object]:
    """Render several meshes, z-buffered against each other: `meshes` is a list of tuples
    `(V, F, R, t, attributes_or_None)`; attributes, where given, must have the same channel count
    (pixels of meshes without them are NaN). Returns the dict of `render` plus `mesh_id` (int32,
    index into `meshes`, −1 outside)."""

# --- infer ---

def map_to_points(
    V: npt.ArrayLike,
    F: npt.ArrayLike,
    lat: npt.ArrayLike,
    lon: npt.ArrayLike,
    north: int,
    south: int,
    mu: npt.ArrayLike,
    nu: npt.ArrayLike,
    tolerance: float = 0.01,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """The inverse of a per-vertex (μ, ν) map: each (μ, ν) located in the mapped triangle whose
    (μ, ν) image contains it (snapped onto the nearest within `tolerance`), and its barycentric point
    on the mesh `V`. The same index the pipeline uses (`incusreg_infer::UvInverter`). Returns the
    points (n, 3) and a validity flag per query (False: outside the map's image)."""
    ...


class Estimator:
    """The frame → pose estimator: the coordinate-map network, the locator (loaded on first use) and
    the atlas map, loaded once and reused.

    `model` / `locator` / `map`: paths overriding the built-in coordinate-map network, locator
    network and atlas map; `threads`: ONNX Runtime threads per operator. The other options are
    those of `incusreg pose` (`--mask-threshold` is `mask_threshold`; `incusreg pose --help`
    says what each does), with the same defaults: `tta`: average the coordinate-map network
    over the 8 rotations and flips of the crop; `refine`: "off", "fast" or "thorough"
    render-and-compare selection among pose hypotheses (the result then has a `hypothesis`
    entry), or "region": "fast", then the frame's own colours along the mesh's contour (the
    result then has a `region_term` entry too); `prior`: "model" (the viewing prior in the model's metadata) or "off";
    `locate_candidates`: without a mask or bbox, how many of the locator's blobs may be tried,
    most confident first, until the coordinate-map network sees an incus in the crop;
    `mask_is_silhouette`: with a `mask`, take it as the visible incus instead of only
    restricting the network's pixels to it; `visible_silhouette`: with a model that predicts
    the amodal silhouette (the incus hidden by tissue or not), compare the render with its
    visibility instead. Tuning: `silhouette_weight` (the refinement's contour term; 0 refines
    on (μ, ν) alone), `prior_weight`, `refine_top`, `rendered_beyond_weight`,
    `mask_threshold`, `uv_tolerance`. ValueError names an option out of its range."""

    def __init__(
        self,
        model: str | None = None,
        locator: str | None = None,
        map: str | None = None,
        threads: int | None = None,
        mask_threshold: float = 0.5,
        uv_tolerance: float = 0.01,
        tta: bool = False,
        refine: str = "off",
        prior: str = "model",
        locate_candidates: int = 3,
        silhouette_weight: float = 1.0,
        mask_is_silhouette: bool = False,
        visible_silhouette: bool = False,
        prior_weight: float = 0.05,
        refine_top: int = 1,
        rendered_beyond_weight: float = 1.0,
    ) -> None: ...
    def estimate(
        self,
        frame: npt.ArrayLike,
        V: npt.ArrayLike,
        F: npt.ArrayLike,
        K: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        bbox: tuple[float, float, float, float] | None = None,
        depth_mm: float | None = None,
        depth_sigma: float = 0.1,
    ) -> dict:
        """Estimate the incus pose in `frame` ((H, W, 3) RGB, values 0–255: uint8, or any integer or
        float dtype, rounded) for the patient mesh (V, F) and camera matrix K (any numeric dtype).
        `mask` ((H, W): bool, True = incus; any numeric dtype of only 0 and 1, 1 = incus; other
        numeric values read as the CLI reads a mask PNG, > 127 = incus) or `bbox` (x, y, w, h)
        replace the locator, not both; an empty mask is a ValueError. A wrong shape or dtype is a
        ValueError / TypeError naming the argument.
        Returns the fields of `incusreg pose`'s JSON entry (docs/output.md: `found`, `cam_R_m2c`,
        `cam_t_m2c`, `cam_T_obj`, `inliers`, `correspondences`, `visible_pixels`,
        `reprojection_rmse_px`, `std_rot_deg`, `std_t_mm`, `std_centroid_mm`, `mirror_chosen`,
        `trusted` and `trust` (the trust decision and its reasons), `locator`, `hypothesis`,
        `timings_ms`, or `reason`), plus
        `image_points` / `object_points` (the 2D–3D correspondences, (n, 2) and (n, 3)) and
        `inlier_mask` (n,). `depth_mm`: with refinement, the measured distance of the ossicles from
        the camera (e.g. the microscope's focus distance), known to ±`depth_sigma` (a fraction);
        ValueError without refinement."""
        ...
    def run_coordmap(self, x: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Run the coordinate-map network on a normalised (N, 3, S, S) batch (any numeric dtype, run as
        float32); returns
        (N, C, S, S): visibility, μ, ν, and the amodal silhouette when the model has one."""
        ...
    @property
    def metadata(self) -> dict:
        """The coordinate-map model's `incusreg.*` metadata as a dict."""
    @property
    def pipeline(self) -> dict:
        """The pipeline's settings as `incusreg pose` reports them (its JSON's `pipeline`)."""


class Tracker:
    """Follows the incus through a video, one frame per `update`, with the decisions of
    `incusreg track`: acquire on the first frame (and after a loss) with the pipeline in its
    accuracy mode, then predict, crop around the predicted incus, one network run, seeded PnP,
    the region term (or, without it, the fast refinement) and the filter per frame; lost
    when the frame's figures or its jump from the prediction say so.

    `V`, `F`: the patient's ossicles mesh in atlas correspondence ((n, 3) and (m, 3), any
    numeric dtype; `incusreg.fit_atlas` brings another segmentation into it); `K`: the camera
    matrix (3, 3) of the frames, whose size is the first frame's. The start, at most one of:
    `bbox` (x, y, w, h: the incus box in the first frame), `mask` ((H, W): the visible incus in
    the first frame, read as `Estimator.estimate` reads its mask: bool, 0/1, or grey > 127),
    `init_pose` ((4, 4) camera-from-CT, mm: the first frame is followed from it); none: the
    locator. Without a locator (none built in, none given) a loss is re-acquired from the box or
    mask. `track_refine=True` is `incusreg track --track-refine` (tracked frames get the fast
    render-and-compare refinement), `False` `--no-track-refine`, `None` the command's default
    (only with `region_term=False`), `region_term=False` is `--no-region-term` (no SRT3D
    colour-statistics term). The other
    keywords are the `Estimator`'s but `tta` and `refine`, which the tracker chooses per frame
    (acquisition with both, `refine="thorough"`); they are the options of `incusreg track` with
    underscores for dashes, the same defaults; `threads=None` is one ONNX Runtime thread with the region term,
    which runs beside the network on the other core, else one per core). ValueError for bad
    input, RuntimeError for a failure at run time.
    The tracker keeps the filter's state and one box, never a frame."""

    def __init__(
        self,
        V: npt.ArrayLike,
        F: npt.ArrayLike,
        K: npt.ArrayLike,
        bbox: tuple[float, float, float, float] | None = None,
        mask: npt.ArrayLike | None = None,
        init_pose: npt.ArrayLike | None = None,
        model: str | None = None,
        locator: str | None = None,
        map: str | None = None,
        threads: int | None = None,
        mask_threshold: float = 0.5,
        uv_tolerance: float = 0.01,
        prior: str = "model",
        locate_candidates: int = 3,
        silhouette_weight: float = 1.0,
        mask_is_silhouette: bool = False,
        visible_silhouette: bool = False,
        prior_weight: float = 0.05,
        refine_top: int = 1,
        rendered_beyond_weight: float = 1.0,
        track_refine: bool | None = None,
        region_term: bool = True,
    ) -> None: ...
    def update(self, frame: npt.ArrayLike, timestamp_s: float | None = None) -> dict:
        """The next frame ((H, W, 3) RGB, values 0–255: uint8, or any integer or float dtype,
        rounded; every frame the size of the first), and `timestamp_s`, its time in the video if
        known. Returns `incusreg track`'s entry of the frame (docs/video.md): the pose entry of
        `incusreg pose` (`found`, `cam_R_m2c`, `cam_t_m2c`, `cam_T_obj`, `inliers`,
        `correspondences`, `visible_pixels`, `reprojection_rmse_px`, `std_rot_deg`, `std_t_mm`,
        `std_centroid_mm`, `mirror_chosen`, `trusted`, `trust`, `bbox`, `locator`, `hypothesis`,
        `timings_ms`, or `reason`) with the pose keys holding the filtered pose and `trusted` /
        `trust` decided at it (never trusted when lost: draw the anatomy only where `trusted` is
        True, as `incusreg track --overlay-dir` does), plus `tracking`
        ("acquired", "tracked", "reacquired" or "lost"), `bbox_from` ("track", "bbox", "mask",
        "locator"), the pipeline's own pose of the frame as `raw_cam_R_m2c`, `raw_cam_t_m2c`,
        `raw_cam_T_obj`, `track_std_rot_deg`, `innovation_sigmas`, `innovation_deg`,
        `lost_reason`, `frame` (the frame's index since the start or `reset()`) and
        `timestamp_s`. A lost frame is `found` False with only the `raw_` pose keys. ValueError
        for a bad frame (shape, dtype, values, a size other than the first frame's); after a
        RuntimeError the track is let go (the next frame is acquired anew)."""
        ...
    def reset(self) -> None:
        """Start a new sequence: the next frame is acquired from the start as the first one (index
        0, any size)."""
        ...
    @property
    def holds(self) -> bool:
        """Whether a track holds (the next frame is followed from the last pose, not acquired)."""
    @property
    def frames(self) -> int:
        """Frames taken since the start or `reset()` (the next frame's `frame` index)."""
    @property
    def pipeline(self) -> dict:
        """The pipeline's settings as `incusreg track` reports them (its JSON's `pipeline`)."""


def mesh_side(V: npt.ArrayLike, F: npt.ArrayLike) -> str | None:
    """Which ear an ossicles mesh in atlas correspondence shows ("right" / "left"), from the sign of
    the volume its shared triangle list encloses; None for a mesh enclosing no volume."""
    ...

def viewing_prior(rotations: list[npt.ArrayLike], sides: list[str]) -> tuple[npt.NDArray[np.float64], float]:
    """The viewing prior of training cases: the chordal mean of their camera-from-CT rotations in
    the right-ear convention (left ears mirrored, `R → S R S`) and the RMS angle to it.
    Returns `(mean (3, 3), spread_deg)`."""
    ...

def coordmap_id(F: npt.ArrayLike, north: int, south: int, region: list[int]) -> str:
    """The identity hash of a coordinate map (docs/model_contract.md): FNV-1a 64 over north, south,
    the sorted region and the triangles, as 16 lowercase hex digits."""
    ...
