//! A linear shape prior for registration: a mean face plus identity modes
//! (coefficients ~ N(0, 1)) and expression blendshapes (weights in [0, 1]),
//! on the template's topology, and its fit to a raw scan by model-space ICP
//! (closest points on the scan alternated with a regularised linear solve
//! and a similarity update). Registration starts from the fitted instance,
//! so the non-rigid stage only has to recover what the prior cannot.
//!
//! The default prior, compiled into the library, is the ICT model truncated
//! to its first 30 identity modes with all 53 expressions, stored as 16-bit
//! integers per mode (`data/template/ict_prior.npz`, 2.8 MB; quantisation
//! error below 6e-5 of each mode's largest offset).

use super::ict::IctModel;
use crate::io::IoError;
use crate::io::npz::{NpyData, read_array_from, write_npz};
use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::rigid::{Similarity, umeyama};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, CorrespondenceRules, DistanceLimit, Status, Target};
use nalgebra::{DMatrix, DVector, Point3};
use std::path::Path;

/// Mean shape and modes; every mode has one offset per vertex coordinate.
#[derive(Clone, Debug)]
pub struct ShapePrior {
    pub mean: Vec<Point3<f64>>,
    pub identity: Vec<Vec<f32>>,
    pub expressions: Vec<Vec<f32>>,
}

fn quantise(modes: &[Vec<f32>]) -> (Vec<i16>, Vec<f32>) {
    let mut data = Vec::new();
    let mut scales = Vec::new();
    for m in modes {
        let scale = m.iter().fold(0.0f32, |a, x| a.max(x.abs())) / 32767.0;
        let s = if scale > 0.0 { scale } else { 1.0 };
        data.extend(m.iter().map(|x| (x / s).round() as i16));
        scales.push(s);
    }
    (data, scales)
}

impl ShapePrior {
    /// The ICT model's neutral face, its first `identity_modes` identity
    /// modes and all its expression shapes.
    pub fn from_ict(model: &IctModel, identity_modes: usize) -> ShapePrior {
        ShapePrior {
            mean: model.neutral.positions.clone(),
            identity: model.identity.iter().take(identity_modes).cloned().collect(),
            expressions: model.expressions.clone(),
        }
    }

    /// The prior compiled into the library (see the module documentation).
    pub fn default_ict() -> Result<ShapePrior, IoError> {
        const DATA: &[u8] = include_bytes!("../../data/template/ict_prior.npz");
        Self::read(|name| read_array_from(std::io::Cursor::new(DATA), name))
    }

    pub fn load(path: impl AsRef<Path>) -> Result<ShapePrior, IoError> {
        let path = path.as_ref();
        Self::read(|name| crate::io::npz::read_array(path, name))
    }

    fn read(get: impl Fn(&str) -> Result<crate::io::npz::Array, IoError>) -> Result<ShapePrior, IoError> {
        let mean = get("mean")?;
        let n3 = mean.data.len();
        if n3 == 0 || n3 % 3 != 0 {
            return Err(IoError::malformed("NPZ", "mean", "expected a (vertices, 3) array"));
        }
        let modes = |name: &str| -> Result<Vec<Vec<f32>>, IoError> {
            let q = get(name)?;
            let s = get(&format!("{name}_scale"))?;
            if q.data.len() != s.data.len() * n3 {
                return Err(IoError::malformed(
                    "NPZ",
                    name.to_string(),
                    "mode count and scales disagree",
                ));
            }
            Ok(q.data
                .chunks_exact(n3)
                .zip(&s.data)
                .map(|(m, &sc)| m.iter().map(|&x| (x * sc) as f32).collect())
                .collect())
        };
        Ok(ShapePrior {
            mean: mean
                .data
                .chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2]))
                .collect(),
            identity: modes("identity")?,
            expressions: modes("expression")?,
        })
    }

    /// Writes the prior as `.npz` (mean as f32, modes as i16 with per-mode scales).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), IoError> {
        let n = self.mean.len() as u64;
        let mean: Vec<f32> = self
            .mean
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect();
        let (id, id_s) = quantise(&self.identity);
        let (ex, ex_s) = quantise(&self.expressions);
        write_npz(
            path.as_ref(),
            &[
                ("mean", vec![n, 3], NpyData::F32(&mean)),
                ("identity", vec![self.identity.len() as u64, n, 3], NpyData::I16(&id)),
                ("identity_scale", vec![id_s.len() as u64], NpyData::F32(&id_s)),
                (
                    "expression",
                    vec![self.expressions.len() as u64, n, 3],
                    NpyData::I16(&ex),
                ),
                ("expression_scale", vec![ex_s.len() as u64], NpyData::F32(&ex_s)),
            ],
        )
    }

    /// `mean + Σ identity_k a_k + Σ expression_j b_j`.
    pub fn instance(&self, identity: &[f64], expression: &[f64]) -> Vec<Point3<f64>> {
        let mut p: Vec<f64> = self.mean.iter().flat_map(|q| [q.x, q.y, q.z]).collect();
        for (mode, &a) in self
            .identity
            .iter()
            .zip(identity)
            .chain(self.expressions.iter().zip(expression))
        {
            if a != 0.0 {
                p.iter_mut().zip(mode).for_each(|(x, &m)| *x += a * m as f64);
            }
        }
        p.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect()
    }
}

