//! `morphface landmarks`.

use crate::registration::{load_prior_and_scan, warn_if_uncertain};
use crate::{Result, read_scan_landmarks};
use morphface::io;
use serde::Serialize;
use std::path::{Path, PathBuf};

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
    let checked = check
        .map(|path| read_scan_landmarks(path, template.landmarks.len()))
        .transpose()?;
    let (prior, scan, _) = load_prior_and_scan(prior, &template, scan_path, false)?;
    let d = detect_landmarks(&template, prior.as_ref(), &scan, &DetectionOptions::default())
        .map_err(|e| format!("landmark detection failed: {e}"))?;
    warn_if_uncertain(&d, scan_path);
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
