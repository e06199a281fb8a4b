//! Back-face culling of closed meshes, with the orientation taken from topology.
//!
//! On a closed, manifold, consistently oriented surface that does not intersect itself and lies
//! entirely in front of the camera (so the camera is outside it), the ray through a pixel centre
//! crosses the surface an even number of times, entering and leaving alternately, and the first
//! crossing enters: a triangle facing away from the camera is never the nearest surface at any
//! pixel, so it can be skipped before it is set up. That holds at the pixel level too, not only
//! for exact rays: the rasterizer's tie rule (top-left, see `raster::setup::setup_piece`) decides a
//! centre on an edge as if it were displaced by an infinitesimal (1, δ), the same for every
//! triangle, and shared edges are evaluated identically by both neighbours, so every pixel
//! centre is covered as often by front-facing as by back-facing triangles of a closed surface
//! (its projection has degree 0) and a centre covered by a back face is also covered by a front
//! face: the coverage is unchanged. Only the depth test tells them apart, and there the front
//! surface is nearer; the outputs change only where the two were within a rounding of each
//! other (at the silhouette, where they meet). `tests/fast_path_identity.rs` checks this on the
//! three cases' ossicles at the ground-truth and turned poses.
//!
//! The shared meshes' file winding is inconsistent (`incusreg_mesh::orient`), so it is never
//! trusted: the winding is made consistent by propagation over shared edges
//! ([`Topology::orientation`]) and outward by the sign of each component's enclosed volume.
//! Components that are open, non-manifold or non-orientable are never culled, nor is any mesh
//! with a vertex behind the near plane (the camera could then be inside it), which the caller
//! checks per pose.
//!
//! The topology costs far more than a 64×64 crop (~2 ms for the 4908 triangles of the
//! ossicles), so it is computed once per mesh and kept in a small per-thread cache keyed by the
//! exact bytes of the vertices and triangles (comparing them costs ~2 % of a crop; a key that
//! only looked at addresses would go stale when a buffer is reused for another mesh). A mesh
//! rendered only once (a single frame from the command line) would pay for the topology
//! without ever gaining from it, so it is computed the second time a mesh is seen: the first
//! time only a hash of the mesh is remembered. The hash only decides when to compute; a
//! collision merely computes the windings early, of the mesh actually given.

use std::cell::RefCell;
use std::hash::Hasher;
use std::sync::Arc;

use incusreg_mesh::{Mesh, Topology};

/// Per triangle: `+1` when its stored winding is outward, `−1` when inward, `0` when it must
/// never be culled (open, non-manifold or non-orientable component, or a degenerate face).
pub(crate) type Windings = Arc<[i8]>;

/// Meshes remembered per thread (a scene of a few anatomical structures, rendered again and
/// again with new poses), with their windings and seen once.
const CACHE_SIZE: usize = 8;

struct Entry {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    windings: Windings,
}

#[derive(Default)]
struct Cache {
    /// Most recently used first.
    entries: Vec<Entry>,
    /// Hashes of the meshes seen once.
    seen: Vec<u64>,
}

thread_local! {
    static CACHE: RefCell<Cache> = RefCell::new(Cache::default());
}

fn bytes<T: Copy>(s: &[T]) -> &[u8] {
    // SAFETY: only used for `[f64; 3]` and `[u32; 3]`, which have no padding; any byte of them
    // is initialised.
    unsafe { std::slice::from_raw_parts(s.as_ptr() as *const u8, std::mem::size_of_val(s)) }
}

fn hash(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    h.write(bytes(vertices));
    h.write(bytes(triangles));
    h.finish()
}

