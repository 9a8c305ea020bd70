//! Non-rigid registration of a face template onto a raw scan (Chu, Romdhani
//! and Chen, section 3). [`register`] runs the stages, one module each:
//!
//! 0. [`detect`]: without given landmarks, the face, its unit, pose and
//!    landmarks are found in the scan.
//! 1. [`align`]: a similarity from the landmarks, robust to wrong ones
//!    (the scan may be in mm, cm or m, in any pose).
//! 2. [`clean`]: the scan resampled when much denser than the template,
//!    parts far from the aligned template (shoulders, clothes, stray pieces)
//!    and small components dropped, its triangles consistently oriented.
//! 3. [`start`]: the start shape, the aligned template or a shape prior's
//!    instance fitted to the scan.
//! 4. [`constraints`] (each optional): the neck boundary held on the plane
//!    of the start shape's, the back of the head held to the start shape
//!    where the scan has no data, and the inner-lip boundary matched to the
//!    scan's mouth curve.
//! 5. [`fit`], method [`Method::Laplacian`]: per coordinate, the unknowns
//!    are the template vertices `v` and one auxiliary normal column `n̄` per
//!    triangle; the energy
//!    `α ē² ‖D [v; n̄]‖² + Σ wᵢ ‖vᵢ − cᵢ‖² + β ‖n̄ − ñ‖² + Σ γ ‖v_l − L_l‖² + constraints`
//!    is quadratic (eq. 7-10): `D` is the difference of deformation
//!    gradients across edges ([`crate::mesh::deformation`]), `cᵢ` the
//!    accepted closest points, `ñ` the normals of the previous iterate.
//!    Gauss-Newton iterations refresh `cᵢ` and `ñ` and solve; the stiffness
//!    `α` decreases stage by stage. The system is the same for x, y and z:
//!    one sparse Cholesky factor, three right-hand sides, the symbolic
//!    analysis done once per registration. [`Method::Nicp`] is Amberg's
//!    optimal-step NICP ([`nicp`]) on the same data terms.
//! 6. [`metrics`]: correspondences, distances and the paper's errors;
//!    [`colour`]: the scan's colour carried to the result.

pub mod align;
pub mod clean;
pub mod colour;
pub mod constraints;
pub mod detect;
pub mod fit;
mod lips;
pub mod metrics;
pub mod nicp;
pub mod options;
pub mod start;
pub mod template;

pub use constraints::mouth_curve_from_landmarks;
pub use detect::{Detection, DetectionOptions};
pub use options::{Method, RegistrationOptions, Schedule};
pub use template::{Regions, Template, TemplateError};

use crate::linalg::SolveError;
use crate::mesh::deformation::SmoothnessGram;
use crate::mesh::{MeshError, TriMesh};
use crate::model::prior::ShapePrior;
use crate::rigid::{RigidError, Similarity};
use nalgebra::Point3;
use serde::Serialize;
use std::time::Instant;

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
    /// Finding the landmarks (0 when they were given).
    pub detection: f64,
    pub alignment: f64,
    pub cleaning: f64,
    /// Fitting the shape prior (0 without one, and about 0 after a
    /// detection, whose fit is the start: see `detection`); with two or
    /// more threads its scan-independent basis is built during the
    /// cleaning, not here.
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
    /// Template topology, scan frame and units; with vertex colours when
    /// the scan has colours (or an OBJ texture): the scan's colour at the
    /// corresponded vertices, filled from their neighbours elsewhere
    /// ([`colour::transfer`]).
    pub mesh: TriMesh,
    /// `v_corresp`: vertices with a valid correspondence at the end (section 5.2).
    pub corresponded: Vec<bool>,
    /// Per vertex, the distance to the scan surface (scan units).
    pub distances: Vec<f64>,
    /// The similarity that took the template onto the scan.
    pub alignment: Similarity,
    pub landmark_inliers: Vec<bool>,
    /// The factor the prior fit put on the landmark weights (below 1 when
    /// the landmarks sat farther from the fitted face than annotation noise
    /// explains; see [`crate::model::prior::PriorFitOptions::landmark_noise_iod`]).
    pub landmark_trust: f64,
    /// The scan landmarks the registration used (given or detected).
    pub landmarks: Vec<Point3<f64>>,
    /// How the landmarks were found, when they were not given.
    pub detection: Option<Detection>,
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

