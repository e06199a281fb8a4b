//! The paper's geodesic coordinate map (Zhang et al., "Monocular Microscope to CT Registration
//! using Pose Estimation of the Incus", §2): for a north pole α and a south pole β,
//!
//! - latitude  μ = dα / (dα + dβ), 0 at α, 1 at β;
//! - longitude ν = dl / (dl + dr), dl and dr the geodesic distances to the left and right sides
//!   of the prime meridian p (the geodesic from β to α), on the surface cut open along p.
//!
//! Conventions (docs/coordinate_map.md). The mesh is oriented consistently and, for closed
//! components, outwards. "Left" is the walker's left going along p from the south pole to the
//! north pole on the outside of the surface. ν = 0 on p itself (the seam) and at the poles, rises
//! going round from p's left side and tends to 1 on p's right side.
//!
//! On a surface with a boundary (a region, or an open mesh) the two "sides" are the two arcs of
//! the boundary loop between the boundary points nearest each pole: the left side is the arc that
//! runs from the point nearest β to the point nearest α in the boundary's own direction (which is
//! how p's left side runs on a closed surface cut along p), the right side the other arc.
//! Distances are measured inside the region; outside it the map is undefined (`None`).

use incusreg_mesh::Mesh;

use crate::GeodesicError;
use crate::cut::cut_along;
use crate::fmm::{Distances, FastMarching, FrontModel, Source, validate};
use crate::path::trace_path;
use crate::topology::{boundary_loops, check_manifold, orient};

/// Where the map is defined.
#[derive(Debug, Clone, PartialEq)]
pub enum Region {
    /// The whole surface.
    Whole,
    /// These vertices (the map uses the triangles whose three corners are all listed).
    Vertices(Vec<u32>),
    /// The vertices within geodesic distance `radius` (mesh units, mm) of `centre`.
    Disk { centre: u32, radius: f64 },
}

/// Which curves ν is measured from.
#[derive(Debug, Clone, PartialEq)]
pub enum LongitudeSides {
    /// The two sides of the prime meridian on the surface cut open along it.
    Meridian,
    /// The two arcs of the region's boundary between the boundary points nearest the poles.
    BoundaryArcs {
        north_end: u32,
        south_end: u32,
        left: Vec<u32>,
        right: Vec<u32>,
    },
}

/// Where a pole of a [`CoordinateMap`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoleSource {
    /// Given by the caller.
    Given,
    /// The vertex farthest (geodesically) from the other pole, which was given.
    FarthestFromOther,
    /// An end of the geodesic diameter of the region (neither pole given).
    DiameterEnd,
}

impl PoleSource {
    /// How a message states a default pole's choice; `None` for a given one (the caller names
    /// what gave it).
    pub fn default_description(self, other: &str) -> Option<String> {
        match self {
            PoleSource::Given => None,
            PoleSource::FarthestFromOther => {
                Some(format!("the vertex farthest from the {other} pole"))
            }
            PoleSource::DiameterEnd => Some("an end of the geodesic diameter".into()),
        }
    }
}

/// The (μ, ν) map of every vertex, `None` where undefined.
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinateMap {
    pub north: u32,
    pub south: u32,
    /// True when a pole was not given (the other's farthest vertex, or both the ends of the
    /// geodesic diameter): see `north_source` and `south_source`.
    pub default_poles: bool,
    pub north_source: PoleSource,
    pub south_source: PoleSource,
    pub latitude: Vec<Option<f64>>,
    pub longitude: Vec<Option<f64>>,
    /// The prime meridian from the south pole to the north pole, a polyline on the surface.
    pub meridian: Vec<[f64; 3]>,
    pub sides: LongitudeSides,
    /// Vertices where the map is defined.
    pub num_defined: usize,
}

