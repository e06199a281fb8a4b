//! Connectivity of a triangle mesh: edges, adjacency, components, boundaries, Euler
//! characteristic, genus, manifoldness and orientability.
//!
//! [`Topology::new`] builds every table once (O(F log F)); the queries are then cheap. Geodesics
//! (fast marching needs vertex→faces and edge→faces) and rendering (consistent normals need
//! [`Topology::orientation`]) build on it.
//!
//! Conventions: edge `k` of face `f` joins corners `k` and `(k + 1) % 3`. Edges are stored once,
//! as `[a, b]` with `a < b`, sorted. A triangle with a repeated vertex index has no edges and no
//! surface: it is left out of every table (see [`Topology::skipped_faces`]) and counted by
//! [`crate::quality::degenerate_triangles`]. Vertices that no triangle uses are
//! "unreferenced" and belong to no component.

use crate::Mesh;

/// Marks a missing entry (an edge of a skipped face, a missing neighbour).
pub const NONE: u32 = u32::MAX;

/// Adjacency tables of a mesh. Built once from a [`Mesh`]; it does not borrow it.
#[derive(Debug, Clone)]
pub struct Topology {
    num_vertices: usize,
    triangles: Vec<[u32; 3]>,
    edges: Vec<[u32; 2]>,
    face_edges: Vec<[u32; 3]>,
    edge_face_start: Vec<u32>,
    edge_face_list: Vec<u32>,
    vertex_face_start: Vec<u32>,
    vertex_face_list: Vec<u32>,
    vertex_edge_start: Vec<u32>,
    vertex_edge_list: Vec<u32>,
    skipped_faces: Vec<u32>,
}

/// One connected component (faces connected through shared vertices).
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Faces of the component, ascending.
    pub faces: Vec<u32>,
    pub num_vertices: usize,
    pub num_edges: usize,
    /// χ = V − E + F.
    pub euler_characteristic: i64,
    pub boundary_loops: usize,
    /// No boundary edges.
    pub closed: bool,
    /// No non-manifold edges or vertices.
    pub manifold: bool,
    /// A consistent orientation of its faces exists.
    pub orientable: bool,
    /// The faces as stored are consistently oriented.
    pub consistently_oriented: bool,
    /// g = (2 − χ − b) / 2 for an orientable manifold component with b boundary loops (a closed
    /// one: g = 1 − χ/2); `None` when the surface is not an orientable manifold.
    pub genus: Option<i64>,
}

/// Labels from a connected-components pass.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Labels {
    /// Per item, its component in `0..count`, or [`NONE`] for items in no component.
    pub label: Vec<u32>,
    pub count: usize,
}

struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
        }
    }
}

/// Number the union-find classes of the members `0..n` consecutively, in order of first
/// appearance; non-members get [`NONE`].
fn labels_from(uf: &mut UnionFind, n: usize, member: impl Fn(usize) -> bool) -> Labels {
    let mut root_label = vec![NONE; n];
    let mut count = 0u32;
    let label = (0..n)
        .map(|i| {
            if !member(i) {
                return NONE;
            }
            let r = uf.find(i as u32) as usize;
            if root_label[r] == NONE {
                root_label[r] = count;
                count += 1;
            }
            root_label[r]
        })
        .collect();
    Labels {
        label,
        count: count as usize,
    }
}

