//! Fitting the morphable model (paper §5.2): identity and expression
//! coefficients found **jointly** (the two bases are not orthogonal to
//! each other) from the observed vertices of a mesh in the model's
//! topology, by regularised least squares under the model's prior
//!
//! `min_α ‖W^½ (A_o α − (y_o − mean_o))‖² / σ² + ‖α‖²`,
//!
//! `A = [U_id diag(σ_id)  U_exp diag(σ_exp)]`, whose minimiser is the mean
//! of the Gaussian posterior `N(α̂, Σ)`, `Σ = (A_oᵀ W A_o / σ² + I)⁻¹`. The
//! posterior gives every vertex, observed or not, an uncertainty: the
//! root-mean-square distance of the vertex from its posterior mean,
//! `sqrt(trace(A_v Σ A_vᵀ))`. Optionally with a similarity pose (alternated
//! with the coefficients), robust (Huber) weights against outliers, and the
//! noise level σ estimated from the residuals. [`fit_scan`] fits to a raw
//! scan by model-space ICP, starting from landmarks.

use super::morphable::{Coefficients, ModelError, MorphableModel, Subspace, to_points};
use crate::linalg::{column, column_mut, gram_product, product};
use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::rigid::{Similarity, umeyama};
use crate::schedule::{linear, progress};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, CorrespondenceRules, DistanceLimit, RobustWeight, Status, Target};
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use nalgebra::Point3;

/// Settings of [`fit_mesh`] and [`fit_scan`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FitOptions {
    /// Identity components used (`None`: all).
    pub identity_components: Option<usize>,
    /// Expression components used (`None`: all).
    pub expression_components: Option<usize>,
    /// Noise standard deviation per coordinate, in the data's units
    /// (`None`: estimated from the residuals, starting from 1 % of the
    /// mean face's RMS radius).
    pub noise_sd: Option<f64>,
    /// Also fit a similarity from the model's frame to the data's: its scale
    /// from the mean face's alignment (units, overall size), then rotation
    /// and translation alternated with the coefficients.
    pub rigid: bool,
    /// Robust weights on the vertex residuals: Huber (threshold 2√3 σ) for
    /// the first half of the iterations, then Tukey's biweight (4.685 √3 σ).
    pub robust: bool,
    /// Alternations of coefficients with pose, weights and noise estimate.
    pub iterations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            identity_components: None,
            expression_components: None,
            noise_sd: None,
            rigid: false,
            robust: false,
            iterations: 5,
        }
    }
}

/// A fitted model instance.
#[derive(Clone, Debug)]
pub struct ModelFit {
    /// Posterior mean coefficients (standard-deviation units).
    pub coefficients: Coefficients,
    /// Takes the model's frame to the data's (identity unless `rigid`).
    pub pose: Similarity,
    /// The reconstructed face (all vertices) in the data's frame.
    pub positions: Vec<Point3<f64>>,
    /// Posterior RMS uncertainty of each vertex from the coefficients'
    /// uncertainty, data units: large where nothing was observed. Shape
    /// outside the model's span is not in it; for a predictive uncertainty
    /// add the noise: `sqrt(vertex_sd² + 3 noise_sd²)`.
    pub vertex_sd: Vec<f64>,
    /// The noise standard deviation used (given or estimated), data units.
    pub noise_sd: f64,
    /// The final weight of each observation (1 without robust weights).
    pub weights: Vec<f64>,
    /// RMS distance of the observed vertices from their fit, data units.
    pub rms_residual: f64,
    /// Posterior covariance of the coefficients (identity then expression), row-major `K × K`.
    pub covariance: Vec<f64>,
}

/// The model's columns in use: `A = [U_id diag(σ_id)  U_exp diag(σ_exp)]` (d × K).
struct Design {
    a: Mat<f64>,
    mean: Vec<f64>,
    kid: usize,
}

