//! `morphface align`.

use crate::{Result, load_scan, read_scan_landmarks};
use morphface::io::{self, WriteOptions};
use serde::Serialize;
use std::path::{Path, PathBuf};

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

fn align_command(scan_path: &Path, landmarks_path: &Path, out: &Path, json: bool) -> Result<()> {
    let template = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
    let mut scan = load_scan(scan_path, false)?;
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
