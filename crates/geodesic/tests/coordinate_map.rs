mod support;

use incusreg_geodesic::{LongitudeSides, PoleSource, Region, coordinate_map};
use incusreg_mesh::shapes::icosphere;

/// Longitude measured westwards from the meridian: the walker's left going north.
fn west_angle(p: [f64; 3], axis: [f64; 3], e0: [f64; 3]) -> f64 {
    let e1 = [
        axis[1] * e0[2] - axis[2] * e0[1],
        axis[2] * e0[0] - axis[0] * e0[2],
        axis[0] * e0[1] - axis[1] * e0[0],
    ];
    let x = p[0] * e0[0] + p[1] * e0[1] + p[2] * e0[2];
    let y = p[0] * e1[0] + p[1] * e1[1] + p[2] * e1[2];
    // e1 = axis × e0 points east; west is −e1.
    let a = (-y).atan2(x);
    if a < 0.0 {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

#[test]
fn sphere_map_has_latitude_of_the_polar_angle_and_longitude_increasing_westwards() {
    let m = icosphere(4);
    // Vertices 0 and 3 of the icosahedron are antipodal.
    let map = coordinate_map(&m, Some(0), Some(3), &Region::Whole).unwrap();
    assert_eq!(map.sides, LongitudeSides::Meridian);
    assert_eq!(map.num_defined, m.vertices.len());
    let axis = m.vertices[0];
    let mid = map.meridian[map.meridian.len() / 2];
    let d = mid[0] * axis[0] + mid[1] * axis[1] + mid[2] * axis[2];
    let e0 = [
        mid[0] - d * axis[0],
        mid[1] - d * axis[1],
        mid[2] - d * axis[2],
    ];
    let l = (e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2]).sqrt();
    let e0 = [e0[0] / l, e0[1] / l, e0[2] / l];
    let mut lat_err = 0.0;
    let (mut nu, mut west) = (vec![], vec![]);
    for (v, &p) in m.vertices.iter().enumerate() {
        let theta = incusreg_geodesic::great_circle(axis, p) / std::f64::consts::PI;
        let mu = map.latitude[v].unwrap();
        lat_err += (mu - theta).abs();
        let n = map.longitude[v].unwrap();
        assert!((0.0..=1.0).contains(&n));
        if (0.1..0.9).contains(&theta) {
            nu.push(n);
            west.push(west_angle(p, axis, e0));
        }
    }
    lat_err /= m.vertices.len() as f64;
    assert!(lat_err < 0.002, "mean |μ − θ/π| = {lat_err}");
    let rho = support::spearman(&nu, &west);
    assert!(rho > 0.995, "Spearman(ν, west longitude) = {rho}");
    // Half-way round, ν = 1/2 by symmetry.
    let opposite: Vec<f64> = nu
        .iter()
        .zip(&west)
        .filter(|(_, w)| (**w - std::f64::consts::PI).abs() < 0.05)
        .map(|(n, _)| *n)
        .collect();
    let mean = opposite.iter().sum::<f64>() / opposite.len() as f64;
    assert!(
        (mean - 0.5).abs() < 0.02,
        "ν opposite the meridian = {mean}"
    );
    // The meridian runs from the south pole to the north pole, along a half great circle.
    let len: f64 = map
        .meridian
        .windows(2)
        .map(|w| {
            ((w[0][0] - w[1][0]).powi(2)
                + (w[0][1] - w[1][1]).powi(2)
                + (w[0][2] - w[1][2]).powi(2))
            .sqrt()
        })
        .sum();
    assert!(
        (len - std::f64::consts::PI).abs() < 0.01,
        "meridian length {len}"
    );
    assert_eq!(map.meridian[0], m.vertices[3]);
    assert_eq!(*map.meridian.last().unwrap(), m.vertices[0]);
}

#[test]
fn hemisphere_region_uses_the_two_boundary_arcs() {
    let m = icosphere(4);
    // Region: x ≥ 0 half; poles on its boundary great circle x = 0 (top and bottom).
    let region: Vec<u32> = (0..m.vertices.len() as u32)
        .filter(|&v| m.vertices[v as usize][0] >= -1e-9)
        .collect();
    let top = (0..m.vertices.len())
        .filter(|&v| m.vertices[v][0].abs() < 1e-9)
        .max_by(|&a, &b| m.vertices[a][1].total_cmp(&m.vertices[b][1]))
        .unwrap() as u32;
    let bottom = (0..m.vertices.len())
        .filter(|&v| m.vertices[v][0].abs() < 1e-9)
        .min_by(|&a, &b| m.vertices[a][1].total_cmp(&m.vertices[b][1]))
        .unwrap() as u32;
    let map = coordinate_map(
        &m,
        Some(top),
        Some(bottom),
        &Region::Vertices(region.clone()),
    )
    .unwrap();
    let LongitudeSides::BoundaryArcs {
        north_end,
        south_end,
        ..
    } = map.sides
    else {
        panic!("{:?}", map.sides)
    };
    assert_eq!((north_end, south_end), (top, bottom));
    for v in 0..m.vertices.len() {
        assert_eq!(
            map.longitude[v].is_some(),
            region.contains(&(v as u32)),
            "vertex {v}"
        );
    }
    // The two arcs are the meridians z ≥ 0 and z ≤ 0 of the y axis (longitudes ±90°). At polar
    // angle θ and longitude λ the distance to the meridian at λ₀ is asin(sin θ · sin|λ − λ₀|).
    let mut err = 0.0;
    let mut flips = 0usize;
    for &v in &region {
        let p = m.vertices[v as usize];
        let theta = p[1].clamp(-1.0, 1.0).acos();
        let lambda = p[2].atan2(p[0]);
        let to = |l0: f64| {
            (theta.sin() * (lambda - l0).abs().min(std::f64::consts::FRAC_PI_2).sin()).asin()
        };
        let (d_pos, d_neg) = (
            to(std::f64::consts::FRAC_PI_2),
            to(-std::f64::consts::FRAC_PI_2),
        );
        let exact = if d_pos + d_neg > 0.0 {
            d_pos / (d_pos + d_neg)
        } else {
            0.0
        };
        let nu = map.longitude[v as usize].unwrap();
        // Which arc is "left" depends on the orientation: compare up to ν ↔ 1 − ν.
        let e = (nu - exact).abs().min((nu - (1.0 - exact)).abs());
        if (nu - exact).abs() > (nu - (1.0 - exact)).abs() {
            flips += 1;
        }
        err += e;
    }
    err /= region.len() as f64;
    // The region's boundary is the staircase of mesh edges around the circle x = 0 (only 64 of the
    // mesh's vertices lie on it), which shifts the arcs by up to half an edge; hence 2.5 %.
    assert!(err < 0.025, "mean |ν − exact| = {err}");
    // One consistent assignment of the arcs.
    assert!(
        flips == 0 || flips >= region.len() - region.len() / 10,
        "{flips} of {}",
        region.len()
    );
}

#[test]
fn default_poles_are_the_ends_of_the_diameter() {
    let mut m = icosphere(3);
    // Stretch along y: the diameter's ends are the two tips.
    for v in &mut m.vertices {
        v[1] *= 3.0;
    }
    let map = coordinate_map(&m, None, None, &Region::Whole).unwrap();
    assert!(map.default_poles);
    assert_eq!(
        (map.north_source, map.south_source),
        (PoleSource::DiameterEnd, PoleSource::DiameterEnd)
    );
    // One pole given: that one is the caller's, the other the vertex farthest from it.
    let given = coordinate_map(&m, Some(map.north), None, &Region::Whole).unwrap();
    assert_eq!(
        (given.north_source, given.south_source),
        (PoleSource::Given, PoleSource::FarthestFromOther)
    );
    let (n, s) = (
        m.vertices[map.north as usize],
        m.vertices[map.south as usize],
    );
    let top = m.vertices.iter().map(|v| v[1]).fold(f64::MIN, f64::max);
    assert!(
        n[1].abs() > 0.99 * top && s[1].abs() > 0.99 * top && n[1] * s[1] < 0.0,
        "{n:?} {s:?}"
    );
}

#[test]
fn bad_input_is_reported_not_panicked() {
    use incusreg_geodesic::GeodesicError as E;
    let m = icosphere(2);
    let n = m.vertices.len() as u32;
    assert_eq!(
        coordinate_map(&m, Some(4), Some(4), &Region::Whole),
        Err(E::EqualPoles(4))
    );
    assert!(matches!(
        coordinate_map(&m, Some(n), Some(4), &Region::Whole),
        Err(E::IndexOutOfRange { .. })
    ));
    // Poles in different components.
    let mut two = m.clone();
    two.vertices
        .extend(m.vertices.iter().map(|p| [p[0] + 3.0, p[1], p[2]]));
    two.triangles
        .extend(m.triangles.iter().map(|t| [t[0] + n, t[1] + n, t[2] + n]));
    assert_eq!(
        coordinate_map(&two, Some(0), Some(n), &Region::Whole),
        Err(E::PolesDisconnected { north: 0, south: n })
    );
    // A region without the south pole; an empty region; a disk with a bad radius.
    let region: Vec<u32> = (0..n)
        .filter(|&v| m.vertices[v as usize][1] > 0.0)
        .collect();
    let south = (0..n).find(|&v| m.vertices[v as usize][1] < -0.5).unwrap();
    assert_eq!(
        coordinate_map(
            &m,
            Some(region[0]),
            Some(south),
            &Region::Vertices(region.clone())
        ),
        Err(E::PoleOutsideRegion {
            which: "south",
            vertex: south
        })
    );
    assert_eq!(
        coordinate_map(&m, None, None, &Region::Vertices(vec![])),
        Err(E::EmptyRegion)
    );
    assert!(matches!(
        coordinate_map(
            &m,
            None,
            None,
            &Region::Disk {
                centre: 0,
                radius: f64::NAN
            }
        ),
        Err(E::Region(_))
    ));
    // Non-manifold edge, zero-area triangle, NaN coordinate, empty mesh.
    let mut fin = m.clone();
    fin.vertices.push([2.0, 2.0, 2.0]);
    let [a, b, _] = m.triangles[0];
    fin.triangles.push([a, b, n]);
    assert!(matches!(
        coordinate_map(&fin, Some(0), Some(3), &Region::Whole),
        Err(E::NonManifoldEdge { count: 3, .. })
    ));
    let mut sliver = m.clone();
    let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
    sliver.vertices.push([
        (pa[0] + pb[0]) / 2.0,
        (pa[1] + pb[1]) / 2.0,
        (pa[2] + pb[2]) / 2.0,
    ]);
    sliver.triangles.push([a, n, b]);
    assert!(matches!(
        coordinate_map(&sliver, Some(0), Some(3), &Region::Whole),
        Err(E::ZeroAreaTriangle { .. })
    ));
    let mut nan = m.clone();
    nan.vertices[7][2] = f64::NAN;
    assert_eq!(
        coordinate_map(&nan, Some(0), Some(3), &Region::Whole),
        Err(E::NonFiniteVertex { index: 7 })
    );
    assert_eq!(
        coordinate_map(&incusreg_mesh::Mesh::default(), None, None, &Region::Whole),
        Err(E::EmptyMesh)
    );
}

#[test]
fn a_geodesic_disk_region_is_mapped_with_boundary_arcs() {
    let m = icosphere(4);
    let map = coordinate_map(
        &m,
        None,
        None,
        &Region::Disk {
            centre: 0,
            radius: 1.0,
        },
    )
    .unwrap();
    assert!(matches!(map.sides, LongitudeSides::BoundaryArcs { .. }));
    for (v, p) in m.vertices.iter().enumerate() {
        let d = incusreg_geodesic::great_circle(m.vertices[0], *p);
        if d < 0.97 {
            assert!(map.longitude[v].is_some(), "vertex {v} at {d}");
        } else if d > 1.03 {
            assert!(
                map.longitude[v].is_none() && map.latitude[v].is_none(),
                "vertex {v} at {d}"
            );
        }
    }
}
