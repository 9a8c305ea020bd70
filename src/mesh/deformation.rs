//! Per-triangle deformation gradients (Sumner and Popović 2004) and their
//! differences across edges: the linear operators of the registration's
//! smoothness energy (Chu et al., eq. 5 and 8; Amberg 2011).
//!
//! For a template triangle with corners `v0, v1, v2` let
//! `V = [v1 - v0, v2 - v0, s n]`, where `n` is its unit normal and `s` a
//! length scale (see [`NormalColumn`]). For a deformed triangle
//! `ṽ0, ṽ1, ṽ2` with an auxiliary third column `n̄` the deformation gradient
//! is the 3 × 3 matrix `T = [ṽ1 - ṽ0, ṽ2 - ṽ0, n̄] V⁻¹`, linear in the
//! unknowns. Row `c` of `T` depends only on coordinate `c` of the unknowns,
//! so one operator `G` serves x, y and z: with the unknown vector
//! `u_c = [x_c of the n vertices; n̄_c of the f triangles]` (length `n + f`),
//! `G u_c` stacks row `c` of every `T_f` (length `3 f`, entry `3 f + m` is
//! `T_f[c, m]`).

use super::geometry::triangle_cross;
use super::topology::{Edges, triangle_neighbors};
use super::{MeshError, TriMesh};
use nalgebra::{Matrix3, Vector3};
use sprs::{CsMat, TriMat};

/// Length of the template's third column `s n`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NormalColumn {
    /// `s = sqrt(|(v1 - v0) × (v2 - v0)|)`: a length comparable to the edges,
    /// as in Sumner and Popović's fourth vertex, so the operator is invariant
    /// to the unit of the mesh. The default.
    #[default]
    SqrtDoubleArea,
    /// `s = 1`: the unit normal, as in Chu et al.'s `n(v)`.
    Unit,
}

/// The third column `s n` of `V` for one triangle.
pub fn normal_column(p: &[nalgebra::Point3<f64>; 3], column: NormalColumn) -> Vector3<f64> {
    let cross = triangle_cross(p);
    let len = cross.norm();
    match column {
        NormalColumn::SqrtDoubleArea => cross / len.sqrt(),
        NormalColumn::Unit => cross / len,
    }
}

/// The deformation-gradient operator of a template.
#[derive(Clone, Debug)]
pub struct DeformationGradient {
    /// `3 f × (n + f)`, see the module documentation.
    pub operator: CsMat<f64>,
    /// The template's third column `s n` of every triangle: the value of the
    /// auxiliary unknowns `n̄` for which the template maps to itself.
    pub template_columns: Vec<Vector3<f64>>,
    pub column: NormalColumn,
}

impl DeformationGradient {
    /// Builds `G` for `template`. Fails on invalid indices or a degenerate triangle.
    pub fn new(template: &TriMesh, column: NormalColumn) -> Result<Self, MeshError> {
        template.validate_allow_empty()?;
        let (n, f) = (template.vertex_count(), template.triangle_count());
        let mut trip = TriMat::with_capacity((3 * f, n + f), 12 * f);
        let mut template_columns = Vec::with_capacity(f);
        for (t, tri) in template.triangles.iter().enumerate() {
            let (rows, col) = triangle_gradient(template, t, column)?;
            for (m, row) in rows.iter().enumerate() {
                let r = 3 * t + m;
                for (k, &u) in tri.iter().enumerate() {
                    trip.add_triplet(r, u as usize, row[k]);
                }
                trip.add_triplet(r, n + t, row[3]);
            }
            template_columns.push(col);
        }
        Ok(DeformationGradient {
            operator: trip.to_csr(),
            template_columns,
            column,
        })
    }
}

