//! The registration behind `register`, `denoise` and `batch`, and the
//! `--prior auto|none|FILE` choice that `landmarks` shares.

use super::{Result, load_scan, read_scan_landmarks};
use morphface::io::{self, WriteOptions};
use morphface::mesh::repair::RepairOptions;
use serde::Serialize;
use std::path::Path;

/// The shape prior `--prior` names for `template` (see `register --help`).
pub(crate) fn load_prior(
    which: &str,
    template: &morphface::register::Template,
) -> Result<Option<morphface::model::prior::ShapePrior>> {
    use morphface::model::prior::ShapePrior;
    match which {
        "none" => Ok(None),
        "auto" => ShapePrior::auto_for(&template.mesh).map_err(|e| e.to_string()),
        path => {
            let prior = ShapePrior::load_any(path).map_err(|e| format!("prior {path}: {e}"))?;
            if prior.mean.len() != template.mesh.vertex_count() {
                return Err(format!(
                    "prior {path}: {} vertices, the template has {} (a prior must have the template's topology)",
                    prior.mean.len(),
                    template.mesh.vertex_count()
                ));
            }
            Ok(Some(prior))
        }
    }
}

/// The prior [`load_prior`] names, and the scan at `scan_path` read and
/// repaired. Side by side: the built-in prior's decompression and the
/// scan's reading and repair are each about a tenth of a second on one
/// core. Errors come in the order they did one after the other (the
/// prior's first).
pub(crate) fn load_prior_and_scan(
    which: &str,
    template: &morphface::register::Template,
    scan_path: &Path,
    quiet: bool,
) -> Result<(
    Option<morphface::model::prior::ShapePrior>,
    morphface::mesh::TriMesh,
    morphface::mesh::repair::RepairReport,
)> {
    let (prior, scan) = std::thread::scope(|scope| {
        let prior = scope.spawn(|| load_prior(which, template));
        let scan = load_scan(scan_path, quiet).and_then(|mut scan| {
            let repair =
                morphface::mesh::repair::repair(&mut scan, &RepairOptions::default()).map_err(|e| e.to_string())?;
            Ok((scan, repair))
        });
        (prior.join().unwrap_or_else(|e| std::panic::resume_unwind(e)), scan)
    });
    let prior = prior?;
    let (scan, repair) = scan?;
    Ok((prior, scan, repair))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn register(
    scan_path: &Path,
    scan_landmarks: Option<&Path>,
    out: &Path,
    template: Option<&Path>,
    template_landmarks: Option<&Path>,
    report: Option<&Path>,
    corresponded: Option<&Path>,
    prior: &str,
    method: &str,
    scan_resolution: Option<&str>,
    output: Output,
) -> Result<()> {
    use morphface::register::{
        DetectionOptions, Method, RegisterError, RegistrationInput, RegistrationOptions, ScanLandmarks, Template,
    };
    let scan_resolution = match scan_resolution {
        None => RegistrationOptions::default().scan_resolution,
        Some("none") => None,
        Some(text) => match text.parse::<f64>() {
            Ok(k) if k.is_finite() && k > 0.0 => Some(k),
            _ => {
                return Err(format!(
                    "--scan-resolution must be a positive number of template edges or `none`, got '{text}'"
                ));
            }
        },
    };
    let method = match method {
        "laplacian" => Method::Laplacian,
        "nicp" => Method::Nicp,
        m => return Err(format!("unknown method '{m}' (laplacian, nicp)")),
    };
    let template = match (template, template_landmarks) {
        (Some(m), Some(l)) => Template::from_files(m, l).map_err(|e| format!("template: {e}"))?,
        _ => Template::default_ict().map_err(|e| e.to_string())?,
    };
    let (prior, scan, repair) = load_prior_and_scan(prior, &template, scan_path, matches!(output, Output::Quiet))?;
    let given = match scan_landmarks {
        Some(path) => Some(read_scan_landmarks(path, template.landmarks.len())?),
        None => None,
    };
    let detection_options = DetectionOptions::default();
    let landmarks = match &given {
        Some(points) => ScanLandmarks::Given(points),
        None => ScanLandmarks::Detected(&detection_options),
    };
    let options = RegistrationOptions {
        method,
        scan_resolution,
        ..Default::default()
    };
    let schedule = if options.schedule(prior.as_ref()) == &options.with_prior {
        "with_prior"
    } else {
        "without_prior"
    };
    let input = RegistrationInput::new(&template, &scan, landmarks)
        .with_prior(prior.as_ref())
        .with_options(options);
    let r = morphface::register::register(input).map_err(|e| match e {
        e @ (RegisterError::NoFace { .. } | RegisterError::SeveralFaces { .. }) if given.is_none() => {
            format!("landmark detection failed: {e}")
        }
        e => format!("registration failed: {e}"),
    })?;
    if let Some(d) = &r.detection {
        warn_if_uncertain(d, scan_path);
    }
    io::write_mesh(out, &r.mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
    if let Some(path) = corresponded {
        let text: String = r
            .corresponded
            .iter()
            .enumerate()
            .filter(|(_, c)| **c)
            .map(|(i, _)| format!("{i}\n"))
            .collect();
        io::write_atomically(path, |w| w.write_all(text.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    #[derive(Serialize)]
    struct Report<'a> {
        scan: String,
        scan_repair: &'a morphface::mesh::repair::RepairReport,
        scan_vertices_removed_as_non_face: usize,
        scan_triangles_resampled: usize,
        scan_triangles_reoriented: usize,
        landmark_inliers: usize,
        /// Below 1: the landmarks were weighted down as noisier than annotations usually are.
        landmark_trust: f64,
        landmarks_given: usize,
        corresponded_vertices: usize,
        template_vertices: usize,
        metrics: &'a morphface::register::Metrics,
        timings: &'a morphface::register::Timings,
        iterations: &'a [morphface::register::IterationLog],
        used_prior: bool,
        /// The stage schedule that followed: `with_prior` after the fit of a
        /// prior of enough modes, else `without_prior` (the plain method's).
        schedule: &'static str,
        /// `given` (the scan's landmark file) or `detected` (see `detection`).
        landmarks: &'static str,
        detection: Option<&'a morphface::register::detect::Detection>,
    }
    let rep = Report {
        scan: scan_path.display().to_string(),
        scan_repair: &repair,
        scan_vertices_removed_as_non_face: r.scan_vertices_removed,
        scan_triangles_resampled: r.scan_triangles_resampled,
        scan_triangles_reoriented: r.scan_triangles_reoriented,
        landmark_inliers: r.landmark_inliers.iter().filter(|x| **x).count(),
        landmark_trust: r.landmark_trust,
        landmarks_given: r.landmarks.iter().filter(|p| p.iter().all(|x| x.is_finite())).count(),
        corresponded_vertices: r.metrics.corresponded,
        template_vertices: r.mesh.vertex_count(),
        metrics: &r.metrics,
        timings: &r.timings,
        iterations: &r.log,
        used_prior: prior.is_some(),
        schedule,
        landmarks: if r.detection.is_some() { "detected" } else { "given" },
        detection: r.detection.as_ref(),
    };
    let json = serde_json::to_string_pretty(&rep).map_err(|e| e.to_string())?;
    if let Some(path) = report {
        io::write_atomically(path, |w| w.write_all(json.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    match output {
        Output::Quiet => return Ok(()),
        Output::Json => println!("{json}"),
        Output::Normal => {}
    }
    eprintln!(
        "registered {} -> {}: {} corresponded vertices, feature-point error {:.3} ({:.2} % IOD), point-to-surface mean {:.4} ({:.2} % IOD), {:.2} s",
        scan_path.display(),
        out.display(),
        r.metrics.corresponded,
        r.metrics.feature_point_error,
        r.metrics.feature_point_error_percent_iod,
        r.metrics.point_to_surface_mean,
        r.metrics.point_to_surface_percent_iod,
        r.timings.total
    );
    Ok(())
}

/// What a command prints besides its files.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Output {
    /// A one-line summary on stderr.
    Normal,
    /// Also the report as JSON on stdout.
    Json,
    /// Nothing (batch workers).
    Quiet,
}

/// A warning on standard error when a detection found too little of a face
/// for its pose and landmarks to be more than a guess.
pub(crate) fn warn_if_uncertain(d: &morphface::register::detect::Detection, scan: &std::path::Path) {
    if d.uncertain {
        let why = if d.ambiguous_pose {
            format!(
                ", and a second pose fits it nearly as well (score {:.3} against {:.3})",
                d.runner_up_score, d.score
            )
        } else {
            String::new()
        };
        eprintln!(
            "warning: {} shows {:.0} % of the face (a scan of the back or top of a head?){why}: its pose and \
             landmarks are guesses; annotated landmarks would pin them",
            scan.display(),
            100.0 * d.face_coverage
        );
    }
}
