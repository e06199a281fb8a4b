//! Every reader on the real cases in ../shared/data/ossicles (skipped, saying so, when absent).

use std::path::{Path, PathBuf};

use incusreg_mesh::{Mesh, MeshSummary, Topology, read_mesh};

fn data_dir() -> Option<PathBuf> {
    incusreg_mesh::shared_data_dir()
}

fn cases(data: &Path) -> Vec<PathBuf> {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(data.join("cases"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    cases.sort();
    assert_eq!(cases.len(), 3, "expected the three cases");
    cases
}

/// `raw/<id>_<side>_<name>.mesh` ↔ `<name>.obj`.
fn obj_for_raw(raw: &Path) -> PathBuf {
    let stem = raw.file_stem().unwrap().to_str().unwrap();
    let name = stem.splitn(3, '_').nth(2).unwrap();
    raw.parent()
        .unwrap()
        .parent()
        .unwrap()
        .join(format!("{name}.obj"))
}

#[test]
fn every_raw_mesh_equals_its_obj_to_1e_4_mm() {
    let Some(data) = data_dir() else { return };
    let mut compared = 0;
    for case in cases(&data) {
        for entry in std::fs::read_dir(case.join("raw")).unwrap() {
            let raw = entry.unwrap().path();
            let obj_path = obj_for_raw(&raw);
            let from_raw = read_mesh(&raw).unwrap();
            let from_obj = read_mesh(&obj_path).unwrap();
            assert_eq!(from_raw.num_vertices(), from_obj.num_vertices(), "{raw:?}");
            let worst = from_raw
                .vertices
                .iter()
                .zip(&from_obj.vertices)
                .map(|(a, b)| (0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            assert!(worst < 1e-4, "{raw:?}: max |Δ| = {worst} mm");
            assert_eq!(from_raw.triangles, from_obj.triangles, "{raw:?}");
            compared += 1;
        }
    }
    assert_eq!(compared, 9);
}

#[test]
fn ossicles_are_one_closed_genus_1_surface_of_2454_vertices() {
    let Some(data) = data_dir() else { return };
    let mut first: Option<Mesh> = None;
    for case in cases(&data) {
        let mesh = read_mesh(case.join("ossicles.obj")).unwrap();
        assert_eq!(mesh.num_vertices(), 2454);
        assert_eq!(mesh.num_triangles(), 4908);
        let s = MeshSummary::of(&mesh);
        assert_eq!(s.components, 1);
        assert_eq!(s.genus, Some(1));
        assert!(s.closed && s.manifold && s.orientable);
        assert_eq!(s.boundary_loops, 0);
        assert_eq!(s.degenerate_triangles, 0);
        // README: "about 24% of its triangles are obtuse".
        assert!(
            (0.2..0.35).contains(&s.obtuse_fraction),
            "{}",
            s.obtuse_fraction
        );
        // Size of real ossicles: a few millimetres.
        let (lo, hi) = s.bounding_box.unwrap();
        assert!((0..3).all(|i| (4.0..12.0).contains(&(hi[i] - lo[i]))));
        // All cases share one triangle list (morphed from one atlas).
        if let Some(f) = &first {
            assert_eq!(f.triangles, mesh.triangles);
        } else {
            first = Some(mesh);
        }
    }
}

#[test]
fn facial_nerve_and_chorda_are_closed_genus_0_surfaces() {
    let Some(data) = data_dir() else { return };
    for case in cases(&data) {
        for name in ["facial_nerve.obj", "chorda.obj"] {
            let mesh = read_mesh(case.join(name)).unwrap();
            let topo = Topology::new(&mesh);
            assert!(mesh.num_triangles() > 100, "{case:?}/{name}");
            assert!(topo.is_manifold() && topo.is_closed(), "{case:?}/{name}");
            let components = topo.components();
            assert_eq!(components.len(), 1, "{case:?}/{name}");
            assert_eq!(components[0].genus, Some(0), "{case:?}/{name}");
        }
    }
}

/// `tobj` (the reference OBJ parser) sees the same triangles, as position triples; our reader
/// additionally keeps the file's vertex numbering, which `tobj` does not.
#[test]
fn obj_reader_agrees_with_tobj_geometrically() {
    let Some(data) = data_dir() else { return };
    for case in cases(&data) {
        let path = case.join("ossicles.obj");
        let ours = read_mesh(&path).unwrap();
        let options = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj(&path, &options).unwrap();
        let mut theirs: Vec<[[f32; 3]; 3]> = Vec::new();
        for model in &models {
            let m = &model.mesh;
            for t in m.indices.chunks(3) {
                theirs.push(std::array::from_fn(|k| {
                    let i = t[k] as usize;
                    [
                        m.positions[3 * i],
                        m.positions[3 * i + 1],
                        m.positions[3 * i + 2],
                    ]
                }));
            }
        }
        assert_eq!(theirs.len(), ours.num_triangles());
        for (t, tri) in theirs.iter().enumerate() {
            let mine = ours.triangle_corners(t);
            for k in 0..3 {
                for d in 0..3 {
                    assert!((mine[k][d] - tri[k][d] as f64).abs() < 1e-5);
                }
            }
        }
    }
}