/// Compute the coordinate map. Poles default to the ends of the geodesic diameter of the region
/// (or, when one is given, the other defaults to the vertex farthest from it).
pub fn coordinate_map(
    mesh: &Mesh,
    north: Option<u32>,
    south: Option<u32>,
    region: &Region,
) -> Result<CoordinateMap, GeodesicError> {
    let verts = &mesh.vertices;
    validate(verts, &mesh.triangles)?;
    check_manifold(verts, &mesh.triangles)?;
    let n = verts.len();
    let check = |what: &'static str, v: u32| {
        if (v as usize) < n {
            Ok(v)
        } else {
            Err(GeodesicError::IndexOutOfRange {
                what,
                index: v as i64,
                count: n,
                unit: "vertices",
            })
        }
    };
    if let Some(v) = north {
        check("north pole", v)?;
    }
    if let Some(v) = south {
        check("south pole", v)?;
    }
    if let (Some(a), Some(b)) = (north, south)
        && a == b
    {
        return Err(GeodesicError::EqualPoles(a));
    }
    let oriented = orient(verts, &mesh.triangles)?;
    let mask: Option<Vec<bool>> = match region {
        Region::Whole => None,
        Region::Vertices(list) => {
            if list.is_empty() {
                return Err(GeodesicError::EmptyRegion);
            }
            let mut m = vec![false; n];
            for &v in list {
                m[check("region vertex", v)? as usize] = true;
            }
            Some(m)
        }
        Region::Disk { centre, radius } => {
            check("disk centre", *centre)?;
            if !(radius.is_finite() && *radius > 0.0) {
                return Err(GeodesicError::Region(format!(
                    "the disk radius {radius} is not a positive number"
                )));
            }
            let fm =
                FastMarching::from_parts(verts.clone(), oriented.clone(), FrontModel::default())?;
            let d = fm.distances(&[Source::Vertex(*centre)])?;
            Some(
                (0..n)
                    .map(|v| d.get(v).is_some_and(|x| x <= *radius))
                    .collect(),
            )
        }
    };
    let tris: Vec<[u32; 3]> = match &mask {
        None => oriented,
        Some(m) => oriented
            .into_iter()
            .filter(|t| t.iter().all(|&v| m[v as usize]))
            .collect(),
    };
    if tris.is_empty() {
        return Err(GeodesicError::Region(
            "the region holds no whole triangle".into(),
        ));
    }
    let inside = |v: u32| mask.as_ref().is_none_or(|m| m[v as usize]);
    for (which, pole) in [("north", north), ("south", south)] {
        if let Some(v) = pole
            && !inside(v)
        {
            return Err(GeodesicError::PoleOutsideRegion { which, vertex: v });
        }
    }
    let fm = FastMarching::from_parts(verts.clone(), tris.clone(), FrontModel::default())?;
    let default_poles = north.is_none() || south.is_none();
    let (north_source, south_source) = match (north, south) {
        (Some(_), Some(_)) => (PoleSource::Given, PoleSource::Given),
        (Some(_), None) => (PoleSource::Given, PoleSource::FarthestFromOther),
        (None, Some(_)) => (PoleSource::FarthestFromOther, PoleSource::Given),
        (None, None) => (PoleSource::DiameterEnd, PoleSource::DiameterEnd),
    };
    let (north, south) = match (north, south) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => (a, farthest_from(&fm, a)?),
        (None, Some(b)) => (farthest_from(&fm, b)?, b),
        (None, None) => {
            let start = tris[0][0];
            geodesic_diameter(&fm, start)?
        }
    };
    if north == south {
        return Err(GeodesicError::EqualPoles(north));
    }
    let d_north = fm.distances(&[Source::Vertex(north)])?;
    let d_south = fm.distances(&[Source::Vertex(south)])?;
    if !d_north.is_reachable(south as usize) {
        return Err(GeodesicError::PolesDisconnected { north, south });
    }
    let latitude: Vec<Option<f64>> = (0..n)
        .map(|v| match (d_north.get(v), d_south.get(v)) {
            (Some(a), Some(b)) if inside(v as u32) => {
                Some(if a + b > 0.0 { a / (a + b) } else { 0.0 })
            }
            _ => None,
        })
        .collect();
    let path = trace_path(&fm, &d_north, &[Source::Vertex(north)], south)?;
    let loops = boundary_loops(&tris);
    let (dl, dr, sides) = if loops.is_empty() {
        let cut = cut_along(verts, &tris, &path)?;
        let cfm = FastMarching::from_parts(cut.vertices, cut.triangles, FrontModel::default())?;
        let dl = cfm.distances(
            &cut.left
                .iter()
                .map(|&v| Source::Vertex(v))
                .collect::<Vec<_>>(),
        )?;
        let dr = cfm.distances(
            &cut.right
                .iter()
                .map(|&v| Source::Vertex(v))
                .collect::<Vec<_>>(),
        )?;
        (dl, dr, LongitudeSides::Meridian)
    } else {
        let (left, right, north_end, south_end) = boundary_arcs(&loops, &d_north, &d_south)?;
        let dl = fm.distances(&left.iter().map(|&v| Source::Vertex(v)).collect::<Vec<_>>())?;
        let dr = fm.distances(&right.iter().map(|&v| Source::Vertex(v)).collect::<Vec<_>>())?;
        (
            dl,
            dr,
            LongitudeSides::BoundaryArcs {
                north_end,
                south_end,
                left,
                right,
            },
        )
    };
    let longitude: Vec<Option<f64>> = (0..n)
        .map(|v| match (latitude[v], dl.get(v), dr.get(v)) {
            (Some(_), Some(l), Some(r)) => Some(if l + r > 0.0 { l / (l + r) } else { 0.0 }),
            _ => None,
        })
        .collect();
    let num_defined = longitude.iter().filter(|x| x.is_some()).count();
    Ok(CoordinateMap {
        north,
        south,
        default_poles,
        north_source,
        south_source,
        latitude,
        longitude,
        meridian: path.positions,
        sides,
        num_defined,
    })
}