/// Where the scan's landmarks come from.
#[derive(Clone, Copy, Debug)]
pub enum ScanLandmarks<'a> {
    /// Given, in the template's landmark order, in the scan's frame and
    /// units (NaN for missing ones; at least 3 present, not collinear).
    Given(&'a [Point3<f64>]),
    /// Found in the scan (any frame, orientation and unit) by
    /// [`detect::detect_landmarks`] with these options. With a prior, the
    /// detection's fitted face ([`Detection::face`]) is the start shape.
    Detected(&'a DetectionOptions),
}

/// Everything a registration reads: [`RegistrationInput::new`] takes what
/// is required, the `with_*` methods the rest.
pub struct RegistrationInput<'a> {
    pub template: &'a Template,
    /// A linear shape prior on the template's topology (any frame and unit):
    /// the fit starts from its instance fitted to the scan.
    pub prior: Option<&'a ShapePrior>,
    pub scan: &'a TriMesh,
    pub landmarks: ScanLandmarks<'a>,
    pub options: RegistrationOptions,
    /// Called with the fraction done (in [0, 1]) after each step; returning
    /// false cancels the registration ([`RegisterError::Cancelled`]).
    pub progress: Option<&'a mut dyn FnMut(f64) -> bool>,
}

impl<'a> RegistrationInput<'a> {
    /// `template` onto `scan`, without a prior, with the default options.
    pub fn new(template: &'a Template, scan: &'a TriMesh, landmarks: ScanLandmarks<'a>) -> Self {
        RegistrationInput {
            template,
            prior: None,
            scan,
            landmarks,
            options: RegistrationOptions::default(),
            progress: None,
        }
    }

    pub fn with_prior(self, prior: Option<&'a ShapePrior>) -> Self {
        RegistrationInput { prior, ..self }
    }

    pub fn with_options(self, options: RegistrationOptions) -> Self {
        RegistrationInput { options, ..self }
    }

    pub fn with_progress(self, progress: &'a mut dyn FnMut(f64) -> bool) -> Self {
        RegistrationInput {
            progress: Some(progress),
            ..self
        }
    }
}

