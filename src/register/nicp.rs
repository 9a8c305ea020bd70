//! Optimal-step non-rigid ICP (Amberg, Romdhani and Vetter 2007): every
//! template vertex `vᵢ` gets an affine map `Xᵢ` (4 × 3, acting on `[vᵢᵀ 1]`),
//! and one step minimises
//! `α ‖(M ⊗ G) X‖² + Σ wᵢ ‖[vᵢᵀ 1] Xᵢ − uᵢ‖² + ε ‖X − X_prev‖²`
//! with `M` the edge-vertex incidence matrix and `G = diag(1, 1, 1, γ)`.
//! `γ = 1 / ē` measures translations in template edges, so the stiffness
//! means the same in any unit. The system is the same for the three output
//! coordinates and keeps one sparsity pattern: one symbolic analysis.

use super::RegisterError;
use crate::linalg::SpdSolver;
use crate::mesh::TriMesh;
use crate::mesh::topology::Edges;
use nalgebra::{Point3, Vector3};
use sprs::{CsMat, TriMat};

pub struct Nicp {
    rest: Vec<Point3<f64>>,
    edges: Vec<[u32; 2]>,
    gamma: f64,
    solver: Option<SpdSolver>,
}

impl Nicp {
    /// The operator of `template` (its current positions are the rest shape).
    pub fn new(template: &TriMesh, mean_edge: f64) -> Nicp {
        let edges = Edges::new(template).edges;
        Nicp {
            rest: template.positions.clone(),
            edges,
            gamma: 1.0 / mean_edge.max(f64::MIN_POSITIVE),
            solver: None,
        }
    }

    /// Identity maps for `n` vertices, as 3 columns of length 4n.
    pub fn identity(n: usize) -> Vec<f64> {
        let mut x = vec![0.0; 12 * n];
        for i in 0..n {
            for c in 0..3 {
                x[c * 4 * n + 4 * i + c] = 1.0;
            }
        }
        x
    }

    /// One step with smoothness weight `alpha`, per-vertex weights `w` and
    /// weighted target sums `target` (`Σ weight · point`); updates `x` and
    /// returns the deformed vertices. With `refactorise` false, the factor of
    /// the previous step serves (the caller kept `alpha` and `w`).
    pub fn step(
        &mut self,
        alpha: f64,
        w: &[f64],
        target: &[Vector3<f64>],
        refactorise: bool,
        x: &mut Vec<f64>,
    ) -> Result<Vec<Point3<f64>>, RegisterError> {
        let n = self.rest.len();
        let dim = 4 * n;
        let eps = 1e-6 * alpha;
        if refactorise || self.solver.is_none() {
            self.factorise(alpha, w)?;
        }
        let mut rhs = vec![0.0; 3 * dim];
        for c in 0..3 {
            for i in 0..n {
                let h = [self.rest[i].x, self.rest[i].y, self.rest[i].z, 1.0];
                for r in 0..4 {
                    rhs[c * dim + 4 * i + r] = h[r] * target[i][c] + eps * x[c * dim + 4 * i + r];
                }
            }
        }
        self.solver.as_ref().expect("factorised").solve_in_place(&mut rhs, 3);
        *x = rhs;
        Ok((0..n)
            .map(|i| {
                let h = [self.rest[i].x, self.rest[i].y, self.rest[i].z, 1.0];
                let coord = |c: usize| (0..4).map(|r| h[r] * x[c * dim + 4 * i + r]).sum::<f64>();
                Point3::new(coord(0), coord(1), coord(2))
            })
            .collect())
    }

    fn factorise(&mut self, alpha: f64, w: &[f64]) -> Result<(), RegisterError> {
        let n = self.rest.len();
        let dim = 4 * n;
        let eps = 1e-6 * alpha;
        let g2 = [1.0, 1.0, 1.0, self.gamma * self.gamma];
        let mut a = TriMat::with_capacity((dim, dim), 16 * n + 8 * self.edges.len());
        // Smoothness: (M ⊗ G)ᵀ(M ⊗ G) = (MᵀM) ⊗ G².
        for &[p, q] in &self.edges {
            let (p, q) = (p as usize, q as usize);
            for r in 0..4 {
                let s = alpha * g2[r];
                a.add_triplet(4 * p + r, 4 * p + r, s);
                a.add_triplet(4 * q + r, 4 * q + r, s);
                a.add_triplet(4 * p + r, 4 * q + r, -s);
                a.add_triplet(4 * q + r, 4 * p + r, -s);
            }
        }
        // Data: wᵢ [vᵢ; 1][vᵢ; 1]ᵀ per vertex block, always present (ε keeps the pattern and definiteness).
        for i in 0..n {
            let h = [self.rest[i].x, self.rest[i].y, self.rest[i].z, 1.0];
            for r in 0..4 {
                for c in 0..4 {
                    a.add_triplet(
                        4 * i + r,
                        4 * i + c,
                        w[i] * h[r] * h[c] + if r == c { eps } else { 0.0 },
                    );
                }
            }
        }
        let a: CsMat<f64> = a.to_csr();
        match self.solver.as_mut() {
            None => self.solver = Some(SpdSolver::new(&a)?),
            Some(s) => s.refactorise(&a)?,
        }
        Ok(())
    }
}
