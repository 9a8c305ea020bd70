//! Repairs that raw scanner output needs before it is a usable surface.
//!
//! [`repair`] runs, in this order: merging of coincident vertices (optional),
//! removal of degenerate and duplicate triangles, splitting of non-manifold
//! edges and vertices, and removal of unreferenced vertices. Every step is
//! counted in the [`RepairReport`], and the report maps every input vertex
//! to its output index so that landmarks and masks can follow.

use super::geometry::triangle_cross;
use super::topology::{Edges, corner_fans};
use super::{MeshError, TriMesh};
use rayon::slice::ParallelSliceMut;
use serde::Serialize;
use std::collections::HashMap;

/// What [`repair`] does. The default removes degenerate and duplicate
/// triangles, splits non-manifold configurations and drops unreferenced
/// vertices, but merges no vertices.
#[derive(Clone, Debug, PartialEq)]
pub struct RepairOptions {
    /// Merge vertices closer than this distance (mesh units); `None` merges
    /// nothing, `Some(0.0)` merges only exactly equal positions.
    pub merge_distance: Option<f64>,
    /// Remove triangles with a repeated vertex or zero area.
    pub remove_degenerate: bool,
    /// Remove triangles over the same three vertices as an earlier one, in either orientation.
    pub remove_duplicates: bool,
    /// Detach the extra triangles of edges used more than twice (or twice in
    /// the same direction) and split vertices whose triangles form several
    /// fans, by duplicating vertices, so that the result is an oriented
    /// 2-manifold with boundary that half-edge libraries accept.
    pub split_non_manifold: bool,
    /// Remove vertices no triangle uses.
    pub remove_unreferenced: bool,
}

impl Default for RepairOptions {
    fn default() -> Self {
        RepairOptions {
            merge_distance: None,
            remove_degenerate: true,
            remove_duplicates: true,
            split_non_manifold: true,
            remove_unreferenced: true,
        }
    }
}

/// What [`repair`] found and changed.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RepairReport {
    pub vertices_in: usize,
    pub triangles_in: usize,
    pub vertices_out: usize,
    pub triangles_out: usize,
    /// Vertices with a NaN or infinite coordinate, removed with their triangles.
    pub non_finite_vertices_removed: usize,
    /// Vertices merged into an earlier coincident one.
    pub merged_vertices: usize,
    pub degenerate_triangles_removed: usize,
    pub duplicate_triangles_removed: usize,
    /// Edges used by more than two triangles, or by two in the same direction.
    pub non_manifold_edges: usize,
    /// Triangles detached from such edges (each got its own copies of the edge's vertices).
    pub triangles_detached: usize,
    /// Vertices whose triangles formed several fans, split into one vertex per fan.
    pub non_manifold_vertices_split: usize,
    /// Vertex copies added by detaching and splitting.
    pub vertices_added: usize,
    pub unreferenced_vertices_removed: usize,
    /// For every input vertex, its index in the output (`u32::MAX`: removed).
    /// A split vertex maps to its first copy.
    #[serde(skip)]
    pub vertex_map: Vec<u32>,
}

impl RepairReport {
    /// True when the repair changed nothing.
    pub fn is_clean(&self) -> bool {
        self.non_finite_vertices_removed
            + self.merged_vertices
            + self.degenerate_triangles_removed
            + self.duplicate_triangles_removed
            + self.triangles_detached
            + self.non_manifold_vertices_split
            + self.unreferenced_vertices_removed
            == 0
    }
}