/// Row `m` of triangle `t`'s gradient `T = [ṽ1 - ṽ0, ṽ2 - ṽ0, n̄] V⁻¹` as
/// coefficients of `[ṽ0, ṽ1, ṽ2, n̄]` (`W = V⁻¹`: `-(W0m + W1m), W0m, W1m,
/// W2m`), one row per `m`, with the template column `s n`.
fn triangle_gradient(
    mesh: &TriMesh,
    t: usize,
    column: NormalColumn,
) -> Result<([[f64; 4]; 3], Vector3<f64>), MeshError> {
    let p = mesh.triangle_points(t);
    let col = normal_column(&p, column);
    let v = Matrix3::from_columns(&[p[1] - p[0], p[2] - p[0], col]);
    let w = v.try_inverse().filter(|w| w.iter().all(|x| x.is_finite()));
    let Some(w) = w else {
        return Err(MeshError::DegenerateTriangle { triangle: t });
    };
    let rows = [0, 1, 2].map(|m| [-(w[(0, m)] + w[(1, m)]), w[(0, m)], w[(1, m)], w[(2, m)]]);
    Ok((rows, col))
}

/// The pairs of triangles sharing a manifold edge, the smaller index first,
/// in triangle order: the rows of `D`, three per pair.
fn manifold_pairs(mesh: &TriMesh) -> Vec<[u32; 2]> {
    let neighbors = triangle_neighbors(mesh, &Edges::new(mesh));
    let mut pairs = Vec::new();
    for (t, nb) in neighbors.iter().enumerate() {
        for &g in nb {
            if g != u32::MAX && (g as usize) > t {
                pairs.push([t as u32, g]);
            }
        }
    }
    pairs
}

/// The smoothness operator `D = E G` of Chu et al. (eq. 5): for every pair of
/// triangles sharing a manifold edge, the difference of their deformation
/// gradients, three rows per pair (one per column of `T`). `‖D u_c‖²` summed
/// over c = x, y, z is zero exactly for deformations that are one affine map
/// over each connected component. Shape `3 p × (n + f)` for `p` pairs.
pub fn deformation_smoothness(template: &TriMesh, gradient: &DeformationGradient) -> CsMat<f64> {
    let f = template.triangle_count();
    let pairs = manifold_pairs(template);
    let mut e = TriMat::with_capacity((3 * pairs.len(), 3 * f), 6 * pairs.len());
    for (p, &[a, b]) in pairs.iter().enumerate() {
        let (a, b) = (a as usize, b as usize);
        for m in 0..3 {
            e.add_triplet(3 * p + m, 3 * a + m, 1.0);
            e.add_triplet(3 * p + m, 3 * b + m, -1.0);
        }
    }
    let e: CsMat<f64> = e.to_csr();
    &e * &gradient.operator
}

/// `DᵀD` of [`deformation_smoothness`]'s `D` for [`NormalColumn::SqrtDoubleArea`],
/// assembled pair by pair. Through sparse products (`E G`, then `DᵀD`) it took
/// 0.075 s of every registration on the 9,409-vertex ICT template; summing
/// each pair's 6 × 6 block into a pattern built beforehand takes about
/// 0.01 s. The pattern depends on the topology alone: build it once
/// ([`SmoothnessGram::new`], which can run while a scan is being prepared),
/// then fill it for any shape of that topology ([`SmoothnessGram::values`]).
///
/// The pattern holds every diagonal entry (explicit zeros where no pair
/// reaches an unknown), so adding a diagonal keeps it.
pub struct SmoothnessGram {
    vertices: usize,
    triangles: Vec<[u32; 3]>,
    /// Triangles sharing a manifold edge, the smaller index first.
    pairs: Vec<[u32; 2]>,
    /// Per pair, the local unknown each of its eight coefficients
    /// `[a0, a1, a2, n̄a, b0, b1, b2, n̄b]` adds to (shared corners merge).
    local: Vec<[u8; 8]>,
    /// Per pair, its count of distinct unknowns `k` and where its `k × k`
    /// block starts in `slots`.
    block: Vec<(u8, u32)>,
    /// Positions in the CSR value array of every pair's block, row-major.
    slots: Vec<u32>,
    indptr: Vec<usize>,
    indices: Vec<usize>,
    /// Position of each diagonal entry in the value array.
    diagonal: Vec<usize>,
}

