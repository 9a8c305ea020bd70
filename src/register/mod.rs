//! Non-rigid registration of a face template onto a raw scan (Chu, Romdhani
//! and Chen, section 3).
//!
//! 1. **Alignment**: a similarity from the landmarks, robust to wrong ones
//!    (the scan may be in mm, cm or m, in any pose).
//! 2. **Cleaning**: scan parts far from the aligned template (shoulders,
//!    clothes, stray pieces) and small components are dropped.
//! 3. **Fitting**, method [`Method::Laplacian`]: per coordinate, the unknowns
//!    are the template vertices `v` and one auxiliary normal column `n̄` per
//!    triangle; the energy
//!    `α ē² ‖D [v; n̄]‖² + Σ wᵢ ‖vᵢ − cᵢ‖² + β ‖n̄ − ñ‖² + Σ γ ‖v_l − L_l‖² + constraints`
//!    is quadratic (eq. 7-10): `D` is the difference of deformation
//!    gradients across edges ([`crate::mesh::deformation`]), `cᵢ` the
//!    accepted closest points, `ñ` the normals of the previous iterate.
//!    Gauss-Newton iterations refresh `cᵢ` and `ñ` and solve; the stiffness
//!    `α` decreases stage by stage. The system is the same for x, y and z:
//!    one sparse Cholesky factor, three right-hand sides, the symbolic
//!    analysis done once per registration.
//! 4. **Constraints** (each optional): the neck boundary held on the plane
//!    fitted after alignment, the back of the head held to the aligned
//!    template where the scan has no data, and the inner-lip boundary
//!    matched to the scan's mouth curve.

pub mod detect;
pub mod nicp;
pub mod template;

pub use template::{Regions, Template, TemplateError};

use crate::linalg::{SolveError, SpdSolver};
use crate::mesh::deformation::{DeformationGradient, NormalColumn, deformation_smoothness, normal_column};
use crate::mesh::geometry::{NormalWeighting, mean_edge_length, vertex_normals};
use crate::mesh::topology::{Edges, connected_components};
use crate::mesh::{MeshError, TriMesh};
use crate::model::prior::{FitTarget, PriorFitOptions, ShapePrior, fit_prior};
use crate::rigid::{RigidError, Similarity, align_landmarks_robust};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, CorrespondenceRules, DistanceLimit, RobustWeight, Status, Target};
use nalgebra::{Point3, Vector3};
use serde::Serialize;
use sprs::{CsMat, TriMat};
use std::time::Instant;

/// NICP's stiffness relative to the Laplacian method's for the same schedule:
/// its 12 unknowns per vertex need a stiffer map field (measured on the
/// simulated suite).
const NICP_STIFFNESS_SCALE: f64 = 1000.0;

/// The fitting method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Method {
    /// The paper's: smoothness of the deformation gradients with auxiliary normals.
    Laplacian,
    /// Amberg, Romdhani and Vetter's optimal-step NICP: one affine map per
    /// vertex, stiffness on the maps' differences along edges.
    Nicp,
}

/// How the non-rigid fit proceeds, stage by stage. A registration that
/// starts from a fitted shape prior and one that starts from the
/// landmark-aligned template (the plain method) need different ones:
/// [`Schedule::with_prior`] and [`Schedule::without_prior`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Schedule {
    /// Stiffness α of each stage, decreasing.
    pub stiffness: Vec<f64>,
    /// Gauss-Newton iterations per stage (fewer when the mesh stops moving).
    /// The system matrix is factorised once per stage (see the fallback
    /// targets in the fitting loop); each iteration costs new closest
    /// points and three solves.
    pub iterations_per_stage: usize,
    /// Landmark weight γ at the first and the last stage, geometric in between.
    pub landmark_weight: [f64; 2],
    /// Robust (Geman-McClure) weights with this scale, in mean template edges; 0: off.
    pub robust_scale: f64,
    /// Hold the template's neck boundary on the plane it spans at the start.
    pub neck_plane: bool,
}

impl Schedule {
    /// After a prior fit: the fitted instance already has the person's
    /// proportions, placed by the landmarks, so the fit starts fairly loose,
    /// the landmarks are light (annotations carry millimetres of noise that
    /// drag vertices sideways) and the neck plane spanned by the instance is
    /// the person's.
    pub fn with_prior() -> Schedule {
        Schedule {
            stiffness: vec![300.0, 100.0, 30.0, 10.0, 3.0],
            iterations_per_stage: 2,
            landmark_weight: [1.0, 0.1],
            robust_scale: 1.0,
            neck_plane: true,
        }
    }

    /// Without a prior (the plain method): the aligned template has the mean
    /// proportions, so the fit starts much stiffer (the first stages move
    /// the whole head as smoothly as a warp) and takes more iterations per
    /// stage, the landmarks are all that hold the face's parts in place
    /// along the surface, the data term tolerates the larger residuals of
    /// the first stages, and the neck plane stays off (the template's neck
    /// boundary is not the person's).
    pub fn without_prior() -> Schedule {
        Schedule {
            stiffness: vec![10000.0, 3000.0, 1000.0, 300.0, 100.0, 30.0, 10.0, 3.0],
            iterations_per_stage: 5,
            landmark_weight: [30.0, 3.0],
            robust_scale: 3.0,
            neck_plane: false,
        }
    }