impl Design {
    fn new(model: &MorphableModel, options: &FitOptions) -> Result<Design, ModelError> {
        let kid = options
            .identity_components
            .unwrap_or(model.identity.components())
            .min(model.identity.components());
        let kex = options
            .expression_components
            .unwrap_or(model.expression.components())
            .min(model.expression.components());
        let columns = (0..kid)
            .map(|j| (&model.identity, j))
            .chain((0..kex).map(|j| (&model.expression, j)));
        let mean = model
            .identity
            .mean
            .iter()
            .zip(&model.expression.mean)
            .map(|(a, b)| a + b)
            .collect();
        Ok(Design::from_columns(columns, mean, kid))
    }

    /// The colour subspace as a design, `A = U_col diag(σ_col)`: three
    /// values per vertex as for positions, R G B in place of x y z.
    fn colour(sub: &Subspace) -> Design {
        let k = sub.components();
        Design::from_columns((0..k).map(|j| (sub, j)), sub.mean.clone(), k)
    }

    /// Column `c` is `σ_j u_j` of the `c`-th `(subspace, j)`; the first `kid` are identity's.
    fn from_columns<'a>(columns: impl Iterator<Item = (&'a Subspace, usize)>, mean: Vec<f64>, kid: usize) -> Design {
        let columns: Vec<(&Subspace, usize)> = columns.collect();
        let mut a = Mat::<f64>::zeros(mean.len(), columns.len());
        for (c, (sub, j)) in columns.into_iter().enumerate() {
            let sd = sub.variances[j].max(0.0).sqrt();
            column_mut(a.as_mut(), c)
                .iter_mut()
                .zip(sub.direction(j))
                .for_each(|(x, u)| *x = sd * u);
        }
        Design { a, mean, kid }
    }

    fn k(&self) -> usize {
        self.a.ncols()
    }

    /// `mean + A α` at every vertex.
    fn instance(&self, alpha: &[f64]) -> Vec<Point3<f64>> {
        let mut x = self.mean.clone();
        for (j, &c) in alpha.iter().enumerate() {
            x.iter_mut()
                .zip(column(self.a.as_ref(), j))
                .for_each(|(o, &u)| *o += c * u);
        }
        to_points(&x)
    }

    fn coefficients(&self, alpha: &[f64]) -> Coefficients {
        Coefficients {
            identity: alpha[..self.kid].to_vec(),
            expression: alpha[self.kid..].to_vec(),
            colour: Vec::new(),
        }
    }
}

/// The Gaussian posterior of the coefficients.
struct Posterior {
    alpha: Vec<f64>,
    covariance: Mat<f64>,
    /// Effective number of parameters the data determines (`K − trace Σ`).
    dof: f64,
}

/// The data part of the normal equations for observations at vertices
/// `rows` with weights `w`: `G = A_oᵀ W A_o`. It does not depend on the
/// targets or the noise level, so the alternations that only move those
/// (pose, noise estimate) reuse it.
struct NormalEquations {
    /// `A_o` (3m × K).
    ao: Mat<f64>,
    g: Mat<f64>,
    w: Vec<f64>,
}

impl NormalEquations {
    fn new(design: &Design, rows: &[usize], w: &[f64]) -> NormalEquations {
        let k = design.k();
        let m = rows.len();
        let mut ao = Mat::<f64>::zeros(3 * m, k);
        let mut wao = Mat::<f64>::zeros(3 * m, k);
        for j in 0..k {
            let src = column(design.a.as_ref(), j);
            let (dst, wdst) = (column_mut(ao.as_mut(), j), column_mut(wao.as_mut(), j));
            for (r, &v) in rows.iter().enumerate() {
                for c in 0..3 {
                    dst[3 * r + c] = src[3 * v + c];
                    wdst[3 * r + c] = w[r] * src[3 * v + c];
                }
            }
        }
        let g = gram_product(ao.as_ref(), wao.as_ref());
        NormalEquations { ao, g, w: w.to_vec() }
    }