/// Settings of [`fit_prior`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PriorFitOptions {
    pub iterations: usize,
    /// Use every `stride`-th vertex (plus the landmark vertices) in the solve.
    pub stride: usize,
    /// Expected residual per coordinate, as a fraction of the template's IOD:
    /// the balance between data and prior (0.05, about 3 mm: 0.1 and 0.03
    /// both fitted the simulated suite worse).
    pub noise_iod: f64,
    /// Prior standard deviation of the expression weights.
    pub expression_sigma: f64,
    /// A landmark counts as this many vertices at the first iteration and
    /// `landmark_weight[1]` at the last: landmarks carry annotation noise of
    /// millimetres, so the surface takes over once it is close.
    pub landmark_weight: [f64; 2],
    /// Distance limit, in mean template edges, at the first and the last iteration.
    pub distance_limit: [f64; 2],
    /// Scale of the Geman-McClure weights of the closest points, in mean template edges.
    pub robust_scale: f64,
    /// Prior standard deviation of the relative size change δ (0: the
    /// landmark similarity's scale stays).
    pub size_sigma: f64,
    /// The first this many iterations use every third sampled vertex only
    /// (far from the answer, a sparser sample moves the fit just as well).
    pub coarse_iterations: usize,
}

impl Default for PriorFitOptions {
    fn default() -> Self {
        PriorFitOptions {
            iterations: 30,
            stride: 4,
            noise_iod: 0.05,
            expression_sigma: 0.5,
            landmark_weight: [10.0, 1.0],
            distance_limit: [10.0, 3.0],
            robust_scale: 1.0,
            size_sigma: 0.05,
            coarse_iterations: 10,
        }
    }
}

/// A fitted prior instance.
#[derive(Clone, Debug)]
pub struct PriorFit {
    pub identity: Vec<f64>,
    pub expression: Vec<f64>,
    /// Relative size change δ of the mean about its centroid (the instance
    /// is `mean + δ (mean − centroid) + modes`).
    pub size_change: f64,
    /// Takes the prior's frame to the scan's.
    pub similarity: Similarity,
    /// The instance in the scan's frame and units.
    pub positions: Vec<Point3<f64>>,
}

/// What the prior is fitted to.
pub struct FitTarget<'a> {
    pub scan: &'a SurfaceIndex,
    /// Scan position of each landmark, in the template's landmark order (NaN: missing).
    pub landmarks: &'a [Point3<f64>],
    /// Mean template edge length in scan units (scales the distance limits).
    pub edge: f64,
}

