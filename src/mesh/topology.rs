//! Connectivity of a triangle mesh: edges, adjacency, boundary loops,
//! connected components and non-manifold configurations.
//!
//! Everything here works on arbitrary (possibly non-manifold) triangle soups
//! with valid indices; nothing assumes a half-edge structure can be built.

use super::TriMesh;

/// Compressed rows of `u32`s: row `r` is `items[offsets[r]..offsets[r + 1]]`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Csr {
    pub offsets: Vec<usize>,
    pub items: Vec<u32>,
}

impl Csr {
    pub fn row(&self, r: usize) -> &[u32] {
        &self.items[self.offsets[r]..self.offsets[r + 1]]
    }

    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Builds rows from `(row, item)` pairs by a counting sort, keeping the
    /// order in which the pairs of one row arrive.
    pub fn from_pairs(rows: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Csr {
        let mut offsets = vec![0usize; rows + 1];
        for (r, _) in pairs.clone() {
            offsets[r as usize + 1] += 1;
        }
        for r in 0..rows {
            offsets[r + 1] += offsets[r];
        }
        let mut fill = offsets.clone();
        let mut items = vec![0u32; offsets[rows]];
        for (r, item) in pairs {
            items[fill[r as usize]] = item;
            fill[r as usize] += 1;
        }
        Csr { offsets, items }
    }
}

/// The undirected edges of a mesh, each with the triangles that use it.
///
/// Edge `e` joins `edges[e][0] < edges[e][1]`; edges are sorted. Triangle `t`
/// uses edge `triangle_edges[t][k]` between its corners `k` and `k + 1 (mod 3)`.
#[derive(Clone, Debug)]
pub struct Edges {
    pub edges: Vec<[u32; 2]>,
    /// The triangles incident to each edge, in increasing triangle order.
    pub edge_triangles: Csr,
    pub triangle_edges: Vec<[u32; 3]>,
}

impl Edges {
    pub fn new(mesh: &TriMesh) -> Edges {
        // Corners grouped by the edge's smaller vertex (a counting sort, linear
        // in the mesh), then each small group sorted by the larger vertex and
        // the corner: the order of a full sort by (edge, corner), several
        // times faster on scans of a million corners.
        let start = corner_groups(mesh);
        let n = start.len() - 1;
        let mut fill = start.clone();
        let mut grouped: Vec<(u32, u32)> = vec![(0, 0); mesh.triangles.len() * 3];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let slot = &mut fill[a.min(b) as usize];
                grouped[*slot] = (a.max(b), (t * 3 + k) as u32);
                *slot += 1;
            }
        }
        let mut keyed: Vec<(u64, u32)> = Vec::with_capacity(grouped.len());
        for v in 0..n {
            let group = &mut grouped[start[v]..start[v + 1]];
            group.sort_unstable();
            keyed.extend(group.iter().map(|&(b, corner)| (((v as u64) << 32) | b as u64, corner)));
        }
        let mut edges = Vec::new();
        let mut offsets = vec![0usize];
        let mut items = Vec::with_capacity(keyed.len());
        let mut triangle_edges = vec![[0u32; 3]; mesh.triangles.len()];
        for (i, &(key, corner)) in keyed.iter().enumerate() {
            if i == 0 || keyed[i - 1].0 != key {
                if i != 0 {
                    offsets.push(items.len());
                }
                edges.push([(key >> 32) as u32, key as u32]);
            }
            let e = (edges.len() - 1) as u32;
            let (t, k) = (corner as usize / 3, corner as usize % 3);
            triangle_edges[t][k] = e;
            items.push(t as u32);
        }
        if !keyed.is_empty() {
            offsets.push(items.len());
        }
        Edges {
            edges,
            edge_triangles: Csr { offsets, items },
            triangle_edges,
        }
    }

    pub fn len(&self) -> usize {
        self.edges.len()
    }

    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// Number of triangles using edge `e` (1: boundary, 2: interior, more: non-manifold).
    pub fn valence(&self, e: usize) -> usize {
        self.edge_triangles.offsets[e + 1] - self.edge_triangles.offsets[e]
    }

    /// Edges used by exactly one triangle.
    pub fn boundary_edges(&self) -> Vec<u32> {
        (0..self.len())
            .filter(|&e| self.valence(e) == 1)
            .map(|e| e as u32)
            .collect()
    }

    /// Per vertex of a mesh with `vertex_count` vertices: whether it ends a boundary edge.
    pub fn boundary_vertex_flags(&self, vertex_count: usize) -> Vec<bool> {
        let mut flags = vec![false; vertex_count];
        for e in self.boundary_edges() {
            let [a, b] = self.edges[e as usize];
            flags[a as usize] = true;
            flags[b as usize] = true;
        }
        flags
    }

    /// Edges used by three or more triangles.
    pub fn non_manifold_edges(&self) -> Vec<u32> {
        (0..self.len())
            .filter(|&e| self.valence(e) > 2)
            .map(|e| e as u32)
            .collect()
    }
}

