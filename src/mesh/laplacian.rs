//! Discrete Laplace operators as sparse matrices.
//!
//! Sign convention (as in libigl's `cotmatrix`): the off-diagonal entry of
//! row `i`, column `j` is the positive weight `w_ij` of edge `(i, j)` and the
//! diagonal is `-Σ_j w_ij`, so every row sums to zero and the matrix is
//! symmetric negative semi-definite. Applied to the vertex coordinates it
//! gives, per vertex, `Σ_j w_ij (x_j - x_i)`.
//!
//! Matrices are square, `n × n` for the mesh's `n` vertices (unreferenced
//! vertices get an empty row and column apart from a zero diagonal), in CSR
//! storage with sorted columns and an explicit diagonal entry in every row.

use super::geometry::{barycentric_areas, mixed_voronoi_areas, triangle_cross};
use super::{MeshError, TriMesh};
use sprs::CsMat;

/// Which Laplacian.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaplacianKind {
    /// Graph Laplacian: `w_ij = 1` for every edge.
    Uniform,
    /// Cotangent Laplacian: `w_ij = ½ (cot α_ij + cot β_ij)`, with α and β
    /// the angles opposite the edge in its two triangles; a boundary edge has
    /// one triangle and so one term, a non-manifold edge one term per triangle.
    Cotangent,
}

/// Which lumped (diagonal) mass matrix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MassKind {
    /// Mixed Voronoi areas (Meyer et al. 2003), the usual partner of the
    /// cotangent Laplacian.
    Voronoi,
    /// A third of the area of the incident triangles.
    Barycentric,
}

/// The sparsity pattern shared by all vertex Laplacians: row `i` holds `i`
/// and its edge neighbours, sorted.
fn vertex_pattern(mesh: &TriMesh) -> (Vec<usize>, Vec<usize>) {
    let neighbors = super::topology::vertex_neighbors(mesh);
    let n = mesh.vertex_count();
    let mut indptr = Vec::with_capacity(n + 1);
    let mut indices = Vec::with_capacity(neighbors.items.len() + n);
    indptr.push(0);
    for i in 0..n {
        let row = neighbors.row(i);
        let split = row.partition_point(|&j| (j as usize) < i);
        indices.extend(row[..split].iter().map(|&j| j as usize));
        indices.push(i);
        indices.extend(row[split..].iter().map(|&j| j as usize));
        indptr.push(indices.len());
    }
    (indptr, indices)
}

/// Adds `w` to the edge `(i, j)` entries and `-w` to both diagonals.
#[inline]
fn add_edge_weight(indptr: &[usize], indices: &[usize], data: &mut [f64], i: usize, j: usize, w: f64) {
    let slot = |r: usize, c: usize| {
        let row = &indices[indptr[r]..indptr[r + 1]];
        indptr[r] + row.binary_search(&c).expect("pattern holds every edge")
    };
    data[slot(i, j)] += w;
    data[slot(j, i)] += w;
    data[slot(i, i)] -= w;
    data[slot(j, j)] -= w;
}

/// The Laplacian of the mesh as it is (no repair). The mesh must have valid
/// indices; the cotangent Laplacian also rejects degenerate (zero-area)
/// triangles, whose cotangents are undefined.
pub fn laplacian(mesh: &TriMesh, kind: LaplacianKind) -> Result<CsMat<f64>, MeshError> {
    mesh.validate_allow_empty()?;
    let (indptr, indices) = vertex_pattern(mesh);
    let mut data = vec![0.0; indices.len()];
    match kind {
        LaplacianKind::Uniform => {
            // An edge gets weight 1 however many triangles use it.
            for i in 0..mesh.vertex_count() {
                for p in indptr[i]..indptr[i + 1] {
                    if indices[p] != i {
                        data[p] = 1.0;
                    }
                }
                let degree = (indptr[i + 1] - indptr[i] - 1) as f64;
                let diag = indptr[i] + indices[indptr[i]..indptr[i + 1]].binary_search(&i).unwrap();
                data[diag] = -degree;
            }
        }
        LaplacianKind::Cotangent => {
            for (t, tri) in mesh.triangles.iter().enumerate() {
                let p = mesh.triangle_points(t);
                let double_area = triangle_cross(&p).norm();
                if double_area == 0.0 || !double_area.is_finite() {
                    return Err(MeshError::DegenerateTriangle { triangle: t });
                }
                for k in 0..3 {
                    // The angle at corner k is opposite the edge (k+1, k+2).
                    let u = p[(k + 1) % 3] - p[k];
                    let v = p[(k + 2) % 3] - p[k];
                    let half_cot = 0.5 * u.dot(&v) / double_area;
                    let (i, j) = (tri[(k + 1) % 3] as usize, tri[(k + 2) % 3] as usize);
                    add_edge_weight(&indptr, &indices, &mut data, i, j, half_cot);
                }
            }
        }
    }
    let n = mesh.vertex_count();
    Ok(CsMat::new((n, n), indptr, indices, data))
}