/// Fits `prior` to a scan (model-space ICP). `triangles` are the prior's
/// (the template's) triangles, `landmarks[l]` the template vertex of
/// landmark `l`; `initial` takes the prior's frame onto the scan (from the
/// landmarks).
pub fn fit_prior(
    prior: &ShapePrior,
    triangles: &[[u32; 3]],
    landmarks: &[u32],
    target: &FitTarget,
    initial: &Similarity,
    options: &PriorFitOptions,
) -> PriorFit {
    let (scan, scan_landmarks, edge) = (target.scan, target.landmarks, target.edge);
    let n = prior.mean.len();
    let (kid, kex) = (prior.identity.len(), prior.expressions.len());
    // One more unknown after the modes: a relative size change δ of the mean
    // about its centroid. The landmark similarity's scale carries the
    // annotation noise and the identity's own size; as a linear mode, fitted
    // with the others, δ takes what the size modes cannot (a scale update by
    // Umeyama on closest points would be biased by their sliding).
    let with_size = options.size_sigma > 0.0;
    let k = kid + kex + usize::from(with_size);
    let centroid = Point3::from(prior.mean.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / n.max(1) as f64);
    let lm_pairs: Vec<(usize, Point3<f64>)> = landmarks
        .iter()
        .zip(scan_landmarks)
        .filter(|(v, q)| **v != u32::MAX && q.iter().all(|x| x.is_finite()))
        .map(|(&v, q)| (v as usize, *q))
        .collect();
    // The sample of vertices in the solve, with B restricted to it (3|S| × k).
    let level = |stride: usize| {
        let mut sample: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
        sample.extend(lm_pairs.iter().map(|(v, _)| *v));
        sample.sort_unstable();
        sample.dedup();
        let slot: std::collections::HashMap<usize, usize> = sample.iter().enumerate().map(|(r, &v)| (v, r)).collect();
        let mut b = faer::Mat::<f64>::zeros(3 * sample.len(), k);
        for (j, mode) in prior.identity.iter().chain(&prior.expressions).enumerate() {
            let col = crate::linalg::column_mut(b.as_mut(), j);
            for (r, &v) in sample.iter().enumerate() {
                for c in 0..3 {
                    col[3 * r + c] = mode[3 * v + c] as f64;
                }
            }
        }
        if with_size {
            let col = crate::linalg::column_mut(b.as_mut(), k - 1);
            for (r, &v) in sample.iter().enumerate() {
                for c in 0..3 {
                    col[3 * r + c] = prior.mean[v][c] - centroid[c];
                }
            }
        }
        (sample, slot, b)
    };
    // Early iterations, far from the answer, on a sparser sample.
    let coarse_iterations = options.coarse_iterations.min(options.iterations);
    let coarse = level(options.stride * 3);
    let fine = level(options.stride);
    // The instance of the unknowns `x` in the prior's frame.
    let instance = |x: &DVector<f64>| -> Vec<Point3<f64>> {
        let mut inst = prior.instance(&x.as_slice()[..kid], &x.as_slice()[kid..kid + kex]);
        if with_size {
            let d = x[k - 1];
            for (p, m) in inst.iter_mut().zip(&prior.mean) {
                *p += (m - centroid) * d;
            }
        }
        inst
    };
    let iod_template = crate::model::ict::inter_ocular_distance(
        &landmarks
            .iter()
            .map(|&v| {
                if v == u32::MAX {
                    Point3::origin()
                } else {
                    prior.mean[v as usize]
                }
            })
            .collect::<Vec<_>>(),
    );
    let sigma = options.noise_iod
        * if iod_template.is_finite() && iod_template > 0.0 {
            iod_template
        } else {
            1.0
        };
    let mut x = DVector::<f64>::zeros(k);
    let mut t = *initial;
    let mut mesh = TriMesh::new(prior.mean.clone(), triangles.to_vec());
    let rules = CorrespondenceRules::default();
    let mut previous: Option<Vec<correspondence::Correspondence>> = None;
    let mut wb = faer::Mat::<f64>::zeros(0, 0);
    for iter in 0..options.iterations {
        let (sample, slot, b) = if iter < coarse_iterations { &coarse } else { &fine };
        if iter == coarse_iterations {
            previous = None;
        }
        if wb.nrows() != b.nrows() {
            wb = faer::Mat::<f64>::zeros(b.nrows(), k);
        }
        let s = if options.iterations > 1 {
            iter as f64 / (options.iterations - 1) as f64
        } else {
            1.0
        };
        let limit = options.distance_limit[0] + (options.distance_limit[1] - options.distance_limit[0]) * s;
        let lm_weight = options.landmark_weight[0] * (options.landmark_weight[1] / options.landmark_weight[0]).powf(s);
        let inst = instance(&x);
        mesh.positions = inst.iter().map(|p| t.apply(p)).collect();
        let normals = vertex_normals(&mesh, NormalWeighting::Angle);
        let q: Vec<Point3<f64>> = sample.iter().map(|&v| mesh.positions[v]).collect();
        let qn: Vec<_> = sample.iter().map(|&v| normals[v]).collect();
        let mut r = rules.clone();
        r.max_distance = Some(DistanceLimit::EdgeMultiple(limit));
        // Occluders and hair sit millimetres off the skin: robust weights keep them from dragging the fit.
        r.robust = Some(crate::spatial::correspondence::RobustWeight::GemanMcClure {
            scale: options.robust_scale * edge,
        });
        let (corr, _) =
            correspondence::find_hinted(&q, &qn, &Target::Surface(scan), &r, edge, None, previous.as_deref());
        // Each accepted closest point contributes the residual along the scan
        // normal (tangential sliding costs nothing, which removes the bias of
        // point-to-point closest points) plus a weak point-to-point pull, and
        // each landmark a point-to-point term: per sample vertex r a 3×3
        // weight W_r and a target g_r (in the prior's frame). The normal
        // equations are Σ B_rᵀ W_r B_r and Σ B_rᵀ W_r (g_r − mean_r): W B is
        // formed block by block, then one matrix product gives Bᵀ W B.
        let inv = t.inverse();
        let mut w_blocks = vec![nalgebra::Matrix3::<f64>::zeros(); sample.len()];
        let mut w_res = vec![nalgebra::Vector3::<f64>::zeros(); sample.len()];
        for (row, c) in corr.iter().enumerate() {
            if c.status != Status::Accepted {
                continue;
            }
            let v = sample[row];
            let n = inv.apply_vector(&c.normal);
            let w = c.weight * (n * n.transpose() + nalgebra::Matrix3::identity() * 0.1);
            w_res[row] += w * (inv.apply(&c.target) - prior.mean[v]);
            w_blocks[row] += w;
        }
        for (v, q) in &lm_pairs {
            let r = slot[v];
            w_blocks[r] += nalgebra::Matrix3::identity() * lm_weight;
            w_res[r] += (inv.apply(q) - prior.mean[*v]) * lm_weight;
        }
        for j in 0..k {
            let (src, dst) = (
                crate::linalg::column(b.as_ref(), j),
                crate::linalg::column_mut(wb.as_mut(), j),
            );
            for (r, w) in w_blocks.iter().enumerate() {
                let x = nalgebra::Vector3::new(src[3 * r], src[3 * r + 1], src[3 * r + 2]);
                let y = w * x;
                dst[3 * r..3 * r + 3].copy_from_slice(y.as_slice());
            }
        }
        let gram = crate::linalg::gram_product(b.as_ref(), wb.as_ref());
        let mut normal = DMatrix::<f64>::from_fn(k, k, |i, j| gram[(i, j)]);
        let rhs = DVector::<f64>::from_fn(k, |j, _| {
            let col = crate::linalg::column(b.as_ref(), j);
            w_res
                .iter()
                .enumerate()
                .map(|(r, g)| col[3 * r] * g.x + col[3 * r + 1] * g.y + col[3 * r + 2] * g.z)
                .sum()
        });
        for j in 0..k {
            let prior_sd = if j < kid {
                1.0
            } else if j < kid + kex {
                options.expression_sigma
            } else {
                options.size_sigma
            };
            normal[(j, j)] += sigma * sigma / (prior_sd * prior_sd);
        }
        let bounded: Vec<bool> = (0..k).map(|j| j >= kid && j < kid + kex).collect();
        if let Some(sol) = box_constrained_solve(&normal, &rhs, &bounded) {
            x = sol;
        }
        // Similarity update from the accepted pairs and the landmarks.
        let inst = instance(&x);
        let mut src = Vec::new();
        let mut dst = Vec::new();
        let mut ww = Vec::new();
        for (row, c) in corr.iter().enumerate() {
            if c.status == Status::Accepted {
                src.push(inst[sample[row]]);
                dst.push(c.target);
                ww.push(c.weight);
            }
        }
        for (v, q) in &lm_pairs {
            src.push(inst[*v]);
            dst.push(*q);
            ww.push(lm_weight);
        }
        // Rotation and translation only: size is the identity modes' business
        // (the first ICT mode is mostly scale), so the landmark scale stays.
        let scaled: Vec<Point3<f64>> = src.iter().map(|p| Point3::from(p.coords * t.scale)).collect();
        if let Ok(u) = umeyama(&scaled, &dst, Some(&ww), false) {
            t = Similarity {
                scale: t.scale * u.scale,
                rotation: u.rotation,
                translation: u.translation,
            };
        }
        previous = Some(corr);
    }
    let inst = instance(&x);
    PriorFit {
        identity: x.as_slice()[..kid].to_vec(),
        expression: x.as_slice()[kid..kid + kex].to_vec(),
        size_change: if with_size { x[k - 1] } else { 0.0 },
        similarity: t,
        positions: inst.iter().map(|p| t.apply(p)).collect(),
    }
}

