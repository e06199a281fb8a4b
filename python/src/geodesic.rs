//! Bindings of incusreg-geodesic: `geodesic_distance`, `coordinate_map`.

use incusreg_geodesic::{FastMarching, GeodesicError, Region, Source};
use incusreg_mesh::Mesh;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::args::{self, Axis};

fn to_py_err(e: GeodesicError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn mesh_from(v: &Bound<'_, PyAny>, f: &Bound<'_, PyAny>) -> PyResult<Mesh> {
    let vertices = args::points3("V", v)?;
    let triangles = args::triangles("F", f)?;
    Ok(Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    })
}

/// An int or a 1-D sequence of ints as vertex indices (range-checked by the core).
fn indices(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<u32>> {
    if let Ok(x) = obj.extract::<i64>() {
        return u32::try_from(x)
            .map(|v| vec![v])
            .map_err(|_| PyValueError::new_err(format!("{name}: {x} is not a vertex index")));
    }
    args::indices(name, obj, "vertex index")
}

/// Vertex sources plus points inside triangles, as the core's sources.
fn sources_from(
    sources: Option<&Bound<'_, PyAny>>,
    triangles: Option<&Bound<'_, PyAny>>,
    barycentric: Option<&Bound<'_, PyAny>>,
) -> PyResult<Vec<Source>> {
    let mut srcs: Vec<Source> = match sources {
        Some(s) if !s.is_none() => indices("sources", s)?
            .into_iter()
            .map(Source::Vertex)
            .collect(),
        _ => Vec::new(),
    };
    match (triangles, barycentric) {
        (None, None) => {}
        (Some(t), Some(b)) => {
            let t = args::indices("triangles", t, "triangle index")?;
            let b = args::f64_array("barycentric", b, &[Axis::Len(t.len()), Axis::Len(3)])?;
            for (i, &triangle) in t.iter().enumerate() {
                srcs.push(Source::Point {
                    triangle,
                    bary: [b[[i, 0]], b[[i, 1]], b[[i, 2]]],
                });
            }
        }
        _ => {
            return Err(PyValueError::new_err(
                "triangles and barycentric go together",
            ));
        }
    }
    Ok(srcs)
}

/// Geodesic distance (fast marching, Kimmel & Sethian 1998 with the obtuse-angle unfolding)
/// from the source vertices (an int or a sequence) and/or points inside triangles (`triangles`
/// (m,) with `barycentric` (m, 3)) to every vertex: float64 (n,), inf where unreachable. Any
/// numeric dtypes in. Raises ValueError on bad input. The GIL is released while computing.
#[pyfunction]
#[pyo3(signature = (V, F, sources=None, *, triangles=None, barycentric=None))]
#[allow(non_snake_case)]
fn geodesic_distance<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    sources: Option<&Bound<'py, PyAny>>,
    triangles: Option<&Bound<'py, PyAny>>,
    barycentric: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mesh = mesh_from(V, F)?;
    let srcs = sources_from(sources, triangles, barycentric)?;
    let d = py
        .detach(|| FastMarching::new(&mesh).and_then(|fm| fm.distances(&srcs)))
        .map_err(to_py_err)?;
    Ok(PyArray1::from_slice(py, d.as_slice_inf()))
}

/// A fast-marching solver prepared once for a mesh (`GeodesicSolver(V, F)`), for many solves:
/// `solver.distance(sources, *, triangles=None, barycentric=None)` as `geodesic_distance`.
#[pyclass(frozen, module = "incusreg._incusreg")]
struct GeodesicSolver {
    fm: FastMarching,
}

#[pymethods]
impl GeodesicSolver {
    #[new]
    #[allow(non_snake_case)]
    fn new(py: Python<'_>, V: &Bound<'_, PyAny>, F: &Bound<'_, PyAny>) -> PyResult<Self> {
        let mesh = mesh_from(V, F)?;
        let fm = py.detach(|| FastMarching::new(&mesh)).map_err(to_py_err)?;
        Ok(GeodesicSolver { fm })
    }

    /// As `geodesic_distance`, on the prepared mesh; the GIL is released while solving.
    #[pyo3(signature = (sources=None, *, triangles=None, barycentric=None))]
    fn distance<'py>(
        &self,
        py: Python<'py>,
        sources: Option<&Bound<'py, PyAny>>,
        triangles: Option<&Bound<'py, PyAny>>,
        barycentric: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let srcs = sources_from(sources, triangles, barycentric)?;
        let d = py.detach(|| self.fm.distances(&srcs)).map_err(to_py_err)?;
        Ok(PyArray1::from_slice(py, d.as_slice_inf()))
    }

    /// The number of vertices of the prepared mesh.
    #[getter]
    fn num_vertices(&self) -> usize {
        self.fm.num_vertices()
    }
}

type LatLon<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// The geodesic coordinate map (latitude mu, longitude nu), float64 (n,) each, NaN where
/// undefined. mu = d_north / (d_north + d_south); nu = dl / (dl + dr) to the left/right sides
/// of the prime meridian (or, on a region with a boundary, to the two boundary arcs between the
/// points nearest the poles). Poles default to the ends of the geodesic diameter; `region` is a
/// sequence of vertex indices, `disk=(centre, radius_mm)` a geodesic disk. Raises ValueError on
/// bad input (see docs/coordinate_map.md). The GIL is released while computing.
#[pyfunction]
#[pyo3(signature = (V, F, north=None, south=None, region=None, *, disk=None))]
#[allow(non_snake_case)]
fn coordinate_map<'py>(
    py: Python<'py>,
    V: &Bound<'py, PyAny>,
    F: &Bound<'py, PyAny>,
    north: Option<i64>,
    south: Option<i64>,
    region: Option<&Bound<'py, PyAny>>,
    disk: Option<(i64, f64)>,
) -> PyResult<LatLon<'py>> {
    let mesh = mesh_from(V, F)?;
    let pole = |name: &str, p: Option<i64>| -> PyResult<Option<u32>> {
        p.map(|x| {
            u32::try_from(x)
                .map_err(|_| PyValueError::new_err(format!("{name}: {x} is not a vertex index")))
        })
        .transpose()
    };
    let (north, south) = (pole("north", north)?, pole("south", south)?);
    let region = match (region, disk) {
        (Some(r), None) if !r.is_none() => Region::Vertices(indices("region", r)?),
        (Some(r), Some(_)) if !r.is_none() => {
            return Err(PyValueError::new_err("give region or disk, not both"));
        }
        (_, Some((c, radius))) => Region::Disk {
            centre: u32::try_from(c)
                .map_err(|_| PyValueError::new_err(format!("disk: {c} is not a vertex index")))?,
            radius,
        },
        _ => Region::Whole,
    };
    let map = py
        .detach(|| incusreg_geodesic::coordinate_map(&mesh, north, south, &region))
        .map_err(to_py_err)?;
    let nan = |v: &[Option<f64>]| {
        v.iter()
            .map(|x| x.unwrap_or(f64::NAN))
            .collect::<Vec<f64>>()
    };
    Ok((
        PyArray1::from_vec(py, nan(&map.latitude)),
        PyArray1::from_vec(py, nan(&map.longitude)),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(geodesic_distance, m)?)?;
    m.add_function(wrap_pyfunction!(coordinate_map, m)?)?;
    m.add_class::<GeodesicSolver>()?;
    Ok(())
}
