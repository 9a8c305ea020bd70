//! Registration of scans: the template onto a scan, landmark detection, rigid alignment, and the shape prior file.

use super::{Result, emit, load, read_scan_landmarks};
use morphface::io::{self, WriteOptions};
use morphface::mesh::repair::RepairOptions;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// `morphface register`.
#[derive(clap::Args)]
pub(crate) struct RegisterArgs {
    #[arg(long)]
    scan: PathBuf,
    /// Without it, the face, its units, pose and landmarks are found in
    /// the scan itself (see `morphface landmarks`).
    #[arg(long)]
    scan_landmarks: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, requires = "template_landmarks")]
    template: Option<PathBuf>,
    #[arg(long)]
    template_landmarks: Option<PathBuf>,
    /// Write the metrics, v_corresp count and timings as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Also write the indices of the corresponded vertices (v_corresp), one per line.
    #[arg(long)]
    corresponded: Option<PathBuf>,
    /// Shape prior the fit starts from: `auto` (the built-in ICT prior
    /// when the template has the ICT topology, else none), `none` (the
    /// plain method: the landmark-aligned template), or a file: a prior
    /// from make-prior, a model from build-model (.npz) or a BFM 2017 /
    /// statismo .h5, on the template's topology.
    #[arg(long, default_value = "auto")]
    prior: String,
    /// laplacian (the paper's, default) or nicp (Amberg's optimal-step NICP).
    #[arg(long, default_value = "laplacian")]
    method: String,
    /// Scans much denser than this mean edge length, in mean template
    /// edges, are resampled to it first, so that the cost stops growing
    /// with the scan (default: the library's, 0.6); `none` fits every
    /// scan triangle.
    #[arg(long)]
    scan_resolution: Option<String>,
}

impl RegisterArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let RegisterArgs {
            scan,
            scan_landmarks,
            out,
            template,
            template_landmarks,
            report,
            corresponded,
            prior,
            method,
            scan_resolution,
        } = self;
        register(
            &scan,
            scan_landmarks.as_deref(),
            &out,
            template.as_deref(),
            template_landmarks.as_deref(),
            report.as_deref(),
            corresponded.as_deref(),
            &prior,
            &method,
            scan_resolution.as_deref(),
            if json { Output::Json } else { Output::Normal },
        )
    }
}

/// `morphface denoise`.
#[derive(clap::Args)]
pub(crate) struct DenoiseArgs {
    #[arg(long)]
    scan: PathBuf,
    #[arg(long)]
    scan_landmarks: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    report: Option<PathBuf>,
}

impl DenoiseArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let DenoiseArgs {
            scan,
            scan_landmarks,
            out,
            report,
        } = self;
        register(
            &scan,
            Some(&scan_landmarks),
            &out,
            None,
            None,
            report.as_deref(),
            None,
            "auto",
            "laplacian",
            None,
            if json { Output::Json } else { Output::Normal },
        )
    }
}

/// `morphface align`.
#[derive(clap::Args)]
pub(crate) struct AlignArgs {
    #[arg(long)]
    scan: PathBuf,
    #[arg(long)]
    scan_landmarks: PathBuf,
    #[arg(long)]
    out: PathBuf,
}

impl AlignArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let AlignArgs {
            scan,
            scan_landmarks,
            out,
        } = self;
        align_command(&scan, &scan_landmarks, &out, json)
    }
}

/// `morphface landmarks`.
#[derive(clap::Args)]
pub(crate) struct LandmarksArgs {
    #[arg(long)]
    scan: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// The shape prior fitted to find the landmarks: `auto`, `none` or a file, as for `register`.
    #[arg(long, default_value = "auto")]
    prior: String,
    /// Landmarks to check against the detected ones.
    #[arg(long)]
    check: Option<PathBuf>,
    /// Distance beyond which a checked landmark is flagged, in the
    /// scan's units (default: a tenth of the detected inter-ocular distance).
    #[arg(long)]
    check_distance: Option<f64>,
}

impl LandmarksArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let LandmarksArgs {
            scan,
            out,
            prior,
            check,
            check_distance,
        } = self;
        landmarks_command(&scan, &out, &prior, check.as_deref(), check_distance, json)
    }
}

/// `morphface make-prior`.
#[derive(clap::Args)]
pub(crate) struct MakePriorArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long, default_value_t = 100)]
    identity_modes: usize,
    #[arg(long)]
    out: PathBuf,
    /// Write the expression shapes to this second archive instead of --out.
    #[arg(long)]
    expression_out: Option<PathBuf>,
    /// Finest quantisation step of the identity modes, in the model's units (0: full 16-bit resolution).
    #[arg(long, default_value_t = 0.0)]
    min_step: f32,
}

impl MakePriorArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let MakePriorArgs {
            model,
            identity_modes,
            out,
            expression_out,
            min_step,
        } = self;
        emit(
            json,
            morphface::model::ict::IctModel::load(&model)
                .and_then(|m| {
                    morphface::model::prior::ShapePrior::from_ict(&m, identity_modes).save_parts(
                        &out,
                        expression_out.as_deref(),
                        min_step,
                    )
                })
                .map(|()| serde_json::json!({"out": out, "expression_out": expression_out, "identity_modes": identity_modes}))
                .map_err(|e| e.to_string()),
        )
    }
}