impl SmoothnessGram {
    /// The pattern for `mesh`'s topology (positions unused but for their count).
    pub fn new(mesh: &TriMesh) -> Result<SmoothnessGram, MeshError> {
        mesh.validate_allow_empty()?;
        let (n, f) = (mesh.vertex_count(), mesh.triangle_count());
        let dim = n + f;
        let pairs = manifold_pairs(mesh);
        // Each pair's distinct unknowns (shared corners merge), and which
        // of them each of its eight coefficients is.
        let mut local = Vec::with_capacity(pairs.len());
        let mut distinct: Vec<([u32; 8], u8)> = Vec::with_capacity(pairs.len());
        for &[a, b] in &pairs {
            let (ta, tb) = (mesh.triangles[a as usize], mesh.triangles[b as usize]);
            let raw = [ta[0], ta[1], ta[2], n as u32 + a, tb[0], tb[1], tb[2], n as u32 + b];
            let (mut set, mut k, mut map) = ([0u32; 8], 0usize, [0u8; 8]);
            for (c, &u) in raw.iter().enumerate() {
                let at = set[..k].iter().position(|&x| x == u).unwrap_or_else(|| {
                    set[k] = u;
                    k += 1;
                    k - 1
                });
                map[c] = at as u8;
            }
            local.push(map);
            distinct.push((set, k as u8));
        }
        // The pairs each unknown belongs to (CSR by counting), with its
        // place among the pair's unknowns.
        let mut start = vec![0usize; dim + 1];
        for (set, k) in &distinct {
            for &u in &set[..*k as usize] {
                start[u as usize + 1] += 1;
            }
        }
        for i in 0..dim {
            start[i + 1] += start[i];
        }
        let mut member = vec![(0u32, 0u8); start[dim]];
        let mut fill = start.clone();
        for (p, (set, k)) in distinct.iter().enumerate() {
            for (at, &u) in set[..*k as usize].iter().enumerate() {
                member[fill[u as usize]] = (p as u32, at as u8);
                fill[u as usize] += 1;
            }
        }
        let mut block = Vec::with_capacity(pairs.len());
        let mut offset = 0u32;
        for (_, k) in &distinct {
            block.push((*k, offset));
            offset += u32::from(*k) * u32::from(*k);
        }
        // Row by row: the unknowns its pairs couple it with and the diagonal,
        // sorted; then every pair's row of that unknown points into it.
        let mut indptr = Vec::with_capacity(dim + 1);
        let mut indices = Vec::new();
        let mut diagonal = Vec::with_capacity(dim);
        let mut slots = vec![0u32; offset as usize];
        let mut seen = vec![usize::MAX; dim];
        let mut position = vec![0usize; dim];
        let mut row = Vec::new();
        indptr.push(0);
        for i in 0..dim {
            row.clear();
            row.push(i);
            seen[i] = i;
            for &(p, _) in &member[start[i]..start[i + 1]] {
                let (set, k) = &distinct[p as usize];
                for &j in &set[..*k as usize] {
                    if seen[j as usize] != i {
                        seen[j as usize] = i;
                        row.push(j as usize);
                    }
                }
            }
            row.sort_unstable();
            let base = indices.len();
            for (at, &j) in row.iter().enumerate() {
                position[j] = base + at;
            }
            indices.extend_from_slice(&row);
            indptr.push(indices.len());
            diagonal.push(position[i]);
            for &(p, at) in &member[start[i]..start[i + 1]] {
                let (set, k) = &distinct[p as usize];
                let (k, at) = (*k as usize, at as usize);
                let first = block[p as usize].1 as usize + at * k;
                for (slot, &j) in slots[first..first + k].iter_mut().zip(&set[..k]) {
                    *slot = position[j as usize] as u32;
                }
            }
        }
        Ok(SmoothnessGram {
            vertices: n,
            triangles: mesh.triangles.clone(),
            pairs,
            local,
            block,
            slots,
            indptr,
            indices,
            diagonal,
        })
    }

