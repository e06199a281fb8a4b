//! The authors' coordinate map on the atlas (`coordmap/ossiclesCoordinateMapping_v2.json`):
//! poles 2315 (north) and 1084 (south), region = their 721-vertex patch (latitude ≥ 0).

mod support;

use incusreg_geodesic::{LongitudeSides, Region, coordinate_map};
use incusreg_mesh::Mesh;

struct Authors {
    mesh: Mesh,
    latitude: Vec<f64>,
    longitude: Vec<f64>,
}

fn load() -> Option<Authors> {
    let Some(dir) = support::shared_data() else {
        eprintln!("skipped: the shared ossicles data is not present");
        return None;
    };
    let text =
        std::fs::read_to_string(dir.join("coordmap/ossiclesCoordinateMapping_v2.json")).unwrap();
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    let vertices = j["verts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let p = p.as_array().unwrap();
            [
                p[0].as_f64().unwrap(),
                p[1].as_f64().unwrap(),
                p[2].as_f64().unwrap(),
            ]
        })
        .collect();
    let triangles = j["faces"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let f = f.as_array().unwrap();
            [
                f[0].as_u64().unwrap() as u32,
                f[1].as_u64().unwrap() as u32,
                f[2].as_u64().unwrap() as u32,
            ]
        })
        .collect();
    let floats = |k: &str| {
        j[k].as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect::<Vec<f64>>()
    };
    Some(Authors {
        mesh: Mesh {
            vertices,
            triangles,
            normals: None,
            colors: None,
        },
        latitude: floats("latitude"),
        longitude: floats("longitude"),
    })
}

#[test]
fn our_map_on_the_authors_patch_matches_their_latitude_and_orders_their_longitude() {
    let Some(a) = load() else { return };
    let patch: Vec<u32> = (0..a.latitude.len() as u32)
        .filter(|&v| a.latitude[v as usize] >= 0.0)
        .collect();
    assert_eq!(patch.len(), 721);
    let map = coordinate_map(
        &a.mesh,
        Some(2315),
        Some(1084),
        &Region::Vertices(patch.clone()),
    )
    .unwrap();
    assert!(matches!(map.sides, LongitudeSides::BoundaryArcs { .. }));
    let (mut dmu, mut nu, mut theirs) = (0.0, vec![], vec![]);
    for &v in &patch {
        let v = v as usize;
        dmu += (map.latitude[v].unwrap() - a.latitude[v]).abs();
        nu.push(map.longitude[v].unwrap());
        theirs.push(a.longitude[v]);
    }
    dmu /= patch.len() as f64;
    let rho = support::spearman(&nu, &theirs);
    eprintln!("authors' patch: mean |Δμ| = {dmu:.4}, Spearman(ν, their longitude) = {rho:.4}");
    assert!(dmu <= 0.04, "mean |Δμ| = {dmu}");
    assert!(rho.abs() >= 0.9, "Spearman ρ = {rho}");
}

#[test]
fn whole_atlas_map_is_defined_everywhere_in_unit_range() {
    let Some(a) = load() else { return };
    let map = coordinate_map(&a.mesh, Some(2315), Some(1084), &Region::Whole).unwrap();
    assert_eq!(map.sides, LongitudeSides::Meridian);
    assert_eq!(map.num_defined, a.mesh.vertices.len());
    for v in 0..a.mesh.vertices.len() {
        let (mu, nu) = (map.latitude[v].unwrap(), map.longitude[v].unwrap());
        assert!(
            (0.0..=1.0).contains(&mu) && (0.0..=1.0).contains(&nu),
            "vertex {v}: {mu} {nu}"
        );
    }
    assert_eq!(map.latitude[2315], Some(0.0));
    assert_eq!(map.latitude[1084], Some(1.0));
    // ν covers its range: the seam (0) on one side of p, values near 1 on the other.
    let max = map.longitude.iter().map(|x| x.unwrap()).fold(0.0, f64::max);
    assert!(max > 0.95, "max ν = {max}");
    let whole_patch: Vec<f64> = (0..a.latitude.len())
        .filter(|&v| a.latitude[v] >= 0.0)
        .map(|v| map.latitude[v].unwrap() - a.latitude[v])
        .collect();
    let dmu = whole_patch.iter().map(|x| x.abs()).sum::<f64>() / whole_patch.len() as f64;
    eprintln!("whole-surface μ vs their latitude on the patch: mean |Δμ| = {dmu:.4}");
}