/// Repairs `mesh` in place, see the module documentation. The mesh must have
/// valid indices; vertices with a non-finite coordinate are always removed,
/// with their triangles. On error the mesh is left unchanged.
pub fn repair(mesh: &mut TriMesh, options: &RepairOptions) -> Result<RepairReport, MeshError> {
    mesh.validate_indices()?;
    if let Some(d) = options.merge_distance {
        if !(d >= 0.0 && d.is_finite()) {
            return Err(MeshError::Invalid(format!(
                "merge distance must be a finite non-negative number, got {d}"
            )));
        }
    }
    let mut report = RepairReport {
        vertices_in: mesh.vertex_count(),
        triangles_in: mesh.triangle_count(),
        vertex_map: (0..mesh.vertex_count() as u32).collect(),
        ..Default::default()
    };
    let finite: Vec<bool> = mesh.positions.iter().map(|p| p.iter().all(|x| x.is_finite())).collect();
    if finite.contains(&false) {
        let map = mesh.retain_vertices(&finite);
        compose(&mut report.vertex_map, &map);
        report.non_finite_vertices_removed = finite.iter().filter(|&&f| !f).count();
    }
    if let Some(d) = options.merge_distance {
        let map = merge_map(mesh, d);
        let merged = map.iter().enumerate().filter(|&(v, &m)| m as usize != v).count();
        if merged > 0 {
            let (compact, count) = compact_targets(&map);
            mesh.remap_vertices(&compact, count);
            compose(&mut report.vertex_map, &compact);
        }
        report.merged_vertices = merged;
    }
    if options.remove_degenerate {
        let before = mesh.triangle_count();
        let positions = &mesh.positions;
        mesh.triangles.retain(|t| {
            if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
                return false;
            }
            let p = t.map(|i| positions[i as usize]);
            let longest = (0..3)
                .map(|k| (p[(k + 1) % 3] - p[k]).norm_squared())
                .fold(0.0, f64::max);
            triangle_cross(&p).norm() > 1e-14 * longest
        });
        report.degenerate_triangles_removed = before - mesh.triangle_count();
    }
    if options.remove_duplicates {
        let before = mesh.triangle_count();
        // Sorted by vertex set, then by position: the first of each run is kept.
        let mut keyed: Vec<([u32; 3], u32)> = mesh
            .triangles
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let mut key = *t;
                key.sort_unstable();
                (key, i as u32)
            })
            .collect();
        // Equal keys are whole duplicates and differ in their index, so the unstable sort is deterministic.
        crate::parallel::install(|| keyed.par_sort_unstable());
        let mut keep = vec![true; before];
        for pair in keyed.windows(2) {
            if pair[0].0 == pair[1].0 {
                keep[pair[1].1 as usize] = false;
            }
        }
        let mut index = 0;
        mesh.triangles.retain(|_| {
            index += 1;
            keep[index - 1]
        });
        report.duplicate_triangles_removed = before - mesh.triangle_count();
    }
    if options.split_non_manifold {
        let before = mesh.vertex_count();
        let (edges, detached, unchanged) = detach_non_manifold_edges(mesh);
        report.non_manifold_edges = edges;
        report.triangles_detached = detached;
        report.non_manifold_vertices_split = split_fans(mesh, unchanged);
        report.vertices_added = mesh.vertex_count() - before;
    }
    if options.remove_unreferenced {
        let unused = super::topology::unreferenced_vertices(mesh);
        if !unused.is_empty() {
            let mut keep = vec![true; mesh.vertex_count()];
            for &v in &unused {
                keep[v as usize] = false;
            }
            let map = mesh.retain_vertices(&keep);
            compose(&mut report.vertex_map, &map);
        }
        report.unreferenced_vertices_removed = unused.len();
    }
    report.vertices_out = mesh.vertex_count();
    report.triangles_out = mesh.triangle_count();
    Ok(report)
}

/// `map[v] = w ≤ v`: the first vertex within `distance` of `v`'s cluster
/// (single linkage through a uniform grid of that cell size).
fn merge_map(mesh: &TriMesh, distance: f64) -> Vec<u32> {
    let n = mesh.vertex_count();
    let mut uf = super::topology::UnionFind::new(n);
    if distance == 0.0 {
        let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(n);
        for (v, p) in mesh.positions.iter().enumerate() {
            // +0.0 and -0.0 are the same position.
            let key = [p.x + 0.0, p.y + 0.0, p.z + 0.0].map(f64::to_bits);
            let w = *first.entry(key).or_insert(v as u32);
            uf.union(w, v as u32);
        }
    } else {
        let cell = |x: f64| (x / distance).floor() as i64;
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::with_capacity(n);
        for (v, p) in mesh.positions.iter().enumerate() {
            let c = [cell(p.x), cell(p.y), cell(p.z)];
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(bucket) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &w in bucket {
                                if (mesh.positions[w as usize] - p).norm() <= distance {
                                    uf.union(w, v as u32);
                                }
                            }
                        }
                    }
                }
            }
            grid.entry(c).or_default().push(v as u32);
        }
    }
    // Representative: the smallest index of each cluster.
    let mut smallest = vec![u32::MAX; n];
    for v in 0..n as u32 {
        let r = uf.find(v) as usize;
        smallest[r] = smallest[r].min(v);
    }
    (0..n as u32).map(|v| smallest[uf.find(v) as usize]).collect()
}

