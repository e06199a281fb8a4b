mod support;

use incusreg_geodesic::{FastMarching, GeodesicError, Source, great_circle, trace_path};
use incusreg_mesh::{Mesh, shapes::icosphere};

#[test]
fn a_flat_grid_gives_euclidean_distances_from_a_point_inside_a_triangle() {
    // 21 × 21 grid on [0, 1]², split along alternating diagonals (right triangles, no obtuse).
    let n = 21;
    let mut vertices = vec![];
    for j in 0..n {
        for i in 0..n {
            vertices.push([i as f64 / 20.0, j as f64 / 20.0, 0.0]);
        }
    }
    let mut triangles = vec![];
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let v = (j * n + i) as u32;
            let (a, b, c, d) = (v, v + 1, v + n as u32, v + n as u32 + 1);
            if (i + j) % 2 == 0 {
                triangles.extend([[a, b, d], [a, d, c]]);
            } else {
                triangles.extend([[a, b, c], [b, d, c]]);
            }
        }
    }
    let m = Mesh {
        vertices,
        triangles,
        normals: None,
        colors: None,
    };
    let fm = FastMarching::new(&m).unwrap();
    // A point inside the triangle at the grid's centre.
    let t = m
        .triangles
        .iter()
        .position(|t| t.contains(&((10 * n + 10) as u32)))
        .unwrap() as u32;
    let bary = [0.2, 0.3, 0.5];
    let tri = m.triangles[t as usize];
    let x: [f64; 3] = std::array::from_fn(|i| {
        (0..3)
            .map(|k| bary[k] * m.vertices[tri[k] as usize][i])
            .sum()
    });
    let d = fm
        .distances(&[Source::Point { triangle: t, bary }])
        .unwrap();
    let (mut worst, mut mean) = (0.0f64, 0.0);
    for (v, p) in m.vertices.iter().enumerate() {
        let e = ((p[0] - x[0]).powi(2) + (p[1] - x[1]).powi(2)).sqrt();
        worst = worst.max((d.get(v).unwrap() - e).abs());
        mean += (d.get(v).unwrap() - e).abs() / m.vertices.len() as f64;
    }
    eprintln!("flat grid: mean error {mean}, max {worst}");
    // The virtual-source front is exact on a plane wherever the characteristic stays inside
    // the unfolded triangles; the residual comes from edge updates next to the source triangle
    // and stays below half an edge (0.025).
    assert!(
        mean < 0.005 && worst < 0.025,
        "mean error {mean}, max {worst}"
    );
}

#[test]
fn other_components_are_unreachable_and_multiple_sources_take_the_minimum() {
    let a = icosphere(2);
    let mut m = a.clone();
    let off = a.vertices.len() as u32;
    m.vertices
        .extend(a.vertices.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    m.triangles.extend(
        a.triangles
            .iter()
            .map(|t| [t[0] + off, t[1] + off, t[2] + off]),
    );
    let fm = FastMarching::new(&m).unwrap();
    let d = fm.distances(&[Source::Vertex(0)]).unwrap();
    assert!((0..off as usize).all(|v| d.get(v).is_some()));
    assert!((off as usize..m.vertices.len()).all(|v| d.get(v).is_none() && !d.is_reachable(v)));
    assert!(d.as_slice_inf()[off as usize].is_infinite());
    let d0 = fm.distances(&[Source::Vertex(0)]).unwrap();
    let d3 = fm.distances(&[Source::Vertex(3)]).unwrap();
    let both = fm
        .distances(&[Source::Vertex(0), Source::Vertex(3)])
        .unwrap();
    for v in 0..off as usize {
        let expect = d0.get(v).unwrap().min(d3.get(v).unwrap());
        // Both fronts meet along the bisector; the joint solve is at least as accurate there.
        assert!((both.get(v).unwrap() - expect).abs() < 0.02, "vertex {v}");
    }
}

#[test]
fn degenerate_triangles_never_produce_nan() {
    let mut m = icosphere(2);
    // A zero-area sliver (three collinear points), a zero-length edge and a repeated vertex.
    let n = m.vertices.len() as u32;
    let p = m.vertices[0];
    m.vertices.push(p);
    m.vertices
        .push([p[0] * 1.0001, p[1] * 1.0001, p[2] * 1.0001]);
    m.triangles.push([0, n, n + 1]);
    m.triangles.push([0, 0, 1]);
    m.triangles.push([0, 1, n + 1]);
    let fm = FastMarching::new(&m).unwrap();
    for src in [0, n, n + 1, 5] {
        let d = fm.distances(&[Source::Vertex(src)]).unwrap();
        for v in 0..m.vertices.len() {
            let x = d.get(v).unwrap();
            assert!(x.is_finite() && x >= 0.0, "source {src}, vertex {v}: {x}");
        }
    }
}

#[test]
fn bad_sources_are_errors() {
    let m = icosphere(1);
    let fm = FastMarching::new(&m).unwrap();
    assert_eq!(fm.distances(&[]), Err(GeodesicError::NoSources));
    assert!(matches!(
        fm.distances(&[Source::Vertex(10_000)]),
        Err(GeodesicError::IndexOutOfRange { .. })
    ));
    assert!(matches!(
        fm.distances(&[Source::Point {
            triangle: 0,
            bary: [f64::NAN, 0.5, 0.5]
        }]),
        Err(GeodesicError::BadBarycentric { .. })
    ));
    assert!(matches!(
        fm.distances(&[Source::Point {
            triangle: 999,
            bary: [1.0, 0.0, 0.0]
        }]),
        Err(GeodesicError::IndexOutOfRange { .. })
    ));
    let empty = Mesh::default();
    assert_eq!(
        FastMarching::new(&empty).err(),
        Some(GeodesicError::EmptyMesh)
    );
    let mut nan = m.clone();
    nan.vertices[3][1] = f64::NAN;
    assert_eq!(
        FastMarching::new(&nan).err(),
        Some(GeodesicError::NonFiniteVertex { index: 3 })
    );
}

#[test]
fn traced_paths_are_surface_polylines_as_long_as_the_distance() {
    for m in [icosphere(4), support::random_hull_sphere(3000, 3)] {
        let fm = FastMarching::new(&m).unwrap();
        let sources = [Source::Vertex(0)];
        let d = fm.distances(&sources).unwrap();
        for start in [17u32, 500, 1234, 2500] {
            let path = trace_path(&fm, &d, &sources, start).unwrap();
            assert_eq!(path.positions[0], m.vertices[start as usize]);
            assert_eq!(*path.positions.last().unwrap(), m.vertices[0]);
            // Crossing faces, not only running along edges.
            assert!(
                path.points
                    .iter()
                    .any(|p| matches!(p, incusreg_geodesic::SurfacePoint::Edge { .. }))
            );
            let len = path.length();
            let du = d.get(start as usize).unwrap();
            let exact = great_circle(m.vertices[0], m.vertices[start as usize]);
            // The polyline is within 1.5 % of both U and the great circle (measured ≤ 1.3 %).
            assert!(
                (len - du).abs() < 0.015 * du,
                "start {start}: length {len}, U {du}"
            );
            assert!(
                (len - exact).abs() < 0.015 * exact,
                "start {start}: length {len}, exact {exact}"
            );
            // Every point lies on the unit sphere's chordal mesh, i.e. inside the ball.
            assert!(
                path.positions
                    .iter()
                    .all(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() <= 1.0 + 1e-12)
            );
        }
    }
}