/// The offsets of a counting sort of the corners by their edge's smaller
/// vertex: the corners whose edge starts at `v` get the slots
/// `start[v]..start[v + 1]` (one row per vertex, referenced or not).
fn corner_groups(mesh: &TriMesh) -> Vec<usize> {
    let n = mesh.positions.len().max(
        mesh.triangles
            .iter()
            .flatten()
            .map(|&v| v as usize + 1)
            .max()
            .unwrap_or(0),
    );
    let mut start = vec![0usize; n + 1];
    for tri in &mesh.triangles {
        for k in 0..3 {
            start[tri[k].min(tri[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    start
}

/// Per vertex: whether it ends a boundary edge (an edge of one triangle).
/// The same as [`Edges::boundary_vertex_flags`] without building the edges,
/// at a fraction of the cost on a scan of millions of triangles: each
/// edge's far vertex grouped under its near one (a counting sort), each
/// small group sorted, the values seen once marked.
pub fn boundary_vertex_flags(mesh: &TriMesh) -> Vec<bool> {
    let start = corner_groups(mesh);
    let n = start.len() - 1;
    let mut fill = start[..n].to_vec();
    let mut far = vec![0u32; mesh.triangles.len() * 3];
    for tri in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            far[*slot] = a.max(b);
            *slot += 1;
        }
    }
    let mut flags = vec![false; n];
    for v in 0..n {
        let group = &mut far[start[v]..start[v + 1]];
        group.sort_unstable();
        let mut i = 0;
        while i < group.len() {
            let mut j = i + 1;
            while j < group.len() && group[j] == group[i] {
                j += 1;
            }
            if j - i == 1 {
                flags[v] = true;
                flags[group[i] as usize] = true;
            }
            i = j;
        }
    }
    flags.truncate(mesh.positions.len());
    flags
}

/// Sorted neighbour lists of every vertex (vertices sharing an edge), without
/// the vertex itself. Unreferenced vertices get an empty row.
pub fn vertex_neighbors(mesh: &TriMesh) -> Csr {
    let n = mesh.vertex_count();
    let pairs = mesh.triangles.iter().flat_map(|t| {
        [
            (t[0], t[1]),
            (t[1], t[0]),
            (t[1], t[2]),
            (t[2], t[1]),
            (t[2], t[0]),
            (t[0], t[2]),
        ]
    });
    let raw = Csr::from_pairs(n, pairs);
    let mut offsets = Vec::with_capacity(n + 1);
    let mut items = Vec::with_capacity(raw.items.len() / 2);
    offsets.push(0);
    let mut scratch = Vec::new();
    for v in 0..n {
        scratch.clear();
        scratch.extend(raw.row(v).iter().copied().filter(|&w| w as usize != v));
        scratch.sort_unstable();
        scratch.dedup();
        items.extend_from_slice(&scratch);
        offsets.push(items.len());
    }
    Csr { offsets, items }
}

/// The triangles incident to every vertex, in increasing triangle order.
pub fn vertex_triangles(mesh: &TriMesh) -> Csr {
    let pairs = mesh
        .triangles
        .iter()
        .enumerate()
        .flat_map(|(t, tri)| tri.iter().map(move |&v| (v, t as u32)));
    Csr::from_pairs(mesh.vertex_count(), pairs)
}

/// For every triangle and each of its edges `k` (corners `k`, `k + 1`), the
/// triangle across that edge, or `u32::MAX` where the edge is a boundary or
/// non-manifold edge (no unique neighbour).
pub fn triangle_neighbors(mesh: &TriMesh, edges: &Edges) -> Vec<[u32; 3]> {
    (0..mesh.triangle_count())
        .map(|t| {
            edges.triangle_edges[t].map(|e| {
                let faces = edges.edge_triangles.row(e as usize);
                match faces {
                    [f, g] if *f as usize == t => *g,
                    [f, g] if *g as usize == t => *f,
                    _ => u32::MAX,
                }
            })
        })
        .collect()
}

/// Ordered boundary loops. Each loop lists its vertices in the direction of
/// the triangle edges that bound it (so the surface lies to the left when
/// walking the loop with the normal pointing up); loops are sorted by their
/// smallest vertex, and each starts at its smallest vertex.
///
/// On a manifold mesh every boundary vertex has one outgoing boundary edge and
/// the loops are unique. Where several boundary loops touch at one vertex (a
/// non-manifold vertex), the walk continues along the unused outgoing edge
/// that comes first in edge order, which keeps the result deterministic.
pub fn boundary_loops(mesh: &TriMesh) -> Vec<Vec<u32>> {
    let edges = Edges::new(mesh);
    // Directed boundary half-edges, oriented as in their triangle.
    let mut directed = Vec::new();
    for e in edges.boundary_edges() {
        let t = edges.edge_triangles.row(e as usize)[0] as usize;
        let tri = mesh.triangles[t];
        let k = (0..3)
            .find(|&k| edges.triangle_edges[t][k] == e)
            .expect("edge of its triangle");
        directed.push((tri[k], tri[(k + 1) % 3]));
    }
    directed.sort_unstable();
    let outgoing = Csr::from_pairs(
        mesh.vertex_count(),
        directed.iter().enumerate().map(|(i, &(a, _))| (a, i as u32)),
    );
    let mut used = vec![false; directed.len()];
    let mut loops = Vec::new();
    for start in 0..directed.len() {
        if used[start] {
            continue;
        }
        let mut cycle = Vec::new();
        let mut h = start;
        loop {
            used[h] = true;
            let (a, b) = directed[h];
            cycle.push(a);
            match outgoing.row(b as usize).iter().find(|&&next| !used[next as usize]) {
                Some(&next) => h = next as usize,
                None => break, // closed (back at the start) or an open chain
            }
        }
        let min_pos = cycle.iter().enumerate().min_by_key(|&(_, &v)| v).map(|(i, _)| i);
        cycle.rotate_left(min_pos.unwrap_or(0));
        loops.push(cycle);
    }
    loops.sort_by_key(|l| l[0]);
    loops
}

/// A small union-find with path halving and union by size.
pub(crate) struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }

    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = self.parent[x as usize];
        }
        x
    }

    pub fn union(&mut self, a: u32, b: u32) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
    }
}