/// Turns "merge into vertex w" targets into a compact renumbering.
fn compact_targets(target: &[u32]) -> (Vec<u32>, usize) {
    let mut new_index = vec![u32::MAX; target.len()];
    let mut count = 0u32;
    for (v, &t) in target.iter().enumerate() {
        if t as usize == v {
            new_index[v] = count;
            count += 1;
        }
    }
    (target.iter().map(|&t| new_index[t as usize]).collect(), count as usize)
}

/// `map := step ∘ map`, keeping removed vertices removed.
fn compose(map: &mut [u32], step: &[u32]) {
    for m in map.iter_mut() {
        if *m != u32::MAX {
            *m = step[*m as usize];
        }
    }
}

/// Gives every triangle that makes an edge non-manifold its own copies of
/// the edge's two vertices. Of the triangles on an edge, the first keeps it,
/// and the first later one running the edge in the opposite direction keeps
/// it too. Returns (edges fixed, triangles detached, and the edges of the
/// result when that is the mesh as it came: most scans need no detaching, and
/// the fans reuse them).
fn detach_non_manifold_edges(mesh: &mut TriMesh) -> (usize, usize, Option<Edges>) {
    let mut edges_fixed = 0;
    let mut detached = 0;
    // A detached triangle's fresh copies can only make its edges unique, so
    // one pass suffices; the loop is a guard against any ordering subtlety.
    for pass in 0..4 {
        let edges = Edges::new(mesh);
        let mut detach: Vec<(usize, usize)> = Vec::new(); // (triangle, corner) pairs
        let mut bad_edges = 0;
        for e in 0..edges.len() {
            let faces = edges.edge_triangles.row(e);
            if faces.len() < 2 {
                continue;
            }
            let dir = |t: u32| {
                let k = (0..3)
                    .find(|&k| edges.triangle_edges[t as usize][k] == e as u32)
                    .unwrap();
                let tri = mesh.triangles[t as usize];
                (k, tri[k] < tri[(k + 1) % 3])
            };
            let (_, first_dir) = dir(faces[0]);
            let partner = faces[1..].iter().position(|&t| dir(t).1 != first_dir).map(|i| i + 1);
            let extra: Vec<u32> = faces
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != 0 && Some(i) != partner)
                .map(|(_, &t)| t)
                .collect();
            if extra.is_empty() {
                continue;
            }
            bad_edges += 1;
            for t in extra {
                let (k, _) = dir(t);
                detach.push((t as usize, k));
                detach.push((t as usize, (k + 1) % 3));
            }
        }
        if detach.is_empty() {
            return (edges_fixed, detached, (pass == 0).then_some(edges));
        }
        edges_fixed += bad_edges;
        detach.sort_unstable();
        detach.dedup();
        let mut triangles_touched: Vec<usize> = detach.iter().map(|&(t, _)| t).collect();
        triangles_touched.dedup();
        detached += triangles_touched.len();
        for (t, k) in detach {
            let v = mesh.triangles[t][k];
            mesh.triangles[t][k] = mesh.duplicate_vertex(v);
        }
    }
    (edges_fixed, detached, None)
}