/// Compressed rows: for each key in `0..n`, the values of `pairs` with that key, in order.
fn csr(n: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for (k, _) in pairs.clone() {
        start[k as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut list = vec![0u32; start[n] as usize];
    for (k, v) in pairs {
        list[fill[k as usize] as usize] = v;
        fill[k as usize] += 1;
    }
    (start, list)
}

impl Topology {
    /// Build the tables. The mesh must be valid ([`Mesh::validate`]); indices are trusted.
    pub fn new(mesh: &Mesh) -> Topology {
        let nv = mesh.num_vertices();
        let triangles = mesh.triangles.clone();
        let mut skipped_faces = Vec::new();
        // (a, b, face, k) for every edge of every proper face.
        let mut half: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * triangles.len());
        for (f, t) in triangles.iter().enumerate() {
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                skipped_faces.push(f as u32);
                continue;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                half.push((a.min(b), a.max(b), f as u32, k as u8));
            }
        }
        half.sort_unstable();
        let mut edges: Vec<[u32; 2]> = Vec::new();
        let mut face_edges = vec![[NONE; 3]; triangles.len()];
        let mut edge_of_half = Vec::with_capacity(half.len());
        for &(a, b, f, k) in &half {
            if edges.last() != Some(&[a, b]) {
                edges.push([a, b]);
            }
            let e = (edges.len() - 1) as u32;
            face_edges[f as usize][k as usize] = e;
            edge_of_half.push(e);
        }
        let (edge_face_start, edge_face_list) = csr(
            edges.len(),
            half.iter()
                .zip(&edge_of_half)
                .map(|(&(_, _, f, _), &e)| (e, f)),
        );
        let proper = |f: &usize| skipped_faces.binary_search(&(*f as u32)).is_err();
        let (vertex_face_start, vertex_face_list) = csr(
            nv,
            (0..triangles.len())
                .filter(proper)
                .flat_map(|f| triangles[f].map(|v| (v, f as u32))),
        );
        let (vertex_edge_start, vertex_edge_list) = csr(
            nv,
            edges
                .iter()
                .enumerate()
                .flat_map(|(e, &[a, b])| [(a, e as u32), (b, e as u32)]),
        );
        Topology {
            num_vertices: nv,
            triangles,
            edges,
            face_edges,
            edge_face_start,
            edge_face_list,
            vertex_face_start,
            vertex_face_list,
            vertex_edge_start,
            vertex_edge_list,
            skipped_faces,
        }
    }

    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    pub fn num_faces(&self) -> usize {
        self.triangles.len()
    }

    pub fn num_edges(&self) -> usize {
        self.edges.len()
    }

    /// The triangles the tables were built from.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Every edge once, `[a, b]` with `a < b`, sorted.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// The index of the edge joining `a` and `b` (either order), if any face has it.
    pub fn edge_index(&self, a: u32, b: u32) -> Option<usize> {
        self.edges.binary_search(&[a.min(b), a.max(b)]).ok()
    }

    /// Edge `k` of face `f` joins corners `k` and `k + 1`; [`NONE`] for skipped faces.
    pub fn face_edges(&self, f: usize) -> [u32; 3] {
        self.face_edges[f]
    }

    /// The faces having edge `e` (two on a manifold interior edge, one on the boundary).
    pub fn edge_faces(&self, e: usize) -> &[u32] {
        &self.edge_face_list[self.edge_face_start[e] as usize..self.edge_face_start[e + 1] as usize]
    }

    /// The faces having vertex `v`.
    pub fn vertex_faces(&self, v: usize) -> &[u32] {
        &self.vertex_face_list
            [self.vertex_face_start[v] as usize..self.vertex_face_start[v + 1] as usize]
    }

    /// The edges having vertex `v`.
    pub fn vertex_edges(&self, v: usize) -> &[u32] {
        &self.vertex_edge_list
            [self.vertex_edge_start[v] as usize..self.vertex_edge_start[v + 1] as usize]
    }

    /// The vertices joined to `v` by an edge.
    pub fn vertex_neighbors(&self, v: usize) -> impl Iterator<Item = u32> + '_ {
        self.vertex_edges(v).iter().map(move |&e| {
            let [a, b] = self.edges[e as usize];
            if a as usize == v { b } else { a }
        })
    }

    /// The faces sharing an edge with face `f` (each once per shared edge).
    pub fn face_neighbors(&self, f: usize) -> impl Iterator<Item = u32> + '_ {
        self.face_edges[f]
            .into_iter()
            .filter(|&e| e != NONE)
            .flat_map(move |e| self.edge_faces(e as usize).iter().copied())
            .filter(move |&g| g as usize != f)
    }

    /// Per face, the face across each of its edges when that edge has exactly two faces, else
    /// [`NONE`] (boundary, non-manifold, or skipped face).
    pub fn face_adjacency(&self) -> Vec<[u32; 3]> {
        (0..self.num_faces())
            .map(|f| {
                self.face_edges[f].map(|e| {
                    if e == NONE {
                        return NONE;
                    }
                    match self.edge_faces(e as usize) {
                        &[a, b] => {
                            if a as usize == f {
                                b
                            } else {
                                a
                            }
                        }
                        _ => NONE,
                    }
                })
            })
            .collect()
    }

    /// Faces that have a repeated vertex index and so take no part in the tables.
    pub fn skipped_faces(&self) -> &[u32] {
        &self.skipped_faces
    }

    /// Vertices used by no (proper) face.
    pub fn unreferenced_vertices(&self) -> Vec<u32> {
        (0..self.num_vertices)
            .filter(|&v| self.vertex_faces(v).is_empty())
            .map(|v| v as u32)
            .collect()
    }

    /// Edges with exactly one face.
    pub fn boundary_edges(&self) -> Vec<u32> {
        (0..self.num_edges())
            .filter(|&e| self.edge_faces(e).len() == 1)
            .map(|e| e as u32)
            .collect()
    }

    /// Edges with more than two faces.
    pub fn non_manifold_edges(&self) -> Vec<u32> {
        (0..self.num_edges())
            .filter(|&e| self.edge_faces(e).len() > 2)
            .map(|e| e as u32)
            .collect()
    }

    /// Vertices whose faces do not form a single fan (connected through edges at the vertex):
    /// two cones touching at a tip, or sheets meeting at one point.
    pub fn non_manifold_vertices(&self) -> Vec<u32> {
        let mut out = Vec::new();
        let mut local: Vec<u32> = Vec::new();
        for v in 0..self.num_vertices {
            let faces = self.vertex_faces(v);
            if faces.len() < 2 {
                continue;
            }
            local.clear();
            local.extend(0..faces.len() as u32);
            let mut uf = UnionFind {
                parent: local.clone(),
            };
            for &e in self.vertex_edges(v) {
                let ef = self.edge_faces(e as usize);
                let first = faces.iter().position(|&f| f == ef[0]);
                for &g in &ef[1..] {
                    if let (Some(i), Some(j)) = (first, faces.iter().position(|&f| f == g)) {
                        uf.union(i as u32, j as u32);
                    }
                }
            }
            let root = uf.find(0);
            if (1..faces.len() as u32).any(|i| uf.find(i) != root) {
                out.push(v as u32);
            }
        }
        out
    }

    /// No boundary edges (every edge has two or more faces).
    pub fn is_closed(&self) -> bool {
        (0..self.num_edges()).all(|e| self.edge_faces(e).len() >= 2)
    }

    /// No non-manifold edges or vertices.
    pub fn is_manifold(&self) -> bool {
        self.non_manifold_edges().is_empty() && self.non_manifold_vertices().is_empty()
    }

    /// Boundary loops as vertex cycles (first vertex not repeated at the end). On a manifold
    /// each boundary vertex has two boundary edges and the loops are unique; at a non-manifold
    /// boundary vertex the walk takes the first unused edge.
    pub fn boundary_loops(&self) -> Vec<Vec<u32>> {
        let boundary = self.boundary_edges();
        let mut used = vec![false; self.num_edges()];
        let is_boundary = |e: u32| self.edge_faces(e as usize).len() == 1;
        let mut loops = Vec::new();
        for &start_edge in &boundary {
            if used[start_edge as usize] {
                continue;
            }
            used[start_edge as usize] = true;
            let [start, mut current] = self.edges[start_edge as usize];
            let mut cycle = vec![start];
            while current != start {
                cycle.push(current);
                let next = self
                    .vertex_edges(current as usize)
                    .iter()
                    .copied()
                    .find(|&e| is_boundary(e) && !used[e as usize]);
                let Some(e) = next else {
                    break; // an open chain: only possible through non-manifold vertices
                };
                used[e as usize] = true;
                let [a, b] = self.edges[e as usize];
                current = if a == current { b } else { a };
            }
            loops.push(cycle);
        }
        loops
    }

    /// Components of vertices joined by edges; unreferenced vertices get [`NONE`].
    pub fn vertex_components(&self) -> Labels {
        let mut uf = UnionFind::new(self.num_vertices);
        for &[a, b] in &self.edges {
            uf.union(a, b);
        }
        labels_from(&mut uf, self.num_vertices, |v| {
            !self.vertex_faces(v).is_empty()
        })
    }

    /// Components of faces joined through shared vertices (the same partition as
    /// [`Topology::vertex_components`]); skipped faces get [`NONE`].
    pub fn face_components(&self) -> Labels {
        let vertex = self.vertex_components();
        let label = (0..self.num_faces())
            .map(|f| {
                if self.face_edges[f][0] == NONE {
                    NONE
                } else {
                    vertex.label[self.triangles[f][0] as usize]
                }
            })
            .collect();
        Labels {
            label,
            count: vertex.count,
        }
    }

    /// Components of faces joined through shared edges (faces touching only at a vertex are
    /// apart); skipped faces get [`NONE`].
    pub fn edge_connected_face_components(&self) -> Labels {
        let mut uf = UnionFind::new(self.num_faces());
        for e in 0..self.num_edges() {
            let fs = self.edge_faces(e);
            for &g in &fs[1..] {
                uf.union(fs[0], g);
            }
        }
        labels_from(&mut uf, self.num_faces(), |f| self.face_edges[f][0] != NONE)
    }

    /// χ = V − E + F over the referenced vertices and proper faces.
    pub fn euler_characteristic(&self) -> i64 {
        let v = (0..self.num_vertices)
            .filter(|&v| !self.vertex_faces(v).is_empty())
            .count() as i64;
        v - self.num_edges() as i64 + (self.num_faces() - self.skipped_faces.len()) as i64
    }

    /// Per face, whether to reverse it so that every component is consistently oriented
    /// (each manifold edge traversed in opposite directions by its two faces). The first face
    /// of each component keeps its winding. `None` when some component is non-orientable or
    /// has a non-manifold edge.
    pub fn orientation(&self) -> Option<Vec<bool>> {
        let (flip, ok) = self.orient();
        ok.iter().all(|&o| o).then_some(flip)
    }

    /// Whether the faces as stored are consistently oriented.
    pub fn is_consistently_oriented(&self) -> bool {
        self.orientation().is_some_and(|flip| {
            // Orientation is decided per edge-connected component, starting unflipped.
            flip.iter().all(|&f| !f)
        })
    }

    /// Breadth-first propagation over edges with two faces. Returns the flips and, per
    /// edge-connected face component, whether it was consistent (and free of non-manifold edges).
    fn orient(&self) -> (Vec<bool>, Vec<bool>) {
        let comps = self.edge_connected_face_components();
        let mut ok = vec![true; comps.count];
        let mut flip = vec![false; self.num_faces()];
        let mut seen = vec![false; self.num_faces()];
        let mut queue = std::collections::VecDeque::new();
        for e in self.non_manifold_edges() {
            ok[comps.label[self.edge_faces(e as usize)[0] as usize] as usize] = false;
        }
        for start in 0..self.num_faces() {
            if seen[start] || self.face_edges[start][0] == NONE {
                continue;
            }
            seen[start] = true;
            queue.push_back(start);
            while let Some(f) = queue.pop_front() {
                for k in 0..3 {
                    let e = self.face_edges[f][k] as usize;
                    let &[g1, g2] = self.edge_faces(e) else {
                        continue;
                    };
                    let g = if g1 as usize == f { g2 } else { g1 } as usize;
                    // Same direction of the shared edge in both faces → opposite windings.
                    let same = self.edge_direction(f, e) == self.edge_direction(g, e);
                    let want = flip[f] ^ same;
                    if seen[g] {
                        if flip[g] != want {
                            ok[comps.label[f] as usize] = false;
                        }
                    } else {
                        seen[g] = true;
                        flip[g] = want;
                        queue.push_back(g);
                    }
                }
            }
        }
        (flip, ok)
    }

    /// Whether face `f` traverses edge `e` from its lower to its higher vertex.
    fn edge_direction(&self, f: usize, e: usize) -> bool {
        let t = self.triangles[f];
        let k = self.face_edges[f]
            .iter()
            .position(|&x| x as usize == e)
            .expect("edge belongs to face");
        t[k] < t[(k + 1) % 3]
    }

    /// Connected components (faces joined through shared vertices) with their topology.
    pub fn components(&self) -> Vec<Component> {
        let labels = self.face_components();
        let n = labels.count;
        let mut faces: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (f, &l) in labels.label.iter().enumerate() {
            if l != NONE {
                faces[l as usize].push(f as u32);
            }
        }
        let vlabels = self.vertex_components();
        let mut num_vertices = vec![0usize; n];
        for &l in &vlabels.label {
            if l != NONE {
                num_vertices[l as usize] += 1;
            }
        }
        let mut num_edges = vec![0usize; n];
        let mut closed = vec![true; n];
        let mut manifold = vec![true; n];
        for (e, &[a, _]) in self.edges.iter().enumerate() {
            let c = vlabels.label[a as usize] as usize;
            num_edges[c] += 1;
            match self.edge_faces(e).len() {
                1 => closed[c] = false,
                2 => {}
                _ => manifold[c] = false,
            }
        }
        for v in self.non_manifold_vertices() {
            manifold[vlabels.label[v as usize] as usize] = false;
        }
        let mut loops = vec![0usize; n];
        for l in self.boundary_loops() {
            loops[vlabels.label[l[0] as usize] as usize] += 1;
        }
        let (flip, edge_ok) = self.orient();
        let edge_comps = self.edge_connected_face_components();
        let mut orientable = vec![true; n];
        let mut consistent = vec![true; n];
        for f in 0..self.num_faces() {
            let l = labels.label[f];
            if l == NONE {
                continue;
            }
            if !edge_ok[edge_comps.label[f] as usize] {
                orientable[l as usize] = false;
            }
            if flip[f] {
                consistent[l as usize] = false;
            }
        }
        (0..n)
            .map(|c| {
                let chi = num_vertices[c] as i64 - num_edges[c] as i64 + faces[c].len() as i64;
                let twice_genus = 2 - chi - loops[c] as i64;
                let genus =
                    (manifold[c] && orientable[c] && twice_genus >= 0 && twice_genus % 2 == 0)
                        .then_some(twice_genus / 2);
                Component {
                    faces: std::mem::take(&mut faces[c]),
                    num_vertices: num_vertices[c],
                    num_edges: num_edges[c],
                    euler_characteristic: chi,
                    boundary_loops: loops[c],
                    closed: closed[c],
                    manifold: manifold[c],
                    orientable: orientable[c],
                    consistently_oriented: consistent[c] && orientable[c],
                    genus,
                }
            })
            .collect()
    }
}