    fn validate(&self, name: &str) -> Result<(), RegisterError> {
        if self.stiffness.is_empty() || self.stiffness.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
            return Err(RegisterError::Invalid(format!(
                "{name}.stiffness needs positive finite values, got {:?}",
                self.stiffness
            )));
        }
        if self.iterations_per_stage == 0 {
            return Err(RegisterError::Invalid(format!(
                "{name}.iterations_per_stage must be at least 1"
            )));
        }
        non_negative(
            &format!("{name}."),
            &[
                ("landmark_weight[0]", self.landmark_weight[0]),
                ("landmark_weight[1]", self.landmark_weight[1]),
                ("robust_scale", self.robust_scale),
            ],
        )
    }
}

/// Checks that each named value is finite and non-negative, naming the first that is not.
fn non_negative(prefix: &str, values: &[(&str, f64)]) -> Result<(), RegisterError> {
    match values.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        Some((what, v)) => Err(RegisterError::Invalid(format!(
            "{prefix}{what} must be finite and non-negative, got {v}"
        ))),
        None => Ok(()),
    }
}

/// Registration settings. The defaults suit face scans of any unit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RegistrationOptions {
    pub method: Method,
    /// The schedule of a registration that starts from a fitted prior.
    pub with_prior: Schedule,
    /// The schedule of one that starts from the aligned template.
    pub without_prior: Schedule,
    /// Weight β tying the auxiliary normals to the previous iterate's.
    pub normal_weight: f64,
    /// Correspondence rules; the distance limit shrinks from `distance_limit[0]`
    /// to `distance_limit[1]` mean template edges over the stages.
    pub rules: CorrespondenceRules,
    pub distance_limit: [f64; 2],
    /// Drop scan parts farther than this fraction of the IOD from the aligned template.
    pub clean_distance_iod: Option<f64>,
    /// Hold the back of the head to the start shape where the scan has no data.
    pub back_shell: bool,
    /// Match the template's mouth loop to the scan's inner-lip curve (from
    /// landmarks 60-67; open mouths only). Off by default: it folds the lips
    /// of the ICT template, whose mouth hole lies behind the lips' contact line.
    pub mouth_curve: bool,
    /// Weights of the three constraints.
    pub constraint_weight: f64,
    /// Scans much denser than this mean edge (in mean template edges) are
    /// resampled to it before anything else (see
    /// [`crate::mesh::resample::resample_to_edge`]), so that a scan of a
    /// million points costs about what one at this density does. `None`
    /// fits every triangle.
    pub scan_resolution: Option<f64>,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        RegistrationOptions {
            method: Method::Laplacian,
            with_prior: Schedule::with_prior(),
            without_prior: Schedule::without_prior(),
            normal_weight: 1.0,
            rules: CorrespondenceRules::default(),
            distance_limit: [10.0, 4.0],
            clean_distance_iod: Some(0.35),
            back_shell: true,
            mouth_curve: false,
            constraint_weight: 1.0,
            scan_resolution: Some(0.6),
        }
    }
}

impl RegistrationOptions {
    /// The schedule a registration with or without a prior follows.
    pub fn schedule(&self, has_prior: bool) -> &Schedule {
        if has_prior {
            &self.with_prior
        } else {
            &self.without_prior
        }
    }

    /// Checks that every weight and limit is finite and in range, naming the first that is not.
    pub fn validate(&self) -> Result<(), RegisterError> {
        self.with_prior.validate("with_prior")?;
        self.without_prior.validate("without_prior")?;
        non_negative(
            "",
            &[
                ("normal_weight", self.normal_weight),
                ("distance_limit[0]", self.distance_limit[0]),
                ("distance_limit[1]", self.distance_limit[1]),
                ("constraint_weight", self.constraint_weight),
            ],
        )?;
        if let Some(k) = self.scan_resolution {
            if !(k.is_finite() && k > 0.0) {
                return Err(RegisterError::Invalid(format!(
                    "scan_resolution must be positive and finite, got {k}"
                )));
            }
        }
        if let Some(k) = self.clean_distance_iod {
            if !(k.is_finite() && k > 0.0) {
                return Err(RegisterError::Invalid(format!(
                    "clean_distance_iod must be positive and finite, got {k}"
                )));
            }
        }
        Ok(())
    }
}