/// The windings of a mesh (validated: indices in range, finite vertices), from the cache when
/// this thread has seen the same mesh before; `None` the first time (see the module notes).
pub(crate) fn windings(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Option<Windings> {
    CACHE.with(|cache| {
        let mut cache = cache.borrow_mut();
        let Cache { entries, seen } = &mut *cache;
        if let Some(i) = entries.iter().position(|e| {
            e.triangles.len() == triangles.len()
                && e.vertices.len() == vertices.len()
                && bytes(&e.triangles) == bytes(triangles)
                && bytes(&e.vertices) == bytes(vertices)
        }) {
            let e = entries.remove(i);
            let w = e.windings.clone();
            entries.insert(0, e);
            return Some(w);
        }
        let h = hash(vertices, triangles);
        let Some(i) = seen.iter().position(|&s| s == h) else {
            seen.truncate(CACHE_SIZE - 1);
            seen.insert(0, h);
            return None;
        };
        seen.remove(i);
        let w: Windings = compute(vertices, triangles).into();
        entries.truncate(CACHE_SIZE - 1);
        entries.insert(
            0,
            Entry {
                vertices: vertices.to_vec(),
                triangles: triangles.to_vec(),
                windings: w.clone(),
            },
        );
        Some(w)
    })
}

/// [`windings`] without the cache.
pub(crate) fn compute(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<i8> {
    let mut out = vec![0i8; triangles.len()];
    if triangles.is_empty() {
        return out;
    }
    let mesh = Mesh {
        vertices: vertices.to_vec(),
        triangles: triangles.to_vec(),
        normals: None,
        colors: None,
    };
    let topo = Topology::new(&mesh);
    // `None` when some component cannot be oriented consistently: cull nothing then.
    let Some(flip) = topo.orientation() else {
        return out;
    };
    for c in topo.components() {
        if !(c.closed && c.manifold && c.orientable) {
            continue;
        }
        // Enclosed volume of the consistently wound component (divergence theorem,
        // Σ a · (b × c) / 6): positive when that winding is outward. About the centroid of its
        // vertices, for precision far from the origin.
        let mut centre = [0.0; 3];
        for &f in &c.faces {
            for v in triangles[f as usize] {
                for k in 0..3 {
                    centre[k] += vertices[v as usize][k];
                }
            }
        }
        let n = (3 * c.faces.len()) as f64;
        let centre = centre.map(|s| s / n);
        let mut volume = 0.0;
        for &f in &c.faces {
            let [a, b, cc] = triangles[f as usize].map(|v| {
                let p = vertices[v as usize];
                [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]]
            });
            let bxc = [
                b[1] * cc[2] - b[2] * cc[1],
                b[2] * cc[0] - b[0] * cc[2],
                b[0] * cc[1] - b[1] * cc[0],
            ];
            let v = a[0] * bxc[0] + a[1] * bxc[1] + a[2] * bxc[2];
            volume += if flip[f as usize] { -v } else { v };
        }
        if !(volume.is_finite() && volume != 0.0) {
            continue;
        }
        for &f in &c.faces {
            let outward = flip[f as usize] == (volume < 0.0);
            out[f as usize] = if outward { 1 } else { -1 };
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Forget every mesh this thread has seen.
    pub(crate) fn clear_cache() {
        CACHE.with(|c| *c.borrow_mut() = Cache::default());
    }

    /// A closed octahedron with every other face reversed in the file.
    fn octahedron() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let v = vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        // Outward (counter-clockwise seen from outside) windings.
        let outward = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let t = outward
            .iter()
            .enumerate()
            .map(
                |(i, &[a, b, c]): (usize, &[u32; 3])| {
                    if i % 2 == 1 { [a, c, b] } else { [a, b, c] }
                },
            )
            .collect();
        (v, t)
    }

    #[test]
    fn closed_mesh_windings_follow_topology_not_the_file() {
        let (v, t) = octahedron();
        let w = compute(&v, &t);
        assert_eq!(w, vec![1, -1, 1, -1, 1, -1, 1, -1]);
        // Far from the origin: the same.
        let far: Vec<[f64; 3]> = v
            .iter()
            .map(|p| [p[0] + 1e4, p[1] - 3e3, p[2] + 7e3])
            .collect();
        assert_eq!(compute(&far, &t), w);
    }

    #[test]
    fn open_or_non_manifold_meshes_are_never_culled() {
        let (v, t) = octahedron();
        // A face removed: open.
        assert!(compute(&v, &t[1..]).iter().all(|&w| w == 0));
        // A face duplicated: three faces on its edges.
        let mut dup = t.clone();
        dup.push(t[0]);
        assert!(compute(&v, &dup).iter().all(|&w| w == 0));
        // A closed component next to an open one: only the closed one is culled.
        let mut both_v = v.clone();
        both_v.extend([[5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [5.0, 1.0, 0.0]]);
        let mut both_t = t.clone();
        both_t.push([6, 7, 8]);
        let w = compute(&both_v, &both_t);
        assert!(w[..8].iter().all(|&w| w != 0) && w[8] == 0);
    }

    #[test]
    fn cache_computes_on_second_sight_and_tells_meshes_apart() {
        let (v, t) = octahedron();
        assert!(windings(&v, &t).is_none(), "not on first sight");
        let a = windings(&v, &t).expect("computed on second sight");
        assert_eq!(&a[..], &compute(&v, &t)[..]);
        assert!(Arc::ptr_eq(&a, &windings(&v, &t).unwrap()), "then cached");
        // The same buffer with another winding: a new mesh, never the stale windings.
        let mut t2 = t.clone();
        t2[0].swap(1, 2);
        assert!(windings(&v, &t2).is_none());
        let b = windings(&v, &t2).unwrap();
        assert_eq!(b[0], -a[0]);
        assert_eq!(&b[1..], &a[1..]);
        // Moved vertices: also a new mesh.
        let mut v2 = v.clone();
        v2[0][0] += 1e-12;
        assert!(windings(&v2, &t).is_none());
        assert!(Arc::ptr_eq(&a, &windings(&v, &t).unwrap()));
    }
}