    /// The posterior of α given targets `y` (model frame) at `rows`, noise `sigma` (model units).
    fn solve(&self, design: &Design, rows: &[usize], y: &[Point3<f64>], sigma: f64) -> Result<Posterior, ModelError> {
        let k = design.k();
        let mut wr = Mat::<f64>::zeros(3 * rows.len(), 1);
        for (r, &v) in rows.iter().enumerate() {
            for c in 0..3 {
                wr[(3 * r + c, 0)] = self.w[r] * (y[r][c] - design.mean[3 * v + c]);
            }
        }
        let inv_var = 1.0 / (sigma * sigma);
        let mut normal = Mat::<f64>::from_fn(k, k, |i, j| self.g[(i, j)] * inv_var);
        for i in 0..k {
            normal[(i, i)] += 1.0;
        }
        let llt = normal.llt(Side::Lower).map_err(|e| {
            ModelError::Numerical(format!("the fit's normal equations are not positive definite: {e:?}"))
        })?;
        let mut b = gram_product(self.ao.as_ref(), wr.as_ref());
        for i in 0..k {
            b[(i, 0)] *= inv_var;
        }
        let alpha_m = llt.solve(&b);
        let covariance = llt.solve(Mat::<f64>::identity(k, k));
        let trace: f64 = (0..k).map(|i| covariance[(i, i)]).sum();
        let alpha: Vec<f64> = (0..k).map(|i| alpha_m[(i, 0)]).collect();
        if alpha.iter().any(|x| !x.is_finite()) {
            return Err(ModelError::Numerical("the fitted coefficients are not finite".into()));
        }
        Ok(Posterior {
            alpha,
            covariance,
            dof: k as f64 - trace,
        })
    }
}

/// The posterior of α, from scratch (see [`NormalEquations`]).
fn posterior(
    design: &Design,
    rows: &[usize],
    y: &[Point3<f64>],
    w: &[f64],
    sigma: f64,
) -> Result<Posterior, ModelError> {
    NormalEquations::new(design, rows, w).solve(design, rows, y, sigma)
}

/// `sqrt(trace(A_v Σ A_vᵀ))` per vertex, times `scale`.
fn vertex_sd(design: &Design, covariance: &Mat<f64>, scale: f64) -> Result<Vec<f64>, ModelError> {
    let k = design.k();
    if k == 0 {
        return Ok(vec![0.0; design.mean.len() / 3]);
    }
    // Σ = L Lᵀ, so aᵀ Σ a = ‖Lᵀ a‖²: the rows of A L.
    let l = covariance
        .llt(Side::Lower)
        .map_err(|e| ModelError::Numerical(format!("posterior covariance: {e:?}")))?
        .L()
        .to_owned();
    let al = product(design.a.as_ref(), l.as_ref());
    let n = design.mean.len() / 3;
    let mut var = vec![0.0; n];
    for j in 0..k {
        let col = column(al.as_ref(), j);
        for (v, s) in var.iter_mut().enumerate() {
            *s += col[3 * v] * col[3 * v] + col[3 * v + 1] * col[3 * v + 1] + col[3 * v + 2] * col[3 * v + 2];
        }
    }
    Ok(var.into_iter().map(|s| scale * s.sqrt()).collect())
}

/// Rotation and translation from the model's frame to the data's with the
/// scale held: the identity components carry size (the first one mostly is
/// size), so a free scale would trade off against them at every update.
fn update_pose(pose: &Similarity, src: &[Point3<f64>], dst: &[Point3<f64>], w: &[f64]) -> Similarity {
    let scaled: Vec<Point3<f64>> = src.iter().map(|p| Point3::from(p.coords * pose.scale)).collect();
    match umeyama(&scaled, dst, Some(w), false) {
        Ok(u) => Similarity {
            scale: pose.scale,
            rotation: u.rotation,
            translation: u.translation,
        },
        Err(_) => *pose,
    }
}