/// Connected components over shared vertices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Components {
    /// Component of every vertex; components are numbered by decreasing size
    /// (number of triangles, then vertices), so component 0 is the largest.
    /// An unreferenced vertex is a component of its own with no triangle.
    pub vertex_component: Vec<u32>,
    /// Number of triangles in each component.
    pub triangle_counts: Vec<usize>,
    /// Number of vertices in each component.
    pub vertex_counts: Vec<usize>,
}

impl Components {
    pub fn count(&self) -> usize {
        self.triangle_counts.len()
    }
}

/// Splits the mesh into connected components (triangles connected through
/// shared vertices).
pub fn connected_components(mesh: &TriMesh) -> Components {
    let n = mesh.vertex_count();
    let mut uf = UnionFind::new(n);
    for t in &mesh.triangles {
        uf.union(t[0], t[1]);
        uf.union(t[0], t[2]);
    }
    let mut root_id = vec![u32::MAX; n];
    let mut raw = vec![0u32; n];
    let mut count = 0u32;
    for v in 0..n {
        let r = uf.find(v as u32) as usize;
        if root_id[r] == u32::MAX {
            root_id[r] = count;
            count += 1;
        }
        raw[v] = root_id[r];
    }
    let mut tri_counts = vec![0usize; count as usize];
    let mut vert_counts = vec![0usize; count as usize];
    for t in &mesh.triangles {
        tri_counts[raw[t[0] as usize] as usize] += 1;
    }
    for &c in &raw {
        vert_counts[c as usize] += 1;
    }
    let mut order: Vec<u32> = (0..count).collect();
    order.sort_by_key(|&c| {
        (
            std::cmp::Reverse(tri_counts[c as usize]),
            std::cmp::Reverse(vert_counts[c as usize]),
            c,
        )
    });
    let mut rank = vec![0u32; count as usize];
    for (new, &old) in order.iter().enumerate() {
        rank[old as usize] = new as u32;
    }
    Components {
        vertex_component: raw.iter().map(|&c| rank[c as usize]).collect(),
        triangle_counts: order.iter().map(|&c| tri_counts[c as usize]).collect(),
        vertex_counts: order.iter().map(|&c| vert_counts[c as usize]).collect(),
    }
}

