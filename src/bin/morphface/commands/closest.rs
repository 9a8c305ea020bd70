//! `morphface closest`.

use crate::{Result, emit, load};
use morphface::io;
use std::path::{Path, PathBuf};

/// `morphface closest`.
#[derive(clap::Args)]
pub(crate) struct ClosestArgs {
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    points: PathBuf,
    #[arg(long)]
    out: PathBuf,
}

impl ClosestArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ClosestArgs { mesh, points, out } = self;
        emit(json, closest(&mesh, &points, &out))
    }
}

fn closest(mesh_path: &Path, points: &Path, out: &Path) -> Result<serde_json::Value> {
    let mesh = load(mesh_path)?;
    let index = morphface::spatial::SurfaceIndex::new(&mesh).map_err(|e| format!("{}: {e}", mesh_path.display()))?;
    let queries = io::landmarks::read_landmarks_from(
        std::io::BufReader::new(std::fs::File::open(points).map_err(|e| format!("{}: {e}", points.display()))?),
        io::landmarks::LandmarkFormat::Text,
    )
    .map_err(|e| format!("{}: {e}", points.display()))?;
    let hits = index.closest_points(&queries.points, f64::INFINITY);
    io::write_atomically(out, |w| {
        let e = |r: std::io::Result<()>| {
            r.map_err(|source| io::IoError::Os {
                path: out.to_path_buf(),
                source,
            })
        };
        for h in &hits {
            match h {
                Some(h) => e(writeln!(
                    w,
                    "{} {} {} {} {}",
                    h.point.x, h.point.y, h.point.z, h.distance, h.triangle
                ))?,
                None => e(writeln!(w, "nan nan nan nan -1"))?,
            }
        }
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    eprintln!("wrote {} closest points to {}", hits.len(), out.display());
    let distances: Vec<f64> = hits.iter().flatten().map(|h| h.distance).collect();
    Ok(serde_json::json!({
        "out": out,
        "queries": hits.len(),
        "non_finite_queries": hits.len() - distances.len(),
        "mean_distance": distances.iter().sum::<f64>() / distances.len().max(1) as f64,
        "max_distance": distances.iter().copied().fold(0.0, f64::max),
    }))
}