/// The left and right boundary arcs (see the module documentation) and their end points.
fn boundary_arcs(
    loops: &[Vec<u32>],
    d_north: &Distances,
    d_south: &Distances,
) -> Result<(Vec<u32>, Vec<u32>, u32, u32), GeodesicError> {
    let nearest = |d: &Distances, cands: &mut dyn Iterator<Item = (usize, usize)>| {
        cands
            .filter_map(|(l, i)| d.get(loops[l][i] as usize).map(|x| (x, l, i)))
            .min_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))))
    };
    let mut all = loops
        .iter()
        .enumerate()
        .flat_map(|(l, lp)| (0..lp.len()).map(move |i| (l, i)));
    let (_, l, i_north) = nearest(d_north, &mut all).ok_or_else(|| {
        GeodesicError::Region("the region's boundary is not reachable from the north pole".into())
    })?;
    let lp = &loops[l];
    let mut same = (0..lp.len()).map(|i| (l, i));
    let (_, _, i_south) = nearest(d_south, &mut same).ok_or_else(|| {
        GeodesicError::Region("the region's boundary is not reachable from the south pole".into())
    })?;
    if i_north == i_south {
        return Err(GeodesicError::Region(format!(
            "the boundary point nearest both poles is the same vertex ({}); the longitude needs two boundary arcs",
            lp[i_north]
        )));
    }
    let m = lp.len();
    let arc = |from: usize, to: usize| -> Vec<u32> {
        let mut out = vec![lp[from]];
        let mut i = from;
        while i != to {
            i = (i + 1) % m;
            out.push(lp[i]);
        }
        out
    };
    Ok((
        arc(i_south, i_north),
        arc(i_north, i_south),
        lp[i_north],
        lp[i_south],
    ))
}

fn farthest_from(fm: &FastMarching, v: u32) -> Result<u32, GeodesicError> {
    let d = fm.distances(&[Source::Vertex(v)])?;
    Ok(d.farthest().map(|x| x.0).unwrap_or(v))
}

/// The two ends of the geodesic diameter of the component of `start`, by repeated farthest-point
/// search (each sweep moves to the vertex farthest from the last one, until the pair repeats).
pub fn geodesic_diameter(fm: &FastMarching, start: u32) -> Result<(u32, u32), GeodesicError> {
    let mut a = farthest_from(fm, start)?;
    let mut b = farthest_from(fm, a)?;
    let mut best = fm
        .distances(&[Source::Vertex(a)])?
        .get(b as usize)
        .unwrap_or(0.0);
    for _ in 0..8 {
        let c = farthest_from(fm, b)?;
        let dc = fm
            .distances(&[Source::Vertex(b)])?
            .get(c as usize)
            .unwrap_or(0.0);
        if c == a || dc <= best {
            break;
        }
        best = dc;
        a = b;
        b = c;
    }
    Ok((a, b))
}