/// Why a registration failed.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    #[error("scan: {0}")]
    Scan(MeshError),
    #[error("template: {0}")]
    Template(MeshError),
    #[error("landmarks: {0}")]
    Landmarks(#[from] RigidError),
    #[error("expected one scan landmark per template landmark ({template}), got {scan}")]
    LandmarkCount { template: usize, scan: usize },
    #[error("the linear system failed: {0}")]
    Solve(#[from] SolveError),
    #[error("no scan point corresponds to the template after alignment: the scan does not overlap the face")]
    NoOverlap,
    #[error(
        "every template vertex's correspondence was rejected (no scan point {no_target}, scan boundary {boundary}, \
         normals disagree {normal}, too far {distance}, crossing the template {crossing}): the scan is near the \
         face but the rules refuse it; loosen them or check the landmarks"
    )]
    AllCorrespondencesRejected {
        no_target: usize,
        boundary: usize,
        normal: usize,
        distance: usize,
        crossing: usize,
    },
    #[error(
        "scan landmarks: {0} (at least 3 present and spread over the face are needed: they fix the scan's pose and units)"
    )]
    ScanLandmarks(RigidError),
    #[error("the registration diverged (non-finite vertices at stage {stage})")]
    Diverged { stage: usize },
    #[error("the registration was cancelled")]
    Cancelled,
    #[error(
        "no face found in the scan: at best {:.0}% of the scan lies on the template in any pose (its landmarks would place it)",
        100.0 * score
    )]
    NoFace { score: f64 },
    #[error(
        "the template fits the scan equally well in two places far apart ({:.0}% and {:.0}% of the scan on it): it holds two faces, or nothing the search can tell for one; give its landmarks",
        100.0 * score,
        100.0 * second
    )]
    SeveralFaces { score: f64, second: f64 },
    #[error("{0}")]
    Invalid(String),
}

/// One Gauss-Newton iteration.
#[derive(Clone, Debug, Serialize)]
pub struct IterationLog {
    pub stage: usize,
    pub stiffness: f64,
    pub accepted: usize,
    pub mean_distance: f64,
    pub max_move: f64,
}

/// Where the time went, in seconds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timings {
    pub alignment: f64,
    pub cleaning: f64,
    /// Fitting the shape prior (0 without one).
    pub prior: f64,
    pub setup: f64,
    pub correspondences: f64,
    pub factorisation: f64,
    pub solves: f64,
    pub total: f64,
}

/// Quality metrics (the paper's table), in scan units and % of the IOD.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Metrics {
    /// Inter-ocular distance used for the percentages (scan landmarks, else the result).
    pub iod: f64,
    /// Mean distance of the result's landmark vertices to the scan landmarks.
    pub feature_point_error: f64,
    pub feature_point_error_percent_iod: f64,
    /// Mean and median distance of the corresponded vertices to the scan surface.
    pub point_to_surface_mean: f64,
    pub point_to_surface_median: f64,
    pub point_to_surface_percent_iod: f64,
    pub corresponded: usize,
    /// Triangles whose normal turned by more than 90° from the aligned
    /// template's (the rest shape the user gave): fold-overs made by the
    /// prior fit or the non-rigid stages. Triangles of zero area in the
    /// result (no normal) count too.
    pub flipped_triangles: usize,
}

/// The result: the template in correspondence with the scan.
pub struct Registration {
    /// Template topology, scan frame and units.
    pub mesh: TriMesh,
    /// `v_corresp`: vertices with a valid correspondence at the end (section 5.2).
    pub corresponded: Vec<bool>,
    /// Per vertex, the distance to the scan surface (scan units).
    pub distances: Vec<f64>,
    /// The similarity that took the template onto the scan.
    pub alignment: Similarity,
    pub landmark_inliers: Vec<bool>,
    pub scan_vertices_removed: usize,
    /// Scan triangles after resampling (see
    /// [`RegistrationOptions::scan_resolution`]; the scan's own count when it
    /// was not resampled), before cleaning.
    pub scan_triangles_resampled: usize,
    /// Scan triangles whose winding was reversed: to agree with their
    /// neighbours, or, for a whole patch facing inwards, with the aligned
    /// template (merged views wound differently, inverted exports).
    pub scan_triangles_reoriented: usize,
    pub metrics: Metrics,
    pub log: Vec<IterationLog>,
    pub timings: Timings,
}

/// The inner-lip curve of a scan from landmarks 60-67 (closed polyline,
/// Catmull-Rom refined): `None` when any of them is missing.
pub fn mouth_curve_from_landmarks(landmarks: &[Point3<f64>]) -> Option<Vec<Point3<f64>>> {
    let ring: Vec<Point3<f64>> = (60..68).map(|i| landmarks.get(i).copied()).collect::<Option<_>>()?;
    if !ring.iter().all(|p| p.iter().all(|x| x.is_finite())) {
        return None;
    }
    let n = ring.len();
    let mut out = Vec::new();
    for i in 0..n {
        let (p0, p1, p2, p3) = (ring[(i + n - 1) % n], ring[i], ring[(i + 1) % n], ring[(i + 2) % n]);
        for k in 0..8 {
            let t = k as f64 / 8.0;
            let (t2, t3) = (t * t, t * t * t);
            let c = p1.coords * 2.0
                + (p2 - p0) * t
                + (p0.coords * 2.0 - p1.coords * 5.0 + p2.coords * 4.0 - p3.coords) * t2
                + (p1.coords * 3.0 - p0.coords - p2.coords * 3.0 + p3.coords) * t3;
            out.push(Point3::from(c * 0.5));
        }
    }
    Some(out)
}

