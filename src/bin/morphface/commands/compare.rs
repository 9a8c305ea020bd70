//! `morphface compare`.

use crate::plot::parse_range;
use crate::{Result, load};
use morphface::io::{self, WriteOptions};
use std::path::{Path, PathBuf};

/// `morphface compare`.
#[derive(clap::Args)]
pub(crate) struct CompareArgs {
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    reference: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Distance to the reference surface even when the topologies match.
    #[arg(long)]
    surface: bool,
    /// Multiply the distances (e.g. 1000 for metres to millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// Also write the mesh coloured by its distances (PLY vertex colours, for MeshLab).
    #[arg(long)]
    coloured: Option<PathBuf>,
    /// Colour range `LOW,HIGH` of --coloured (default: 0 to the 95th percentile).
    #[arg(long)]
    range: Option<String>,
}

impl CompareArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let CompareArgs {
            mesh,
            reference,
            out,
            surface,
            scale,
            coloured,
            range,
        } = self;
        compare(
            &mesh,
            &reference,
            &out,
            surface,
            scale,
            coloured.as_deref(),
            range.as_deref(),
            json,
        )
    }
}

#[allow(clippy::too_many_arguments)] // one argument per CLI flag
fn compare(
    mesh: &Path,
    reference: &Path,
    out: &Path,
    surface: bool,
    scale: f64,
    coloured: Option<&Path>,
    range: Option<&str>,
    json: bool,
) -> Result<()> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("--scale must be positive, got {scale}"));
    }
    let m = load(mesh)?;
    let r = load(reference)?;
    let distances: Vec<f64> = if !surface && m.vertex_count() == r.vertex_count() {
        m.positions
            .iter()
            .zip(&r.positions)
            .map(|(a, b)| scale * (a - b).norm())
            .collect()
    } else {
        let index = morphface::spatial::SurfaceIndex::new(&r).map_err(|e| format!("{}: {e}", reference.display()))?;
        index
            .closest_points(&m.positions, f64::INFINITY)
            .into_iter()
            .map(|h| h.map_or(f64::NAN, |h| scale * h.distance))
            .collect()
    };
    let text: String = distances.iter().map(|d| format!("{d}\n")).collect();
    io::write_atomically(out, |w| w.write_all(text.as_bytes()).map_err(io::IoError::stream))
        .map_err(|e| e.to_string())?;
    let mut sorted: Vec<f64> = distances.iter().copied().filter(|d| d.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len().max(1);
    if let Some(path) = coloured {
        let [lo, hi] = match range {
            Some(r) => parse_range(r)?,
            None => [
                0.0,
                sorted.get(n * 95 / 100).copied().filter(|v| *v > 0.0).unwrap_or(1.0),
            ],
        };
        let mut m = m.clone();
        m.colors = Some(
            distances
                .iter()
                .map(|&d| {
                    let [r, g, b] = morphface::render::colour_map((d - lo) / (hi - lo));
                    if d.is_finite() {
                        [r, g, b, 255]
                    } else {
                        [128, 128, 128, 255]
                    }
                })
                .collect(),
        );
        io::write_mesh(path, &m, WriteOptions::default()).map_err(|e| e.to_string())?;
    }
    let (mean, median, max) = (
        sorted.iter().sum::<f64>() / n as f64,
        sorted.get(n / 2).copied().unwrap_or(f64::NAN),
        sorted.last().copied().unwrap_or(f64::NAN),
    );
    if json {
        let report = serde_json::json!({
            "mesh": mesh.display().to_string(),
            "reference": reference.display().to_string(),
            "vertices": sorted.len(),
            "mean": mean,
            "median": median,
            "max": max,
        });
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    } else {
        println!(
            "{}: mean {mean:.4}, median {median:.4}, max {max:.4} over {} vertices",
            mesh.display(),
            sorted.len()
        );
    }
    Ok(())
}