/// Splits every vertex whose corners form several fans: the fan of its
/// first corner keeps the vertex, every other fan gets a copy. Returns the
/// number of vertices split. `edges`: the mesh's, when known.
fn split_fans(mesh: &mut TriMesh, edges: Option<Edges>) -> usize {
    let edges = edges.unwrap_or_else(|| Edges::new(mesh));
    let (rep, fans) = corner_fans(mesh, &edges);
    let split = fans.iter().filter(|&&f| f > 1).count();
    if split == 0 {
        return 0;
    }
    // For each vertex, the fan representative that keeps the original index.
    let mut owner = vec![u32::MAX; mesh.vertex_count()];
    let mut copy_of_fan: HashMap<u32, u32> = HashMap::new();
    for t in 0..mesh.triangle_count() {
        for k in 0..3 {
            let v = mesh.triangles[t][k] as usize;
            if fans[v] <= 1 {
                continue;
            }
            let r = rep[3 * t + k];
            if owner[v] == u32::MAX {
                owner[v] = r;
            }
            if owner[v] != r {
                let copy = match copy_of_fan.get(&r) {
                    Some(&c) => c,
                    None => {
                        let c = mesh.duplicate_vertex(v as u32);
                        copy_of_fan.insert(r, c);
                        c
                    }
                };
                mesh.triangles[t][k] = copy;
            }
        }
    }
    split
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::grid;
    use crate::mesh::topology::non_manifold_vertices;
    use nalgebra::Point3;

    #[test]
    fn clean_mesh_is_untouched() {
        let mut m = grid(3, |x, y| x * y * 0.1);
        let before = m.clone();
        let r = repair(&mut m, &RepairOptions::default()).unwrap();
        assert!(r.is_clean(), "{r:?}");
        assert_eq!(m, before);
        assert_eq!(r.vertex_map, (0..16).collect::<Vec<u32>>());
    }

    #[test]
    fn every_problem_is_counted() {
        let mut m = grid(2, |_, _| 0.0);
        let n = m.vertex_count() as u32;
        m.positions.push(Point3::new(9.0, 9.0, 9.0)); // unreferenced
        m.triangles.push([0, 0, 1]); // repeated index
        m.positions.push(Point3::new(0.5, 0.0, 0.0)); // collinear with 0 and 1
        m.triangles.push([0, 1, n + 1]);
        let dup = m.triangles[0];
        m.triangles.push([dup[2], dup[1], dup[0]]);
        let mut r = repair(&mut m, &RepairOptions::default()).unwrap();
        assert_eq!(r.degenerate_triangles_removed, 2);
        assert_eq!(r.duplicate_triangles_removed, 1);
        assert_eq!(r.unreferenced_vertices_removed, 2);
        assert_eq!(r.vertex_map[n as usize], u32::MAX);
        assert!(non_manifold_vertices(&m).is_empty());
        // Repairing again changes nothing.
        r = repair(&mut m, &RepairOptions::default()).unwrap();
        assert!(r.is_clean(), "{r:?}");
    }

    #[test]
    fn fin_and_bow_tie_are_split() {
        let p = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.5, 1.0, 0.0),
            Point3::new(0.5, -1.0, 0.0),
            Point3::new(0.5, 0.0, 1.0),
            Point3::new(-1.0, 1.0, 0.0),
            Point3::new(-1.0, -1.0, 0.0),
        ];
        // Fin: three triangles on edge (0, 1); bow-tie at vertex 0 with (0, 5, 6).
        let mut m = TriMesh::new(p, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 5, 6]]);
        let r = repair(&mut m, &RepairOptions::default()).unwrap();
        assert_eq!(r.non_manifold_edges, 1);
        assert_eq!(r.triangles_detached, 1);
        assert_eq!(r.non_manifold_vertices_split, 1);
        assert_eq!(m.triangle_count(), 4);
        assert!(non_manifold_vertices(&m).is_empty());
        assert!(Edges::new(&m).non_manifold_edges().is_empty());
    }

    #[test]
    fn merging_welds_a_seam() {
        let mut m = grid(2, |_, _| 0.0);
        // Cut the grid along x = 1 by duplicating the middle column for the right half.
        let n = m.vertex_count() as u32;
        for j in 0..3u32 {
            let v = j * 3 + 1;
            let mut q = m.positions[v as usize];
            q.x += 1e-9;
            m.positions.push(q);
            for t in m.triangles.iter_mut() {
                let right = t.iter().any(|&i| i % 3 == 2);
                if right {
                    for i in t.iter_mut() {
                        if *i == v {
                            *i = n + j;
                        }
                    }
                }
            }
        }
        assert_eq!(crate::mesh::topology::boundary_loops(&m).len(), 2);
        let options = RepairOptions {
            merge_distance: Some(1e-6),
            ..Default::default()
        };
        let r = repair(&mut m, &options).unwrap();
        assert_eq!(r.merged_vertices, 3);
        assert_eq!(m.vertex_count(), 9);
        assert_eq!(crate::mesh::topology::boundary_loops(&m).len(), 1);
    }
}