/// The result of a fit from its posterior (per-vertex uncertainties computed here).
fn model_fit(
    design: &Design,
    post: &Posterior,
    pose: Similarity,
    positions: Vec<Point3<f64>>,
    noise_sd: f64,
    weights: Vec<f64>,
    rms_residual: f64,
) -> Result<ModelFit, ModelError> {
    let k = design.k();
    // Never hand out a face with NaN vertices: a pose or noise estimate that
    // ran away is reported as a numerical failure.
    let finite = positions.iter().all(|p| p.iter().all(|x| x.is_finite()));
    if !(finite && noise_sd.is_finite() && pose.scale.is_finite()) {
        return Err(ModelError::Numerical(
            "the fit diverged: the fitted face or its pose is not finite".into(),
        ));
    }
    let vertex_sd = vertex_sd(design, &post.covariance, pose.scale)?;
    if !vertex_sd.iter().all(|x| x.is_finite()) {
        return Err(ModelError::Numerical(
            "the posterior covariance is not finite (a singular or ill-conditioned system)".into(),
        ));
    }
    Ok(ModelFit {
        coefficients: design.coefficients(&post.alpha),
        pose,
        vertex_sd,
        positions,
        noise_sd,
        weights,
        rms_residual,
        covariance: (0..k * k).map(|i| post.covariance[(i / k, i % k)]).collect(),
    })
}

/// The observed vertices (all when `None`, each checked to be a model
/// vertex) whose data is `usable`; an error naming `what` when none is.
fn observed_rows(
    model: &MorphableModel,
    observed: Option<&[u32]>,
    usable: impl Fn(usize) -> bool,
    what: &str,
) -> Result<Vec<usize>, ModelError> {
    let rows: Vec<usize> = match observed {
        Some(o) => check_rows(model, o)?,
        None => (0..model.vertex_count()).collect(),
    };
    let rows: Vec<usize> = rows.into_iter().filter(|&v| usable(v)).collect();
    if rows.is_empty() {
        return Err(ModelError::Invalid(format!("no observed vertex with {what}")));
    }
    Ok(rows)
}

fn check_rows(model: &MorphableModel, observed: &[u32]) -> Result<Vec<usize>, ModelError> {
    let n = model.vertex_count();
    observed
        .iter()
        .map(|&v| {
            if (v as usize) < n {
                Ok(v as usize)
            } else {
                Err(ModelError::Invalid(format!(
                    "observed vertex {v} is not one of the model's {n} vertices"
                )))
            }
        })
        .collect()
}

/// RMS radius of the mean face about its centroid (scale of the default noise level).
fn mean_radius(design: &Design) -> f64 {
    let p = to_points(&design.mean);
    let c = p.iter().map(|q| q.coords).sum::<nalgebra::Vector3<f64>>() / p.len().max(1) as f64;
    (p.iter().map(|q| (q.coords - c).norm_squared()).sum::<f64>() / p.len().max(1) as f64).sqrt()
}