/// Groups the corners around every vertex into fans: two corners of vertex
/// `v` are in one fan when their triangles share an edge at `v` used by
/// exactly those two triangles. Returns, for every corner `3 t + k`, a fan
/// representative (the fan's smallest corner), plus the number of fans at
/// every vertex.
pub(crate) fn corner_fans(mesh: &TriMesh, edges: &Edges) -> (Vec<u32>, Vec<u32>) {
    // Vertex by vertex: a vertex has a handful of corners, so a union-find
    // over them stays in cache, where one over all corners of a million-vertex
    // scan jumps across memory at every step.
    let n = mesh.vertex_count();
    let corners = Csr::from_pairs(
        n,
        mesh.triangles
            .iter()
            .enumerate()
            .flat_map(|(t, tri)| (0..3).map(move |k| (tri[k], (3 * t + k) as u32))),
    );
    // The corner of triangle t at v (its first, should v appear twice).
    let corner_of = |t: u32, v: u32| -> u32 {
        let tri = mesh.triangles[t as usize];
        let k = tri.iter().position(|&w| w == v).expect("vertex of its triangle");
        t * 3 + k as u32
    };
    let mut rep = vec![0u32; mesh.triangles.len() * 3];
    let mut fan_count = vec![0u32; n];
    let mut parent: Vec<usize> = Vec::new();
    for v in 0..n {
        let cs = corners.row(v);
        parent.clear();
        parent.extend(0..cs.len());
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let slot = |c: u32| cs.binary_search(&c).expect("corner of the vertex");
        for &c in cs {
            let (t, k) = (c / 3, (c % 3) as usize);
            let here = slot(corner_of(t, v as u32));
            // The two edges of t at v: from corner k, and into it.
            for e in [
                edges.triangle_edges[t as usize][k],
                edges.triangle_edges[t as usize][(k + 2) % 3],
            ] {
                if let [f, g] = *edges.edge_triangles.row(e as usize) {
                    let other = if f == t { g } else { f };
                    let there = slot(corner_of(other, v as u32));
                    let (a, b) = (root(&mut parent, here), root(&mut parent, there));
                    // The smaller slot (the smaller corner) is the root.
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        for (i, &c) in cs.iter().enumerate() {
            let r = root(&mut parent, i);
            rep[c as usize] = cs[r];
            fan_count[v] += u32::from(r == i);
        }
    }
    (rep, fan_count)
}

/// Vertices whose incident triangles do not form a single fan (a "bow-tie"
/// or a vertex on a non-manifold edge), in increasing order.
pub fn non_manifold_vertices(mesh: &TriMesh) -> Vec<u32> {
    let edges = Edges::new(mesh);
    let (_, fans) = corner_fans(mesh, &edges);
    let mut out: Vec<u32> = (0..mesh.vertex_count() as u32)
        .filter(|&v| fans[v as usize] > 1)
        .collect();
    for e in edges.non_manifold_edges() {
        out.extend_from_slice(&edges.edges[e as usize]);
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// Vertices that no triangle uses.
pub fn unreferenced_vertices(mesh: &TriMesh) -> Vec<u32> {
    let mut used = vec![false; mesh.vertex_count()];
    for t in &mesh.triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    (0..mesh.vertex_count() as u32).filter(|&v| !used[v as usize]).collect()
}

/// Edges used by exactly two triangles that traverse it in the same
/// direction: the two triangles disagree on orientation.
pub fn inconsistently_oriented_edges(mesh: &TriMesh, edges: &Edges) -> Vec<u32> {
    (0..edges.len())
        .filter(|&e| {
            let [f, g] = match *edges.edge_triangles.row(e) {
                [f, g] => [f, g],
                _ => return false,
            };
            let dir = |t: u32| {
                let tri = mesh.triangles[t as usize];
                let k = (0..3)
                    .find(|&k| edges.triangle_edges[t as usize][k] == e as u32)
                    .unwrap();
                tri[k] < tri[(k + 1) % 3]
            };
            dir(f) == dir(g)
        })
        .map(|e| e as u32)
        .collect()
}

/// Patches of consistently oriented triangles, from [`orientation_patches`].
#[derive(Clone, Debug, Default)]
pub struct OrientationPatches {
    /// The patch of every triangle.
    pub triangle_patch: Vec<u32>,
    /// Whether a triangle must be flipped to agree with its patch's seed
    /// (the patch's first triangle).
    pub flip: Vec<bool>,
    /// Triangles per patch.
    pub triangle_counts: Vec<usize>,
}

/// Groups triangles into patches that can be oriented consistently: a
/// breadth-first walk from each unvisited triangle crosses every edge shared
/// by exactly two triangles, marking the neighbour for flipping when both
/// traverse the edge in the same direction. Non-manifold and boundary edges
/// are not crossed, so a patch is at most a connected component. A patch is
/// orientable as found unless it is a Möbius-like surface, where the walk's
/// choice is kept. Flipping every marked triangle makes each patch
/// consistently oriented; a whole patch may still face the wrong way, which
/// only outside knowledge (a view direction, a template) can tell.
pub fn orientation_patches(mesh: &TriMesh, edges: &Edges) -> OrientationPatches {
    let nt = mesh.triangle_count();
    let neighbours = triangle_neighbors(mesh, edges);
    // Direction in which triangle t traverses its k-th edge.
    let forward = |t: usize, k: usize| {
        let tri = mesh.triangles[t];
        tri[k] < tri[(k + 1) % 3]
    };
    let mut patch = vec![u32::MAX; nt];
    let mut flip = vec![false; nt];
    let mut counts = Vec::new();
    let mut queue = std::collections::VecDeque::new();
    for seed in 0..nt {
        if patch[seed] != u32::MAX {
            continue;
        }
        let id = counts.len() as u32;
        patch[seed] = id;
        queue.push_back(seed);
        let mut count = 0;
        while let Some(t) = queue.pop_front() {
            count += 1;
            for k in 0..3 {
                let g = neighbours[t][k];
                if g == u32::MAX || patch[g as usize] != u32::MAX {
                    continue;
                }
                let g = g as usize;
                let e = edges.triangle_edges[t][k];
                let kg = (0..3).find(|&j| edges.triangle_edges[g][j] == e).expect("g uses e");
                // Consistent neighbours traverse the shared edge in opposite directions.
                let same_direction = forward(t, k) == forward(g, kg);
                flip[g] = flip[t] ^ same_direction;
                patch[g] = id;
                queue.push_back(g);
            }
        }
        counts.push(count);
    }
    OrientationPatches {
        triangle_patch: patch,
        flip,
        triangle_counts: counts,
    }
}

/// Euler characteristic V - E + F over the referenced vertices.
pub fn euler_characteristic(mesh: &TriMesh, edges: &Edges) -> i64 {
    let referenced = mesh.vertex_count() - unreferenced_vertices(mesh).len();
    referenced as i64 - edges.len() as i64 + mesh.triangle_count() as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::{grid, octahedron};

    #[test]
    fn grid_edges_and_boundary() {
        let m = grid(3, |_, _| 0.0);
        let e = Edges::new(&m);
        // 3x3 squares: 24 horizontal/vertical edges + 9 diagonals.
        assert_eq!(e.len(), 33);
        assert_eq!(e.boundary_edges().len(), 12);
        assert!(e.non_manifold_edges().is_empty());
        assert_eq!(euler_characteristic(&m, &e), 1);
        let loops = boundary_loops(&m);
        assert_eq!(loops.len(), 1);
        // Counter-clockwise seen from +z (the normal side): 0 -> 1 -> 2 -> 3 -> 7 ...
        assert_eq!(loops[0], vec![0, 1, 2, 3, 7, 11, 15, 14, 13, 12, 8, 4]);
    }

    #[test]
    fn orientation_patches_undo_scattered_flips() {
        let reference = grid(6, |x, y| 0.1 * x * y);
        let mut m = reference.clone();
        for t in (0..m.triangle_count()).filter(|t| t % 3 == 1 || t % 7 == 5) {
            m.triangles[t].swap(1, 2);
        }
        assert!(!inconsistently_oriented_edges(&m, &Edges::new(&m)).is_empty());
        let p = orientation_patches(&m, &Edges::new(&m));
        assert_eq!(p.triangle_counts, vec![m.triangle_count()]);
        for (t, &f) in p.flip.iter().enumerate() {
            if f {
                m.triangles[t].swap(1, 2);
            }
        }
        assert!(inconsistently_oriented_edges(&m, &Edges::new(&m)).is_empty());
        // The seed (triangle 0) keeps its winding, so the grid is now as built.
        assert_eq!(m.triangles, reference.triangles);
    }

    #[test]
    fn closed_mesh_has_no_boundary() {
        let m = octahedron();
        let e = Edges::new(&m);
        assert!(boundary_loops(&m).is_empty());
        assert_eq!(euler_characteristic(&m, &e), 2);
        assert!(inconsistently_oriented_edges(&m, &e).is_empty());
        let nb = triangle_neighbors(&m, &e);
        assert!(nb.iter().flatten().all(|&t| t != u32::MAX));
    }

    #[test]
    fn components_sorted_by_size() {
        let mut m = grid(2, |_, _| 0.0);
        let offset = m.vertex_count() as u32;
        let small = octahedron();
        m.positions.extend(
            small
                .positions
                .iter()
                .map(|p| p + nalgebra::Vector3::new(10.0, 0.0, 0.0)),
        );
        m.triangles
            .extend(small.triangles.iter().take(1).map(|t| t.map(|i| i + offset)));
        let c = connected_components(&m);
        // grid, one triangle, and three unreferenced octahedron vertices.
        assert_eq!(c.count(), 5);
        assert_eq!(c.triangle_counts, vec![8, 1, 0, 0, 0]);
        assert_eq!(c.vertex_component[0], 0);
        assert_eq!(c.vertex_component[offset as usize], 1);
        assert_eq!(unreferenced_vertices(&m).len(), 3);
    }

    /// A grid with scattered triangles removed (bow-ties where two removed
    /// triangles touch at a corner), one fin and one bow-tie glued on.
    fn holed_grid() -> TriMesh {
        let mut m = grid(8, |x, y| 0.1 * x * y);
        let mut t = 0;
        m.triangles.retain(|_| {
            t += 1;
            t % 5 != 0 && t % 11 != 3
        });
        let n = m.vertex_count() as u32;
        m.positions.extend([
            nalgebra::Point3::new(0.5, 0.5, 1.0),
            nalgebra::Point3::new(9.0, 9.0, 0.0),
        ]);
        let [a, b, _] = m.triangles[20];
        m.triangles.push([a, b, n]);
        m.triangles.push([a, n + 1, b + 7]);
        m
    }

    #[test]
    fn boundary_flags_without_edges_match_the_edges() {
        for m in [grid(5, |_, _| 0.0), octahedron(), holed_grid()] {
            assert_eq!(
                boundary_vertex_flags(&m),
                Edges::new(&m).boundary_vertex_flags(m.vertex_count())
            );
        }
        assert!(boundary_vertex_flags(&holed_grid()).iter().filter(|&&b| b).count() > 32);
    }

    #[test]
    fn fans_match_a_union_find_over_all_corners() {
        // The reference: corners of triangles that share a two-triangle edge
        // joined at both of its vertices, over the whole mesh at once.
        let m = holed_grid();
        let e = Edges::new(&m);
        let mut uf = UnionFind::new(m.triangle_count() * 3);
        let corner = |t: u32, v: u32| t * 3 + m.triangles[t as usize].iter().position(|&w| w == v).unwrap() as u32;
        for i in 0..e.len() {
            if let [f, g] = *e.edge_triangles.row(i) {
                for v in e.edges[i] {
                    uf.union(corner(f, v), corner(g, v));
                }
            }
        }
        let (rep, fans) = corner_fans(&m, &e);
        let mut roots = vec![std::collections::HashSet::new(); m.vertex_count()];
        for (t, tri) in m.triangles.iter().enumerate() {
            for (k, &v) in tri.iter().enumerate() {
                roots[v as usize].insert(uf.find((3 * t + k) as u32));
            }
        }
        for v in 0..m.vertex_count() {
            assert_eq!(fans[v] as usize, roots[v].len(), "vertex {v}");
        }
        // Same fan in the reference exactly when the same representative.
        for a in 0..rep.len() {
            for b in 0..rep.len() {
                let (ta, tb) = (a / 3, b / 3);
                if m.triangles[ta][a % 3] == m.triangles[tb][b % 3] {
                    assert_eq!(
                        rep[a] == rep[b],
                        uf.find(a as u32) == uf.find(b as u32),
                        "corners {a}, {b}"
                    );
                }
            }
        }
        assert!(fans.iter().any(|&f| f > 1), "the mesh has split vertices to find");
    }

    #[test]
    fn bow_tie_and_fin_are_non_manifold() {
        // Two triangles sharing only vertex 0.
        let p = vec![nalgebra::Point3::origin(); 5];
        let bow = TriMesh::new(p.clone(), vec![[0, 1, 2], [0, 3, 4]]);
        assert_eq!(non_manifold_vertices(&bow), vec![0]);
        // Three triangles on edge (0, 1).
        let fin = TriMesh::new(p, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
        let e = Edges::new(&fin);
        assert_eq!(e.non_manifold_edges().len(), 1);
        assert_eq!(non_manifold_vertices(&fin), vec![0, 1]);
    }
}