/// The point of a closed polyline on the plane through `p` with normal
/// `n`, nearest `p` (`None` when the plane misses the curve).
fn curve_plane_point(curve: &[Point3<f64>], p: &Point3<f64>, n: &Vector3<f64>) -> Option<Point3<f64>> {
    let mut best: Option<(f64, Point3<f64>)> = None;
    for i in 0..curve.len() {
        let (a, b) = (curve[i], curve[(i + 1) % curve.len()]);
        let (da, db) = ((a - p).dot(n), (b - p).dot(n));
        if da * db <= 0.0 && da != db {
            let q = a + (b - a) * (da / (da - db));
            let d = (q - p).norm();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, q));
            }
        }
    }
    best.map(|(_, q)| q)
}

/// Removes scan vertices farther than `limit` from the aligned template and
/// components smaller than 1% of the largest; returns how many were removed.
fn clean_scan(
    scan: &mut TriMesh,
    template: &TriMesh,
    surface: &SurfaceIndex,
    limit: f64,
) -> Result<usize, RegisterError> {
    let before = scan.vertex_count();
    // Most scan points decide on the nearest template *vertex* (a kd-tree is
    // several times faster than exact surface queries): the surface is no
    // farther than that vertex, and no nearer than its distance minus the
    // longest template edge. Only the points in between need the exact test.
    let longest = Edges::new(template)
        .edges
        .iter()
        .map(|&[a, b]| (template.positions[a as usize] - template.positions[b as usize]).norm())
        .fold(0.0, f64::max);
    let vertices = crate::spatial::PointIndex::new(&template.positions).map_err(RegisterError::Template)?;
    let nearest = vertices.nearest_many(&scan.positions);
    let unsure: Vec<usize> = (0..nearest.len())
        .filter(|&i| nearest[i].is_some_and(|(_, d)| d > limit && d <= limit + longest))
        .collect();
    let exact = surface.closest_points(&unsure.iter().map(|&i| scan.positions[i]).collect::<Vec<_>>(), limit);
    let mut keep: Vec<bool> = nearest.iter().map(|h| h.is_some_and(|(_, d)| d <= limit)).collect();
    for (&i, h) in unsure.iter().zip(&exact) {
        keep[i] = h.is_some();
    }
    scan.retain_vertices(&keep);
    let c = connected_components(scan);
    if let Some(&largest) = c.triangle_counts.first() {
        let keep: Vec<bool> = c
            .vertex_component
            .iter()
            .map(|&k| c.triangle_counts[k as usize] * 100 >= largest && c.triangle_counts[k as usize] > 0)
            .collect();
        scan.retain_vertices(&keep);
    }
    Ok(before - scan.vertex_count())
}

/// Makes the scan's triangles agree in orientation with their neighbours and
/// turns each consistently oriented patch that faces away from the aligned
/// template (area-weighted normal disagreement at the closest template
/// points over 4 times the agreement), so that the normal-compatibility rule sees a scan
/// whose views were wound differently as it is. Returns the triangles flipped.
fn orient_scan(scan: &mut TriMesh, template: &TriMesh, surface: &SurfaceIndex) -> Result<usize, RegisterError> {
    let edges = Edges::new(scan);
    let patches = crate::mesh::topology::orientation_patches(scan, &edges);
    for (tri, &flip) in scan.triangles.iter_mut().zip(&patches.flip) {
        if flip {
            tri.swap(1, 2);
        }
    }
    // Vote on a bounded sample of each patch's triangles.
    const SAMPLES_PER_PATCH: usize = 512;
    let mut seen = vec![0usize; patches.triangle_counts.len()];
    let mut sample = Vec::new();
    for (t, &p) in patches.triangle_patch.iter().enumerate() {
        let stride = patches.triangle_counts[p as usize].div_ceil(SAMPLES_PER_PATCH);
        if seen[p as usize] % stride == 0 {
            sample.push(t);
        }
        seen[p as usize] += 1;
    }
    let centroids: Vec<Point3<f64>> = sample
        .iter()
        .map(|&t| {
            let [a, b, c] = scan.triangle_points(t);
            Point3::from((a.coords + b.coords + c.coords) / 3.0)
        })
        .collect();
    let template_normals = crate::mesh::geometry::face_normals(template);
    let hits = surface.closest_points(&centroids, f64::INFINITY);
    // Agreement and disagreement per patch, area-weighted.
    let mut agree = vec![0.0f64; patches.triangle_counts.len()];
    let mut disagree = vec![0.0f64; patches.triangle_counts.len()];
    for (&t, hit) in sample.iter().zip(&hits) {
        if let Some(h) = hit {
            let [a, b, c] = scan.triangle_points(t);
            // Twice the area times the unit normal: larger triangles count more.
            let d = (b - a).cross(&(c - a)).dot(&template_normals[h.triangle as usize]);
            let p = patches.triangle_patch[t] as usize;
            if d >= 0.0 {
                agree[p] += d;
            } else {
                disagree[p] -= d;
            }
        }
    }
    // A patch facing inwards disagrees almost everywhere; one that merely
    // lies where the template curls (lips, ears) disagrees in part.
    let inward: Vec<bool> = agree.iter().zip(&disagree).map(|(&a, &d)| d > 4.0 * a).collect();
    let mut flipped = patches.flip.iter().filter(|&&f| f).count();
    for (t, tri) in scan.triangles.iter_mut().enumerate() {
        if inward[patches.triangle_patch[t] as usize] {
            tri.swap(1, 2);
            // A triangle flipped twice is back to its input winding.
            if patches.flip[t] {
                flipped -= 1;
            } else {
                flipped += 1;
            }
        }
    }
    Ok(flipped)
}