/// The lumped mass matrix as its diagonal: one area per vertex, in squared
/// mesh units.
pub fn mass_diagonal(mesh: &TriMesh, kind: MassKind) -> Result<Vec<f64>, MeshError> {
    mesh.validate_allow_empty()?;
    Ok(match kind {
        MassKind::Voronoi => mixed_voronoi_areas(mesh),
        MassKind::Barycentric => barycentric_areas(mesh),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::{grid, octahedron};

    fn row_sums(l: &CsMat<f64>) -> Vec<f64> {
        l.outer_iterator().map(|row| row.data().iter().sum()).collect()
    }

    #[test]
    fn rows_sum_to_zero_and_matrix_is_symmetric() {
        let m = grid(5, |x, y| 0.2 * (x * y).sin());
        for kind in [LaplacianKind::Uniform, LaplacianKind::Cotangent] {
            let l = laplacian(&m, kind).unwrap();
            assert!(row_sums(&l).iter().all(|s| s.abs() < 1e-12));
            let lt = l.transpose_view().to_csr();
            for (v, (i, j)) in l.iter() {
                assert!((v - lt.get(i, j).copied().unwrap_or(0.0)).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn flat_grid_cotangent_weights() {
        // On a right-isosceles grid the diagonal edges have weight 0 (two
        // right angles opposite), axis edges 1 inside and ½ on the boundary.
        let m = grid(3, |_, _| 0.0);
        let l = laplacian(&m, LaplacianKind::Cotangent).unwrap();
        let id = |i: usize, j: usize| j * 4 + i;
        assert!((l.get(id(1, 1), id(2, 1)).unwrap() - 1.0).abs() < 1e-14);
        assert!((l.get(id(0, 0), id(1, 0)).unwrap() - 0.5).abs() < 1e-14);
        assert!(l.get(id(0, 0), id(1, 1)).unwrap().abs() < 1e-14);
        // Linear functions are harmonic inside a flat mesh.
        let x: Vec<f64> = m.positions.iter().map(|p| 2.0 * p.x - 3.0 * p.y).collect();
        let lx = &l * &sprs::CsVec::new(x.len(), (0..x.len()).collect(), x.clone());
        for i in 1..3 {
            for j in 1..3 {
                assert!(lx.get(id(i, j)).copied().unwrap_or(0.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn octahedron_mean_curvature() {
        // Δx = -2 H n A: with the mixed area, |L x| / A = 2 H ≈ 2/r on a sphere-like shape.
        let m = octahedron();
        let l = laplacian(&m, LaplacianKind::Cotangent).unwrap();
        // Each octahedron edge has two 60° opposite angles: w = cot 60° = 1/√3.
        assert!((l.get(0, 2).unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-14);
        assert!((l.get(0, 0).unwrap() + 4.0 / 3f64.sqrt()).abs() < 1e-14);
        assert!(l.get(0, 1).is_none());
    }

    #[test]
    fn degenerate_triangle_is_an_error() {
        let mut m = grid(1, |_, _| 0.0);
        m.positions[2] = m.positions[0];
        let err = laplacian(&m, LaplacianKind::Cotangent).unwrap_err();
        assert!(matches!(err, MeshError::DegenerateTriangle { .. }), "{err}");
        assert!(laplacian(&m, LaplacianKind::Uniform).is_ok());
    }
}