/// Minimises `½ xᵀ N x − gᵀ x` (N symmetric positive definite) with the
/// `bounded` unknowns in [0, 1]: blendshape weights outside that range are
/// not faces. Clamping an unconstrained solution is not enough, since the
/// other weights were chosen to compensate the clamped ones (it turned one
/// expression into a mix of opposite shapes on the simulated suite).
/// Active set first (variables that leave the box are fixed at the bound
/// they crossed and the rest re-solved), then projected coordinate descent,
/// which also releases bounds the active set fixed too eagerly.
fn box_constrained_solve(n: &DMatrix<f64>, g: &DVector<f64>, bounded: &[bool]) -> Option<DVector<f64>> {
    let k = g.len();
    let mut fixed: Vec<Option<f64>> = vec![None; k];
    let mut x = DVector::<f64>::zeros(k);
    for _ in 0..k + 1 {
        let free: Vec<usize> = (0..k).filter(|&j| fixed[j].is_none()).collect();
        let mut rhs = DVector::<f64>::from_iterator(free.len(), free.iter().map(|&j| g[j]));
        for (r, &i) in free.iter().enumerate() {
            for (j, f) in fixed.iter().enumerate() {
                if let Some(b) = f {
                    rhs[r] -= n[(i, j)] * b;
                }
            }
        }
        let sub = DMatrix::<f64>::from_fn(free.len(), free.len(), |r, c| n[(free[r], free[c])]);
        let sol = sub.cholesky()?.solve(&rhs);
        let mut violated = false;
        for (r, &j) in free.iter().enumerate() {
            x[j] = sol[r];
            if bounded[j] && !(0.0..=1.0).contains(&sol[r]) {
                fixed[j] = Some(sol[r].clamp(0.0, 1.0));
                violated = true;
            }
        }
        for (j, f) in fixed.iter().enumerate() {
            if let Some(b) = f {
                x[j] = *b;
            }
        }
        if !violated {
            break;
        }
    }
    // Projected coordinate descent, warm from the active-set point.
    let mut residual = g - n * &x;
    for _ in 0..200 {
        let mut largest: f64 = 0.0;
        for j in 0..k {
            let d = n[(j, j)];
            if d <= 0.0 {
                continue;
            }
            let mut new = x[j] + residual[j] / d;
            if bounded[j] {
                new = new.clamp(0.0, 1.0);
            }
            let delta = new - x[j];
            if delta != 0.0 {
                x[j] = new;
                residual.axpy(-delta, &n.column(j), 1.0);
                largest = largest.max(delta.abs());
            }
        }
        if largest < 1e-7 {
            break;
        }
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The box-constrained minimiser satisfies the KKT conditions: zero
    /// gradient on free unknowns, a gradient pointing out of the box on
    /// unknowns held at a bound.
    #[test]
    fn box_constrained_solve_meets_kkt_conditions() {
        let k = 12;
        // A correlated SPD matrix and a right-hand side that pushes several
        // weights out of [0, 1].
        let a = DMatrix::<f64>::from_fn(20, k, |i, j| {
            ((i * 7 + j * 3) as f64 * 0.37).sin() + if i == j { 2.0 } else { 0.0 }
        });
        let n = a.transpose() * &a + DMatrix::<f64>::identity(k, k) * 0.01;
        let g = DVector::<f64>::from_fn(k, |i, _| 8.0 * ((i as f64) * 1.3).cos());
        let bounded: Vec<bool> = (0..k).map(|j| j >= 3).collect();
        let x = box_constrained_solve(&n, &g, &bounded).unwrap();
        let grad = &n * &x - &g;
        let mut at_bound = 0;
        for j in 0..k {
            if bounded[j] {
                assert!((-1e-12..=1.0 + 1e-12).contains(&x[j]), "x[{j}] = {}", x[j]);
            }
            let scale = 1e-6 * g.norm();
            if bounded[j] && x[j] <= 1e-12 {
                assert!(
                    grad[j] >= -scale,
                    "unknown {j} at 0 wants to decrease further: {}",
                    grad[j]
                );
                at_bound += 1;
            } else if bounded[j] && x[j] >= 1.0 - 1e-12 {
                assert!(
                    grad[j] <= scale,
                    "unknown {j} at 1 wants to increase further: {}",
                    grad[j]
                );
                at_bound += 1;
            } else {
                assert!(grad[j].abs() <= scale, "free unknown {j} has gradient {}", grad[j]);
            }
        }
        assert!(at_bound > 0, "the test should exercise the bounds");
        // Inside the box, the unconstrained solution comes back unchanged.
        let inner = &n * DVector::<f64>::from_element(k, 0.5);
        let y = box_constrained_solve(&n, &inner, &bounded).unwrap();
        assert!((y - DVector::<f64>::from_element(k, 0.5)).norm() < 1e-9);
    }
}