/// The similarity taking the prior's frame onto the template's (identity
/// when the prior's mean is the template mesh, as for the built-in pair).
fn prior_frame(prior: &ShapePrior, template: &[Point3<f64>]) -> Result<Similarity, RegisterError> {
    if prior.mean.as_slice() == template {
        return Ok(Similarity::identity());
    }
    crate::rigid::umeyama(&prior.mean, template, None, true)
        .map_err(|e| RegisterError::Invalid(format!("the prior's mean face cannot be aligned to the template: {e}")))
}

/// Registers `template` onto `scan` given the scan's landmarks in the
/// template's landmark order (NaN for missing ones; at least 3 present,
/// not collinear), without a shape prior.
pub fn register(
    template: &Template,
    scan: &TriMesh,
    scan_landmarks: &[Point3<f64>],
    options: &RegistrationOptions,
) -> Result<Registration, RegisterError> {
    register_with_prior(template, None, scan, scan_landmarks, options)
}

/// Like [`register`], starting the non-rigid fit from the instance of a
/// linear shape `prior` (on the template's topology) fitted to the scan.
pub fn register_with_prior(
    template: &Template,
    prior: Option<&ShapePrior>,
    scan: &TriMesh,
    scan_landmarks: &[Point3<f64>],
    options: &RegistrationOptions,
) -> Result<Registration, RegisterError> {
    register_with_progress(template, prior, scan, scan_landmarks, options, &mut |_| true)
}