/// Registers the template onto the scan: landmarks (detected when not
/// given), alignment, scan preparation, start shape, constraints, the
/// non-rigid fit and its metrics, each a function of its own module.
///
/// ```no_run
/// use morphface::model::prior::ShapePrior;
/// use morphface::register::{DetectionOptions, RegistrationInput, ScanLandmarks, Template, register};
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let template = Template::default_ict()?;
/// let prior = ShapePrior::default_ict()?;
/// let scan = morphface::io::read_mesh("scan.ply")?;
/// // No landmarks: the face, its unit and pose are found in the scan.
/// let detect = DetectionOptions::default();
/// let input = RegistrationInput::new(&template, &scan, ScanLandmarks::Detected(&detect)).with_prior(Some(&prior));
/// let r = register(input)?;
/// println!("{} vertices corresponded, {:.2} % IOD", r.metrics.corresponded, r.metrics.point_to_surface_percent_iod);
/// # Ok(())
/// # }
/// ```
pub fn register(input: RegistrationInput) -> Result<Registration, RegisterError> {
    let RegistrationInput {
        template,
        prior,
        scan,
        landmarks,
        options,
        progress,
    } = input;
    let mut no_progress = |_: f64| true;
    let progress = progress.unwrap_or(&mut no_progress);
    let schedule = options.schedule(prior);
    let detecting = matches!(landmarks, ScanLandmarks::Detected(_));
    let total_steps = (schedule.stiffness.len() * schedule.iterations_per_stage + 3 + detecting as usize) as f64;
    let mut step = 0.0;
    let mut tick = || {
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
    options.validate()?;
    let detection = match landmarks {
        ScanLandmarks::Given(_) => None,
        ScanLandmarks::Detected(o) => {
            let d = detect::detect_landmarks(template, prior, scan, o)?;
            timings.detection = d.seconds;
            tick()?;
            Some(d)
        }
    };
    let landmark_weight = match landmarks {
        ScanLandmarks::Given(_) => 1.0,
        ScanLandmarks::Detected(o) => o.landmark_weight,
    };
    let scan_landmarks: &[Point3<f64>] = match (&landmarks, &detection) {
        (ScanLandmarks::Given(l), _) => l,
        (ScanLandmarks::Detected(_), Some(d)) => &d.fitted_landmarks,
        (ScanLandmarks::Detected(_), None) => unreachable!("detected above"),
    };

    let t = Instant::now();
    let aligned = align::align(template, scan_landmarks)?;
    timings.alignment = t.elapsed().as_secs_f64();

    // A detection with a prior has fitted it already, to the whole scan from
    // its pose: that face is the start. Fitting the prior again, to the
    // landmarks read off that face and the cleaned scan, took 0.25 s and
    // measured worse (facebench without landmarks: dev 1.182 against 1.140
    // mm, its seeds + 7000 1.234 against 1.180; docs/tuning.md).
    let detected_face = detection.as_ref().filter(|d| d.prior_fitted).map(|d| &d.face);
    // Two preparations depend on the template (and which landmarks the scan
    // has) alone: the sparse system's analysis and the prior fit's basis
    // (together about 0.1-0.15 s). Each runs on a thread of its own while
    // the scan is cleaned, the analysis also during the prior fit. Not when
    // the library was limited to one thread: the stages then make them.
    let concurrent = crate::parallel::thread_count() > 1;
    // The prior to fit here: none after a detection that fitted it.
    let prior_to_fit = prior.filter(|_| detected_face.is_none());
    let plan_start = || {
        prior_to_fit
            .map(|p| start::StartPlan::new(template, p, scan_landmarks, landmark_weight))
            .transpose()
    };
    let (prepared, start, analysed) = std::thread::scope(|scope| {
        let analysis = (concurrent && options.method == Method::Laplacian).then(|| {
            // Unwinding stops in the thread: without an analysis the fit makes its own.
            scope.spawn(|| {
                std::panic::catch_unwind(|| fit::SystemPlan::new(&aligned.mesh).ok())
                    .ok()
                    .flatten()
            })
        });
        let plan = (concurrent && prior_to_fit.is_some()).then(|| scope.spawn(plan_start));
        let t = Instant::now();
        let prepared = clean::prepare_scan(scan, &aligned, &options)?;
        timings.cleaning = t.elapsed().as_secs_f64();
        tick()?;
        let t = Instant::now();
        // A panic in the thread goes on in this one, as if the plan were made here.
        let plan = match plan {
            Some(h) => h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))?,
            None => plan_start()?,
        };
        let start = match (detected_face, &plan) {
            (Some(face), _) => start::StartShape {
                positions: face.clone(),
                landmark_trust: 1.0,
            },
            (None, Some(plan)) => plan.fit(&aligned, &prepared.surface, scan_landmarks),
            (None, None) => start::start_shape(
                template,
                None,
                &aligned,
                &prepared.surface,
                scan_landmarks,
                landmark_weight,
            )?,
        };
        timings.prior = t.elapsed().as_secs_f64();
        tick()?;
        let analysed = analysis.and_then(|h| h.join().ok()).flatten();
        Ok::<_, RegisterError>((prepared, start, analysed))
    })?;
    let start::StartShape {
        positions: start,
        landmark_trust,
    } = start;

    let t = Instant::now();
    let start_mesh = TriMesh::new(start.clone(), aligned.mesh.triangles.clone());
    let (gram, analysed) = match analysed {
        Some(plan) => (plan.gram, plan.solver),
        None => (
            SmoothnessGram::new(&aligned.mesh).map_err(RegisterError::Template)?,
            None,
        ),
    };
    let smoothness = fit::Smoothness::new(&gram, &start_mesh)?;
    let constraints = constraints::Constraints::new(template, &start, scan_landmarks, aligned.iod, &options, schedule);
    timings.setup = t.elapsed().as_secs_f64();

    let problem = fit::FitProblem {
        template,
        scan: &prepared.surface,
        scan_landmarks,
        inliers: &aligned.inliers,
        start: &start,
        // The non-rigid fit weighs detected landmarks the same way.
        landmark_trust: landmark_trust * landmark_weight,
        edge: aligned.edge,
        constraints: &constraints,
        options: &options,
        schedule,
    };
    let fitted = fit::fit(&problem, &start_mesh, &smoothness, analysed, &mut timings, &mut tick)?;
    let mut mesh = TriMesh::new(fitted.positions, start_mesh.triangles);

    let t = Instant::now();
    let measured = metrics::measure(
        &metrics::MeasureInput {
            template,
            scan: &prepared.surface,
            scan_landmarks,
            rest: &aligned.mesh.positions,
            previous: fitted.correspondences.as_deref(),
            edge: aligned.edge,
            iod: aligned.iod,
            options: &options,
        },
        &mesh,
    );
    mesh.colors = colour::transfer(
        &mesh,
        &prepared.surface.mesh().triangles,
        prepared.colours.as_deref(),
        &measured.closest,
        &measured.corresponded,
    );
    timings.correspondences += t.elapsed().as_secs_f64();
    timings.total = t_start.elapsed().as_secs_f64();
    let landmarks = scan_landmarks.to_vec();
    Ok(Registration {
        mesh,
        corresponded: measured.corresponded,
        distances: measured.distances,
        alignment: aligned.transform,
        landmark_inliers: aligned.inliers,
        landmark_trust,
        landmarks,
        detection,
        scan_vertices_removed: prepared.vertices_removed,
        scan_triangles_resampled: prepared.triangles_resampled,
        scan_triangles_reoriented: prepared.triangles_reoriented,
        metrics: measured.metrics,
        log: fitted.log,
        timings,
    })
}