/// Fits `model` to `mesh` (positions in the model's topology) using the
/// vertices `observed` (all when `None`).
pub fn fit_mesh(
    model: &MorphableModel,
    mesh: &[Point3<f64>],
    observed: Option<&[u32]>,
    options: &FitOptions,
) -> Result<ModelFit, ModelError> {
    if mesh.len() != model.vertex_count() {
        return Err(ModelError::VertexCount {
            got: mesh.len(),
            expected: model.vertex_count(),
        });
    }
    let rows = observed_rows(
        model,
        observed,
        |v| mesh[v].iter().all(|x| x.is_finite()),
        "finite coordinates",
    )?;
    if options.noise_sd.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(ModelError::Invalid("noise_sd must be positive".into()));
    }
    let design = Design::new(model, options)?;
    let y: Vec<Point3<f64>> = rows.iter().map(|&v| mesh[v]).collect();
    let mean_pts = to_points(&design.mean);
    let mut pose = Similarity::identity();
    if options.rigid {
        let src: Vec<Point3<f64>> = rows.iter().map(|&v| mean_pts[v]).collect();
        pose = umeyama(&src, &y, None, true)
            .map_err(|e| ModelError::Invalid(format!("initial pose from the observed vertices: {e}")))?;
    }
    let mut sigma = options.noise_sd.unwrap_or(0.01 * mean_radius(&design) * pose.scale);
    let mut w = vec![1.0; rows.len()];
    let rounds = if options.rigid || options.robust || options.noise_sd.is_none() {
        options.iterations.max(1)
    } else {
        1
    };
    let mut post = None;
    let mut normal: Option<NormalEquations> = None;
    for round in 0..rounds {
        let inv = pose.inverse();
        let y_model: Vec<Point3<f64>> = y.iter().map(|p| inv.apply(p)).collect();
        if normal.as_ref().is_none_or(|n| n.w != w) {
            normal = Some(NormalEquations::new(&design, &rows, &w));
        }
        let p = normal
            .as_ref()
            .expect("just built")
            .solve(&design, &rows, &y_model, sigma / pose.scale)?;
        let fitted = design.instance(&p.alpha);
        if options.rigid {
            let src: Vec<Point3<f64>> = rows.iter().map(|&v| fitted[v]).collect();
            pose = update_pose(&pose, &src, &y, &w);
        }
        let resid: Vec<f64> = rows
            .iter()
            .zip(&y)
            .map(|(&v, q)| (pose.apply(&fitted[v]) - q).norm())
            .collect();
        if options.noise_sd.is_none() {
            let (sw, swr): (f64, f64) = resid
                .iter()
                .zip(&w)
                .fold((0.0, 0.0), |(a, b), (r, wi)| (a + wi, b + wi * r * r));
            let dof = (3.0 * sw - p.dof).max(1.0);
            let estimate = (swr / dof).sqrt();
            if estimate.is_finite() && estimate > 0.0 {
                sigma = estimate;
            }
        }
        if options.robust {
            // Huber first (convex: a safe start from least squares), then
            // Tukey's biweight, which gives gross outliers no weight at all.
            let scale = 3f64.sqrt() * sigma;
            w = if round < rounds / 2 {
                let c = 2.0 * scale;
                resid.iter().map(|&r| if r <= c { 1.0 } else { c / r }).collect()
            } else {
                let c = 4.685 * scale;
                resid
                    .iter()
                    .map(|&r| if r < c { (1.0 - (r / c).powi(2)).powi(2) } else { 0.0 })
                    .collect()
            };
        }
        post = Some(p);
    }
    let post = post.expect("at least one round");
    let fitted = design.instance(&post.alpha);
    let positions: Vec<Point3<f64>> = fitted.iter().map(|p| pose.apply(p)).collect();
    let rms = (rows
        .iter()
        .zip(&y)
        .map(|(&v, q)| (positions[v] - q).norm_squared())
        .sum::<f64>()
        / rows.len() as f64)
        .sqrt();
    model_fit(&design, &post, pose, positions, sigma, w, rms)
}

/// Settings of [`fit_scan`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScanFitOptions {
    /// Components, noise and robustness (the pose is always fitted).
    pub fit: FitOptions,
    /// Closest-point iterations.
    pub iterations: usize,
    /// Correspondence distance limit in mean model edges, first and last iteration.
    pub distance_limit: [f64; 2],
    /// Each landmark counts as this many vertices.
    pub landmark_weight: f64,
}

impl Default for ScanFitOptions {
    fn default() -> Self {
        ScanFitOptions {
            fit: FitOptions {
                noise_sd: None,
                ..FitOptions::default()
            },
            iterations: 20,
            distance_limit: [10.0, 3.0],
            landmark_weight: 10.0,
        }
    }
}

/// A fit to a raw scan, with the model vertices that found a scan point.
#[derive(Clone, Debug)]
pub struct ScanFit {
    pub fit: ModelFit,
    /// Model vertices with an accepted closest point at the last iteration.
    pub corresponded: Vec<u32>,
}