    /// `DᵀD` at `shape`, which must have the topology the pattern was built
    /// for. Fails on a degenerate triangle, as [`DeformationGradient::new`].
    pub fn values(&self, shape: &TriMesh) -> Result<CsMat<f64>, MeshError> {
        if shape.vertex_count() != self.vertices || shape.triangles != self.triangles {
            return Err(MeshError::Invalid(
                "the shape's topology is not the one the smoothness pattern was built for".into(),
            ));
        }
        let rows = (0..self.triangles.len())
            .map(|t| triangle_gradient(shape, t, NormalColumn::SqrtDoubleArea).map(|(r, _)| r))
            .collect::<Result<Vec<_>, _>>()?;
        let mut values = vec![0.0; self.indices.len()];
        for (p, &[a, b]) in self.pairs.iter().enumerate() {
            let (k, start) = self.block[p];
            let k = k as usize;
            let map = &self.local[p];
            // The pair's three rows of D, merged onto its distinct unknowns;
            // their outer products summed into the k × k block.
            let mut block = [[0.0; 8]; 8];
            for m in 0..3 {
                let mut r = [0.0; 8];
                for c in 0..4 {
                    r[map[c] as usize] += rows[a as usize][m][c];
                    r[map[4 + c] as usize] -= rows[b as usize][m][c];
                }
                for i in 0..k {
                    for j in 0..k {
                        block[i][j] += r[i] * r[j];
                    }
                }
            }
            let slots = &self.slots[start as usize..start as usize + k * k];
            for i in 0..k {
                for j in 0..k {
                    values[slots[i * k + j] as usize] += block[i][j];
                }
            }
        }
        let dim = self.indptr.len() - 1;
        Ok(CsMat::new(
            (dim, dim),
            self.indptr.clone(),
            self.indices.clone(),
            values,
        ))
    }

    /// The pattern alone, every entry 1 (for a symbolic analysis).
    pub fn pattern(&self) -> CsMat<f64> {
        let dim = self.indptr.len() - 1;
        CsMat::new(
            (dim, dim),
            self.indptr.clone(),
            self.indices.clone(),
            vec![1.0; self.indices.len()],
        )
    }