/// Like [`register_with_prior`], reporting progress (fraction in [0, 1])
/// after each step; `progress` returning false cancels the registration
/// ([`RegisterError::Cancelled`]).
pub fn register_with_progress(
    template: &Template,
    prior: Option<&ShapePrior>,
    scan: &TriMesh,
    scan_landmarks: &[Point3<f64>],
    options: &RegistrationOptions,
    progress: &mut dyn FnMut(f64) -> bool,
) -> Result<Registration, RegisterError> {
    let schedule = options.schedule(prior.is_some());
    let total_steps = (schedule.stiffness.len() * schedule.iterations_per_stage + 3) as f64;
    let mut step = 0.0;
    let mut tick = |progress: &mut dyn FnMut(f64) -> bool| {
        step += 1.0;
        if progress((step / total_steps).min(1.0)) {
            Ok(())
        } else {
            Err(RegisterError::Cancelled)
        }
    };
    let t_start = Instant::now();
    let mut timings = Timings::default();
    scan.validate().map_err(RegisterError::Scan)?;
    template.mesh.validate().map_err(RegisterError::Template)?;
    if scan_landmarks.len() != template.landmarks.len() {
        return Err(RegisterError::LandmarkCount {
            template: template.landmarks.len(),
            scan: scan_landmarks.len(),
        });
    }
    options.validate()?;
    crate::rigid::check_configuration(scan_landmarks).map_err(RegisterError::ScanLandmarks)?;
    // 1. Similarity from the landmarks the template has.
    let src = template.landmark_points(&template.mesh.positions);
    let a = align_landmarks_robust(&src, scan_landmarks, true)?;
    let alignment = a.transform;
    let mut aligned = template.mesh.clone();
    aligned.positions.iter_mut().for_each(|p| *p = alignment.apply(p));
    // The start shape: the aligned template, or the fitted prior instance below.
    // The back-of-head shell and the neck plane hold to it. Fold-overs are
    // counted against the aligned template, the rest shape the user gave.
    let start = aligned.positions.clone();
    let rest_positions = start.clone();
    let edge = mean_edge_length(&aligned, &Edges::new(&aligned));
    let lm_aligned = template.landmark_points(&aligned.positions);
    let iod = {
        let scan_iod = crate::model::ict::inter_ocular_distance(scan_landmarks);
        if scan_iod.is_finite() {
            scan_iod
        } else {
            crate::model::ict::inter_ocular_distance(&lm_aligned)
        }
    };
    timings.alignment = t_start.elapsed().as_secs_f64();

    // 2. Cleaning.
    let t = Instant::now();
    let mut work_scan = match options
        .scan_resolution
        .and_then(|k| crate::mesh::resample::resample_to_edge(scan, k * edge))
    {
        Some(resampled) => TriMesh::new(resampled.positions, resampled.triangles),
        None => TriMesh::new(scan.positions.clone(), scan.triangles.clone()),
    };
    let scan_triangles_resampled = work_scan.triangle_count();
    // The aligned template's surface, for cleaning and for orienting the scan.
    let template_surface = SurfaceIndex::new(&aligned).map_err(RegisterError::Template)?;
    let removed = match options.clean_distance_iod {
        Some(k) if iod.is_finite() => clean_scan(&mut work_scan, &aligned, &template_surface, k * iod)?,
        _ => 0,
    };
    if work_scan.triangle_count() == 0 {
        return Err(RegisterError::NoOverlap);
    }
    let reoriented = orient_scan(&mut work_scan, &aligned, &template_surface)?;
    let scan_index = SurfaceIndex::new(&work_scan).map_err(RegisterError::Scan)?;
    timings.cleaning = t.elapsed().as_secs_f64();
    tick(progress)?;
    // Optional: start from the prior's best instance instead of the rigid template.
    let t = Instant::now();
    let mut start = start;
    if let Some(prior) = prior {
        if prior.mean.len() != aligned.vertex_count() {
            return Err(RegisterError::Invalid(format!(
                "the prior has {} vertices, the template {}",
                prior.mean.len(),
                aligned.vertex_count()
            )));
        }
        // The prior may live in another frame and unit than the template (a
        // model built from registered scans in mm): same topology, so all
        // vertices give the similarity between them.
        let prior_to_scan = alignment.then_after(&prior_frame(prior, &template.mesh.positions)?);
        let target = FitTarget {
            scan: &scan_index,
            landmarks: scan_landmarks,
            edge,
        };
        let fit = fit_prior(
            prior,
            &aligned.triangles,
            &template.landmarks,
            &target,
            &prior_to_scan,
            &PriorFitOptions::default(),
        );
        aligned.positions.clone_from(&fit.positions);
        start = fit.positions;
    }
    timings.prior = t.elapsed().as_secs_f64();
    tick(progress)?;

    // 3. Operators, fixed for the whole registration.
    let t = Instant::now();
    let (n, f) = (aligned.vertex_count(), aligned.triangle_count());
    let gradient = DeformationGradient::new(&aligned, NormalColumn::SqrtDoubleArea).map_err(RegisterError::Template)?;
    let d = deformation_smoothness(&aligned, &gradient);
    let dtd: CsMat<f64> = &d.transpose_view().to_csr() * &d;
    // The constraint geometry, from the aligned template.
    let neck_plane = if schedule.neck_plane && template.regions.neck_boundary.len() >= 3 {
        let pts: Vec<Point3<f64>> = template
            .regions
            .neck_boundary
            .iter()
            .map(|&v| start[v as usize])
            .collect();
        let c: Vector3<f64> = pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64;
        let cov: nalgebra::Matrix3<f64> = pts.iter().map(|p| (p.coords - c) * (p.coords - c).transpose()).sum();
        let e = nalgebra::SymmetricEigen::new(cov);
        let (k, _) = e
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|x, y| x.1.total_cmp(y.1))
            .unwrap();
        Some((Point3::from(c), e.eigenvectors.column(k).into_owned()))
    } else {
        None
    };
    // The mouth-boundary constraint acts on open mouths: with the lips
    // closed, the template's mouth hole lies behind the lips' contact line
    // and pulling it onto that line folds the lips.
    let mouth_open = scan_landmarks.len() > 66 && (scan_landmarks[62] - scan_landmarks[66]).norm() > 0.15 * iod;
    let mouth = if options.mouth_curve && mouth_open {
        mouth_curve_from_landmarks(scan_landmarks)
    } else {
        None
    };
    let mut is_back = vec![false; n];
    if options.back_shell {
        for &v in &template.regions.back {
            is_back[v as usize] = true;
        }
    }
    timings.setup = t.elapsed().as_secs_f64();

    // 4. Gauss-Newton over the stiffness schedule.
    let mut v = aligned.positions.clone();
    let mut solver: Option<SpdSolver> = None;
    let mut nicp = nicp::Nicp::new(&aligned, edge);
    let mut nicp_x = nicp::Nicp::identity(n);
    let mut log = Vec::new();
    let stages = schedule.stiffness.len();
    let mut current = aligned.clone();
    let mut previous: Option<Vec<correspondence::Correspondence>> = None;
    for (stage, &alpha) in schedule.stiffness.iter().enumerate() {
        let s = if stages > 1 {
            stage as f64 / (stages - 1) as f64
        } else {
            1.0
        };
        let lw = schedule.landmark_weight;
        let gamma = lw[0] * (lw[1] / lw[0]).powf(s);
        let limit = options.distance_limit[0] + (options.distance_limit[1] - options.distance_limit[0]) * s;
        let mut rules = options.rules.clone();
        rules.max_distance = Some(DistanceLimit::EdgeMultiple(limit));
        if schedule.robust_scale > 0.0 {
            rules.robust = Some(RobustWeight::GemanMcClure {
                scale: schedule.robust_scale * edge,
            });
        }
        // Per-vertex weights of the stage's factorisation (see below).
        let mut slot: Vec<f64> = Vec::new();
        let mut factorised_stage = false;
        for _ in 0..schedule.iterations_per_stage {
            let t = Instant::now();
            current.positions.clone_from(&v);
            let normals = vertex_normals(&current, NormalWeighting::Angle);
            let (corr, report) = correspondence::find_hinted(
                &v,
                &normals,
                &Target::Surface(&scan_index),
                &rules,
                edge,
                None,
                previous.as_deref(),
            );
            timings.correspondences += t.elapsed().as_secs_f64();
            if report.accepted == 0 && stage == 0 {
                return Err(RegisterError::AllCorrespondencesRejected {
                    no_target: report.no_target,
                    boundary: report.boundary,
                    normal: report.normal,
                    distance: report.distance,
                    crossing: report.crossing,
                });
            }
            // Weights and targets per vertex (data + landmarks + constraints).
            let mut w = vec![0.0; n];
            let mut target = vec![Vector3::zeros(); n];
            let add = |i: usize, weight: f64, p: &Point3<f64>, w: &mut Vec<f64>, target: &mut Vec<Vector3<f64>>| {
                w[i] += weight;
                target[i] += p.coords * weight;
            };
            for (i, c) in corr.iter().enumerate() {
                if c.status == Status::Accepted {
                    add(i, c.weight, &c.target, &mut w, &mut target);
                } else if is_back[i] {
                    add(i, options.constraint_weight, &start[i], &mut w, &mut target);
                }
            }
            for (l, &vtx) in template.landmarks.iter().enumerate() {
                let q = scan_landmarks[l];
                if vtx != u32::MAX && q.iter().all(|x| x.is_finite()) && a.inliers[l] {
                    add(vtx as usize, gamma, &q, &mut w, &mut target);
                }
            }
            if let Some((c, nrm)) = &neck_plane {
                for &i in &template.regions.neck_boundary {
                    let p = v[i as usize];
                    let q = p - nrm * (p - c).dot(nrm);
                    add(i as usize, options.constraint_weight, &q, &mut w, &mut target);
                }
            }
            if let Some(curve) = &mouth {
                let ml = &template.regions.mouth_loop;
                for (k, &i) in ml.iter().enumerate() {
                    let (prev, next) = (
                        v[ml[(k + ml.len() - 1) % ml.len()] as usize],
                        v[ml[(k + 1) % ml.len()] as usize],
                    );
                    let tangent = (next - prev).try_normalize(0.0).unwrap_or_else(Vector3::x);
                    if let Some(q) = curve_plane_point(curve, &v[i as usize], &tangent) {
                        if (q - v[i as usize]).norm() < limit * edge {
                            add(i as usize, options.constraint_weight, &q, &mut w, &mut target);
                        }
                    }
                }
            }
            // One factorisation per stage, with the weights of its first
            // iteration. Later iterations keep each vertex's total weight:
            // a larger new weight is capped, and what a smaller one leaves
            // goes to a fallback target (the start shape on the back of the
            // head, else the current position: a proximal term, zero at a
            // fixed point). Refactorising every iteration instead measured
            // 0.95 against 0.97 mm on the simulated suite for 1.6 against 1.2 s.
            if !factorised_stage {
                slot.clone_from(&w);
            } else {
                for i in 0..n {
                    if w[i] > slot[i] {
                        target[i] *= slot[i] / w[i];
                        w[i] = slot[i];
                    } else if slot[i] > w[i] {
                        let fallback = if is_back[i] { start[i] } else { v[i] };
                        add(i, slot[i] - w[i], &fallback, &mut w, &mut target);
                    }
                }
            }
            let new_v = match options.method {
                Method::Laplacian => {
                    // ñ: the current triangles' normal columns.
                    let cols: Vec<Vector3<f64>> = (0..f)
                        .map(|t| normal_column(&current.triangle_points(t), NormalColumn::SqrtDoubleArea))
                        .collect();
                    // A = α ē² DᵀD + diag([w + ε; β]); ε keeps A definite where nothing pins a vertex.
                    let eps = 1e-6 * alpha;
                    let mut diag = TriMat::new((n + f, n + f));
                    for i in 0..n {
                        diag.add_triplet(i, i, w[i] + eps);
                    }
                    for t in 0..f {
                        diag.add_triplet(n + t, n + t, options.normal_weight);
                    }
                    if !factorised_stage {
                        let diag: CsMat<f64> = diag.to_csr();
                        // The pattern (DᵀD plus a diagonal that is never zero) is fixed: one symbolic analysis.
                        let a_mat = &dtd.map(|x| x * alpha * edge * edge) + &diag;
                        let t = Instant::now();
                        match solver.as_mut() {
                            None => solver = Some(SpdSolver::new(&a_mat)?),
                            Some(s) => s.refactorise(&a_mat)?,
                        }
                        factorised_stage = true;
                        timings.factorisation += t.elapsed().as_secs_f64();
                    }
                    let t = Instant::now();
                    let mut rhs = vec![0.0; 3 * (n + f)];
                    for c in 0..3 {
                        let col = &mut rhs[c * (n + f)..(c + 1) * (n + f)];
                        for i in 0..n {
                            col[i] = target[i][c] + eps * v[i][c];
                        }
                        for t in 0..f {
                            col[n + t] = options.normal_weight * cols[t][c];
                        }
                    }
                    solver.as_ref().expect("factorised").solve_in_place(&mut rhs, 3);
                    timings.solves += t.elapsed().as_secs_f64();
                    (0..n)
                        .map(|i| Point3::new(rhs[i], rhs[(n + f) + i], rhs[2 * (n + f) + i]))
                        .collect::<Vec<_>>()
                }
                Method::Nicp => {
                    let t = Instant::now();
                    let new_v = nicp.step(
                        NICP_STIFFNESS_SCALE * alpha * edge * edge,
                        &w,
                        &target,
                        !factorised_stage,
                        &mut nicp_x,
                    )?;
                    factorised_stage = true;
                    timings.factorisation += t.elapsed().as_secs_f64();
                    new_v
                }
            };
            let mut max_move: f64 = 0.0;
            for (i, &p) in new_v.iter().enumerate() {
                if !p.iter().all(|x| x.is_finite()) {
                    return Err(RegisterError::Diverged { stage });
                }
                max_move = max_move.max((p - v[i]).norm());
                v[i] = p;
            }
            previous = Some(corr);
            log.push(IterationLog {
                stage,
                stiffness: alpha,
                accepted: report.accepted,
                mean_distance: report.mean_accepted_distance,
                max_move,
            });
            tick(progress)?;
            if max_move < 1e-3 * edge {
                break;
            }
        }
    }
    current.positions.clone_from(&v);
    // Final correspondences and distances on the result.
    let t = Instant::now();
    let normals = vertex_normals(&current, NormalWeighting::Angle);
    let mut final_rules = options.rules.clone();
    final_rules.max_distance = Some(DistanceLimit::EdgeMultiple(options.distance_limit[1]));
    let (corr, _) = correspondence::find_hinted(
        &v,
        &normals,
        &Target::Surface(&scan_index),
        &final_rules,
        edge,
        None,
        previous.as_deref(),
    );
    timings.correspondences += t.elapsed().as_secs_f64();
    let corresponded: Vec<bool> = corr.iter().map(|c| c.status == Status::Accepted).collect();
    let distances: Vec<f64> = scan_index
        .closest_points(&v, f64::INFINITY)
        .iter()
        .map(|h| h.map_or(f64::INFINITY, |h| h.distance))
        .collect();
    // Metrics.
    let lm_result = template.landmark_points(&v);
    let fp: Vec<f64> = lm_result
        .iter()
        .zip(scan_landmarks)
        .filter(|(p, q)| p.iter().chain(q.iter()).all(|x| x.is_finite()))
        .map(|(p, q)| (p - q).norm())
        .collect();
    let mut ps: Vec<f64> = distances
        .iter()
        .zip(&corresponded)
        .filter(|(_, c)| **c)
        .map(|(d, _)| *d)
        .collect();
    ps.sort_by(|x, y| x.total_cmp(y));
    let mean = |x: &[f64]| {
        if x.is_empty() {
            f64::NAN
        } else {
            x.iter().sum::<f64>() / x.len() as f64
        }
    };
    let rest = TriMesh::new(rest_positions, current.triangles.clone());
    let flipped = crate::mesh::geometry::face_normals(&current)
        .iter()
        .zip(&crate::mesh::geometry::face_normals(&rest))
        .filter(|(a, b)| *b != &Vector3::zeros() && a.dot(b) <= 0.0)
        .count();
    let metrics = Metrics {
        iod,
        feature_point_error: mean(&fp),
        feature_point_error_percent_iod: 100.0 * mean(&fp) / iod,
        point_to_surface_mean: mean(&ps),
        point_to_surface_median: ps.get(ps.len() / 2).copied().unwrap_or(f64::NAN),
        point_to_surface_percent_iod: 100.0 * mean(&ps) / iod,
        corresponded: ps.len(),
        flipped_triangles: flipped,
    };
    timings.total = t_start.elapsed().as_secs_f64();
    Ok(Registration {
        mesh: current,
        corresponded,
        distances,
        alignment,
        landmark_inliers: a.inliers,
        scan_vertices_removed: removed,
        scan_triangles_resampled,
        scan_triangles_reoriented: reoriented,
        metrics,
        log,
        timings,
    })
}