/// Fits `model` directly to a raw `scan` (model-space ICP): the pose from
/// the landmarks (`scan_landmarks[l]` is the scan position of the model's
/// landmark `l`, NaN when missing; at least 3), then closest points on the
/// scan (boundary, normal and distance rejection, Geman-McClure weights)
/// alternated with the linear solve and a pose update. Data units.
pub fn fit_scan(
    model: &MorphableModel,
    scan: &SurfaceIndex,
    scan_landmarks: &[Point3<f64>],
    options: &ScanFitOptions,
) -> Result<ScanFit, ModelError> {
    if scan_landmarks.len() != model.landmarks.len() {
        return Err(ModelError::Invalid(format!(
            "{} scan landmarks given, the model has {}",
            scan_landmarks.len(),
            model.landmarks.len()
        )));
    }
    let design = Design::new(model, &options.fit)?;
    let mean_pts = to_points(&design.mean);
    let lm: Vec<(usize, Point3<f64>)> = model
        .landmarks
        .iter()
        .zip(scan_landmarks)
        .filter(|(_, q)| q.iter().all(|x| x.is_finite()))
        .map(|(&v, q)| (v as usize, *q))
        .collect();
    let src: Vec<Point3<f64>> = lm.iter().map(|(v, _)| mean_pts[*v]).collect();
    let dst: Vec<Point3<f64>> = lm.iter().map(|(_, q)| *q).collect();
    let mut pose = crate::rigid::align_landmarks_robust(&src, &dst, true)
        .map_err(|e| ModelError::Invalid(format!("pose from the landmarks: {e}")))?
        .transform;
    let mut mesh = TriMesh::new(mean_pts.clone(), model.triangles.clone());
    let edges = crate::mesh::topology::Edges::new(&mesh);
    let edge_model = crate::mesh::geometry::mean_edge_length(&mesh, &edges);
    let mut sigma = options.fit.noise_sd.unwrap_or(0.01 * mean_radius(&design) * pose.scale);
    let mut alpha = vec![0.0; design.k()];
    let mut previous: Option<Vec<correspondence::Correspondence>> = None;
    let mut last = None;
    let iterations = options.iterations.max(1);
    for it in 0..iterations {
        let limit = linear(options.distance_limit, progress(it, iterations));
        let fitted = design.instance(&alpha);
        mesh.positions = fitted.iter().map(|p| pose.apply(p)).collect();
        let normals = vertex_normals(&mesh, NormalWeighting::Angle);
        let edge = edge_model * pose.scale;
        let rules = CorrespondenceRules {
            max_distance: Some(DistanceLimit::EdgeMultiple(limit)),
            robust: Some(RobustWeight::GemanMcClure { scale: edge }),
            ..CorrespondenceRules::default()
        };
        let (corr, _) = correspondence::find_hinted(
            &mesh.positions,
            &normals,
            &Target::Surface(scan),
            &rules,
            edge,
            None,
            previous.as_deref(),
        );
        let mut rows = Vec::new();
        let mut y = Vec::new();
        let mut w = Vec::new();
        for (v, c) in corr.iter().enumerate() {
            if c.status == Status::Accepted {
                rows.push(v);
                y.push(c.target);
                w.push(c.weight);
            }
        }
        let accepted = rows.len();
        for (v, q) in &lm {
            rows.push(*v);
            y.push(*q);
            w.push(options.landmark_weight);
        }
        let inv = pose.inverse();
        let y_model: Vec<Point3<f64>> = y.iter().map(|p| inv.apply(p)).collect();
        let post = posterior(&design, &rows, &y_model, &w, sigma / pose.scale)?;
        alpha.clone_from(&post.alpha);
        let fitted = design.instance(&alpha);
        let src: Vec<Point3<f64>> = rows.iter().map(|&v| fitted[v]).collect();
        pose = update_pose(&pose, &src, &y, &w);
        if options.fit.noise_sd.is_none() && accepted > 0 {
            let (sw, swr) = (0..accepted).fold((0.0, 0.0), |(a, b), r| {
                (
                    a + w[r],
                    b + w[r] * (pose.apply(&fitted[rows[r]]) - y[r]).norm_squared(),
                )
            });
            let estimate = (swr / (3.0 * sw - post.dof).max(1.0)).sqrt();
            if estimate.is_finite() && estimate > 0.0 {
                sigma = estimate;
            }
        }
        last = Some((post, rows[..accepted].to_vec(), w, y));
        previous = Some(corr);
    }
    let (post, corresponded, w, y) = last.expect("at least one iteration");
    let fitted = design.instance(&post.alpha);
    let positions: Vec<Point3<f64>> = fitted.iter().map(|p| pose.apply(p)).collect();
    let m = corresponded.len().max(1) as f64;
    let rms = (corresponded
        .iter()
        .zip(&y)
        .map(|(&v, q)| (positions[v] - q).norm_squared())
        .sum::<f64>()
        / m)
        .sqrt();
    Ok(ScanFit {
        fit: model_fit(&design, &post, pose, positions, sigma, w, rms)?,
        corresponded: corresponded.into_iter().map(|v| v as u32).collect(),
    })
}