/// The shape prior `--prior` names for `template` (see `register --help`).
fn load_prior(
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
    let prior = load_prior(prior, &template)?;
    let mut scan = load(scan_path)?;
    let repair = morphface::mesh::repair::repair(&mut scan, &RepairOptions::default()).map_err(|e| e.to_string())?;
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
    let input = RegistrationInput::new(&template, &scan, landmarks)
        .with_prior(prior.as_ref())
        .with_options(options);
    let r = morphface::register::register(input).map_err(|e| match e {
        e @ (RegisterError::NoFace { .. } | RegisterError::SeveralFaces { .. }) if given.is_none() => {
            format!("landmark detection failed: {e}")
        }
        e => format!("registration failed: {e}"),
    })?;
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
        landmarks_given: usize,
        corresponded_vertices: usize,
        template_vertices: usize,
        metrics: &'a morphface::register::Metrics,
        timings: &'a morphface::register::Timings,
        iterations: &'a [morphface::register::IterationLog],
        used_prior: bool,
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
        landmarks_given: r.landmarks.iter().filter(|p| p.iter().all(|x| x.is_finite())).count(),
        corresponded_vertices: r.metrics.corresponded,
        template_vertices: r.mesh.vertex_count(),
        metrics: &r.metrics,
        timings: &r.timings,
        iterations: &r.log,
        used_prior: prior.is_some(),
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

fn landmarks_command(
    scan_path: &Path,
    out: &Path,
    prior: &str,
    check: Option<&Path>,
    check_distance: Option<f64>,
    json: bool,
) -> Result<()> {
    use morphface::register::detect::{DetectionOptions, detect_landmarks};
    if let Some(d) = check_distance {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!("--check-distance must be a positive distance, got {d}"));
        }
    }
    let template = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
    let prior = load_prior(prior, &template)?;
    let checked = check
        .map(|path| read_scan_landmarks(path, template.landmarks.len()))
        .transpose()?;
    let mut scan = load(scan_path)?;
    morphface::mesh::repair::repair(&mut scan, &RepairOptions::default()).map_err(|e| e.to_string())?;
    let d = detect_landmarks(&template, prior.as_ref(), &scan, &DetectionOptions::default())
        .map_err(|e| format!("landmark detection failed: {e}"))?;
    io::landmarks::write_landmarks_text(out, &d.landmarks).map_err(|e| e.to_string())?;
    let iod = morphface::face::inter_ocular_distance(&d.fitted_landmarks);
    // Each checked landmark's distance to the detected one (None where either is missing).
    let distances: Vec<Option<f64>> = checked
        .iter()
        .flat_map(|c| c.iter().zip(&d.landmarks))
        .map(|(p, q)| {
            let e = (p - q).norm();
            e.is_finite().then_some(e)
        })
        .collect();
    let limit = check_distance.unwrap_or(0.1 * iod);
    let flagged: Vec<usize> = (0..distances.len())
        .filter(|&i| distances[i].is_some_and(|e| e > limit))
        .collect();
    #[derive(Serialize)]
    struct LandmarksReport<'a> {
        scan: String,
        landmarks_shown: usize,
        inter_ocular_distance: f64,
        detection: &'a morphface::register::detect::Detection,
        #[serde(skip_serializing_if = "Option::is_none")]
        check: Option<CheckReport<'a>>,
    }
    #[derive(Serialize)]
    struct CheckReport<'a> {
        limit: f64,
        distances: &'a [Option<f64>],
        flagged: &'a [usize],
    }
    let report = LandmarksReport {
        scan: scan_path.display().to_string(),
        landmarks_shown: d.landmarks.iter().filter(|p| p.x.is_finite()).count(),
        inter_ocular_distance: iod,
        detection: &d,
        check: checked.as_ref().map(|_| CheckReport {
            limit,
            distances: &distances,
            flagged: &flagged,
        }),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    }
    eprintln!(
        "found the face in {} (score {:.2}, runner-up {:.2}, scale {:.4} scan units per cm): {} of {} landmarks shown -> {}{}",
        scan_path.display(),
        d.score,
        d.runner_up_score,
        d.scale,
        report.landmarks_shown,
        d.landmarks.len(),
        out.display(),
        if checked.is_some() {
            format!(
                "; {} checked landmarks farther than {limit:.4}: {flagged:?}",
                flagged.len()
            )
        } else {
            String::new()
        }
    );
    Ok(())
}

fn align_command(scan_path: &Path, landmarks_path: &Path, out: &Path, json: bool) -> Result<()> {
    let template = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
    let mut scan = load(scan_path)?;
    let points = read_scan_landmarks(landmarks_path, template.landmarks.len())?;
    let template_points = template.landmark_points(&template.mesh.positions);
    let a = morphface::rigid::align_landmarks_robust(&points, &template_points, true)
        .map_err(|e| format!("alignment failed: {e}"))?;
    scan.positions.iter_mut().for_each(|p| *p = a.transform.apply(p));
    io::write_mesh(out, &scan, WriteOptions::default()).map_err(|e| e.to_string())?;
    let moved: Vec<_> = points.iter().map(|p| a.transform.apply(p)).collect();
    io::landmarks::write_landmarks_text(out.with_extension("landmarks.txt"), &moved).map_err(|e| e.to_string())?;
    let m = a.transform.to_matrix();
    #[derive(Serialize)]
    struct AlignReport {
        scale: f64,
        matrix: [[f64; 4]; 4],
        inlier_rms: f64,
        flagged_landmarks: Vec<usize>,
    }
    let report = AlignReport {
        scale: a.transform.scale,
        matrix: [0, 1, 2, 3].map(|i| [0, 1, 2, 3].map(|j| m[(i, j)])),
        inlier_rms: a.inlier_rms,
        flagged_landmarks: (0..a.inliers.len())
            .filter(|&i| !a.inliers[i] && points[i].iter().all(|x| x.is_finite()))
            .collect(),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    }
    eprintln!(
        "aligned {} into the template's frame (scale {:.5}: scan units to centimetres), landmark RMS {:.3} cm, {} flagged -> {}",
        scan_path.display(),
        report.scale,
        report.inlier_rms,
        report.flagged_landmarks.len(),
        out.display()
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