    /// Position of each diagonal entry in the value array of [`values`](Self::values).
    pub fn diagonal(&self) -> &[usize] {
        &self.diagonal
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::grid;
    use nalgebra::Point3;

    /// The unknown vector for coordinate `c` of deformed positions and columns.
    fn unknowns(points: &[Point3<f64>], columns: &[Vector3<f64>], c: usize) -> Vec<f64> {
        points
            .iter()
            .map(|p| p[c])
            .chain(columns.iter().map(|n| n[c]))
            .collect()
    }

    fn apply(op: &CsMat<f64>, x: &[f64]) -> Vec<f64> {
        op.outer_iterator()
            .map(|row| row.iter().map(|(j, v)| v * x[j]).sum())
            .collect()
    }

    #[test]
    fn affine_maps_are_recovered_exactly() {
        let m = grid(4, |x, y| 0.3 * (x + 0.5 * y).sin());
        for column in [NormalColumn::SqrtDoubleArea, NormalColumn::Unit] {
            let g = DeformationGradient::new(&m, column).unwrap();
            let a = Matrix3::new(1.2, 0.1, -0.3, 0.05, 0.9, 0.2, 0.4, -0.1, 1.1);
            let t = Vector3::new(3.0, -2.0, 0.5);
            let moved: Vec<_> = m.positions.iter().map(|p| Point3::from(a * p.coords + t)).collect();
            let cols: Vec<_> = g.template_columns.iter().map(|n| a * n).collect();
            for c in 0..3 {
                let rows = apply(&g.operator, &unknowns(&moved, &cols, c));
                for f in 0..m.triangle_count() {
                    for k in 0..3 {
                        assert!((rows[3 * f + k] - a[(c, k)]).abs() < 1e-12);
                    }
                }
            }
            let d = deformation_smoothness(&m, &g);
            for c in 0..3 {
                assert!(apply(&d, &unknowns(&moved, &cols, c)).iter().all(|r| r.abs() < 1e-12));
            }
        }
    }

    #[test]
    fn local_bump_is_not_smooth() {
        let m = grid(4, |_, _| 0.0);
        let g = DeformationGradient::new(&m, NormalColumn::default()).unwrap();
        let d = deformation_smoothness(&m, &g);
        // 16 squares, 32 triangles; interior edges: 56 - 16 boundary = 40 pairs.
        assert_eq!(d.rows(), 3 * 40);
        let mut moved = m.positions.clone();
        moved[12].z += 0.5;
        let z = unknowns(&moved, &g.template_columns, 2);
        let energy: f64 = apply(&d, &z).iter().map(|r| r * r).sum();
        assert!(energy > 0.1);
    }

    /// Checks the pair-by-pair Gram matrix of `mesh` against the sparse
    /// products `(E G)ᵀ (E G)`, entry by entry over both patterns.
    fn assert_gram_matches(gram: &SmoothnessGram, mesh: &TriMesh) {
        let g = DeformationGradient::new(mesh, NormalColumn::SqrtDoubleArea).unwrap();
        let d = deformation_smoothness(mesh, &g);
        let expected: CsMat<f64> = &d.transpose_view().to_csr() * &d;
        let got = gram.values(mesh).unwrap();
        let scale = expected.data().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (&e, (i, j)) in expected.iter() {
            let g = got.get(i, j).expect("every entry of the product is in the pattern");
            assert!((e - g).abs() <= 1e-12 * scale, "({i}, {j}): {e} against {g}");
        }
        for (&g, (i, j)) in got.iter() {
            assert!(
                expected.get(i, j).is_some() || g.abs() <= 1e-12 * scale,
                "({i}, {j}): {g}"
            );
        }
        for (i, &at) in gram.diagonal().iter().enumerate() {
            let row = got.indptr().outer_inds_sz(i);
            assert!(row.contains(&at) && got.indices()[at] == i);
        }
    }

    #[test]
    fn gram_matches_the_sparse_product() {
        // A curved grid with a hole's worth of boundary, and a shape of it.
        let mut m = grid(6, |x, y| 0.4 * (1.3 * x).sin() * (0.7 * y).cos());
        m.triangles.remove(17);
        let gram = SmoothnessGram::new(&m).unwrap();
        let mut shape = m.clone();
        for (i, p) in shape.positions.iter_mut().enumerate() {
            p.z += 0.05 * (i as f64).sin();
        }
        assert_gram_matches(&gram, &m);
        assert_gram_matches(&gram, &shape);
        let other = grid(5, |_, _| 0.0);
        assert!(matches!(gram.values(&other), Err(MeshError::Invalid(_))));
        // The bundled ICT template: 9,409 vertices, ears, eye and mouth holes.
        let ict = crate::io::read_mesh(concat!(env!("CARGO_MANIFEST_DIR"), "/data/template/ict_neutral.ply")).unwrap();
        assert_gram_matches(&SmoothnessGram::new(&ict).unwrap(), &ict);
    }

    #[test]
    fn degenerate_template_triangle_is_reported() {
        let mut m = grid(1, |_, _| 0.0);
        m.positions[3] = m.positions[0];
        let err = DeformationGradient::new(&m, NormalColumn::Unit).unwrap_err();
        assert!(matches!(err, MeshError::DegenerateTriangle { .. }));
    }
}