/// A fit of the model's colour PCA to observed vertex colours.
#[derive(Clone, Debug)]
pub struct ColourFit {
    /// Colour coefficients (standard-deviation units).
    pub coefficients: Vec<f64>,
    /// The model's colour with them at every vertex, RGB in [0, 1] (not clamped).
    pub colours: Vec<[f64; 3]>,
    /// RMS difference at the observed vertices, per channel, in [0, 1] units.
    pub rms_residual: f64,
}

/// Fits the colour subspace to `colours` (one per model vertex, RGB in
/// [0, 1]) at the vertices `observed` (all when `None`): the posterior mean
/// `min_β ‖A_o β − (c_o − mean_o)‖² / σ² + ‖β‖²` with
/// `A = U_col diag(σ_col)` and `σ` the noise per channel (`noise_sd`, else
/// the model's PPCA noise, at least 1/255). Errors when the model has no colour.
pub fn fit_colour(
    model: &MorphableModel,
    colours: &[[f64; 3]],
    observed: Option<&[u32]>,
    noise_sd: Option<f64>,
) -> Result<ColourFit, ModelError> {
    let sub = model
        .colour
        .as_ref()
        .ok_or_else(|| ModelError::Invalid("the model has no colour model".into()))?;
    if colours.len() != model.vertex_count() {
        return Err(ModelError::VertexCount {
            got: colours.len(),
            expected: model.vertex_count(),
        });
    }
    if noise_sd.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(ModelError::Invalid("noise_sd must be positive".into()));
    }
    let rows = observed_rows(
        model,
        observed,
        |v| colours[v].iter().all(|x| x.is_finite()),
        "a finite colour",
    )?;
    let sigma = noise_sd.unwrap_or(sub.noise_variance.sqrt().max(1.0 / 255.0));
    // The same regularised least squares as the shape fit's, on the colour
    // subspace's columns, every observation of weight 1.
    let design = Design::colour(sub);
    let beta = if design.k() == 0 {
        Vec::new()
    } else {
        let y: Vec<Point3<f64>> = rows.iter().map(|&v| Point3::from(colours[v])).collect();
        posterior(&design, &rows, &y, &vec![1.0; rows.len()], sigma)?.alpha
    };
    let fitted: Vec<[f64; 3]> = design.instance(&beta).iter().map(|p| [p.x, p.y, p.z]).collect();
    let rms = (rows
        .iter()
        .map(|&v| (0..3).map(|ch| (fitted[v][ch] - colours[v][ch]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / (3 * rows.len()) as f64)
        .sqrt();
    Ok(ColourFit {
        coefficients: beta,
        colours: fitted,
        rms_residual: rms,
    })
}
