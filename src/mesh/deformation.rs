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
            let p = template.triangle_points(t);
            let col = normal_column(&p, column);
            let v = Matrix3::from_columns(&[p[1] - p[0], p[2] - p[0], col]);
            let w = v.try_inverse().filter(|w| w.iter().all(|x| x.is_finite()));
            let Some(w) = w else {
                return Err(MeshError::DegenerateTriangle { triangle: t });
            };
            for m in 0..3 {
                let row = 3 * t + m;
                trip.add_triplet(row, tri[0] as usize, -(w[(0, m)] + w[(1, m)]));
                trip.add_triplet(row, tri[1] as usize, w[(0, m)]);
                trip.add_triplet(row, tri[2] as usize, w[(1, m)]);
                trip.add_triplet(row, n + t, w[(2, m)]);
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

/// The smoothness operator `D = E G` of Chu et al. (eq. 5): for every pair of
/// triangles sharing a manifold edge, the difference of their deformation
/// gradients, three rows per pair (one per column of `T`). `‖D u_c‖²` summed
/// over c = x, y, z is zero exactly for deformations that are one affine map
/// over each connected component. Shape `3 p × (n + f)` for `p` pairs.
pub fn deformation_smoothness(template: &TriMesh, gradient: &DeformationGradient) -> CsMat<f64> {
    let edges = Edges::new(template);
    let neighbors = triangle_neighbors(template, &edges);
    let f = template.triangle_count();
    let mut pairs = Vec::new();
    for (t, nb) in neighbors.iter().enumerate() {
        for &g in nb {
            if g != u32::MAX && (g as usize) > t {
                pairs.push((t, g as usize));
            }
        }
    }
    let mut e = TriMat::with_capacity((3 * pairs.len(), 3 * f), 6 * pairs.len());
    for (p, &(a, b)) in pairs.iter().enumerate() {
        for m in 0..3 {
            e.add_triplet(3 * p + m, 3 * a + m, 1.0);
            e.add_triplet(3 * p + m, 3 * b + m, -1.0);
        }
    }
    let e: CsMat<f64> = e.to_csr();
    &e * &gradient.operator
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

    #[test]
    fn degenerate_template_triangle_is_reported() {
        let mut m = grid(1, |_, _| 0.0);
        m.positions[3] = m.positions[0];
        let err = DeformationGradient::new(&m, NormalColumn::Unit).unwrap_err();
        assert!(matches!(err, MeshError::DegenerateTriangle { .. }));
    }
}
