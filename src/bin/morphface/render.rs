//! Pictures of meshes and comparisons of a mesh with a reference.

use super::{Result, emit, load};
use morphface::io::{self, WriteOptions};
use std::path::{Path, PathBuf};

/// `morphface render`.
#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// A mesh per panel (repeat).
    #[arg(long = "mesh", required = true)]
    meshes: Vec<PathBuf>,
    /// A title per panel (repeat; default: the file name).
    #[arg(long = "title")]
    titles: Vec<String>,
    /// `PANEL:FILE`: colour panel PANEL (1-based) by FILE's values, one per vertex per line.
    #[arg(long = "scalar")]
    scalars: Vec<String>,
    /// Colour range `LOW,HIGH` (default: 0 to the 95th percentile of the values).
    #[arg(long)]
    range: Option<String>,
    /// The colour bar's label.
    #[arg(long, default_value = "value")]
    scalar_label: String,
    /// Camera rotation about the vertical axis, degrees (0: frontal for the ICT template's frame).
    #[arg(long, default_value_t = 0.0)]
    yaw: f64,
    /// Camera rotation about the horizontal axis, degrees.
    #[arg(long, default_value_t = 0.0)]
    pitch: f64,
    /// Panel width in pixels.
    #[arg(long, default_value_t = 420)]
    size: usize,
    #[arg(long)]
    out: PathBuf,
}

impl RenderArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let RenderArgs {
            meshes,
            titles,
            scalars,
            range,
            scalar_label,
            yaw,
            pitch,
            size,
            out,
        } = self;
        emit(
            json,
            render_command(
                &meshes,
                &titles,
                &scalars,
                range.as_deref(),
                &scalar_label,
                yaw,
                pitch,
                size,
                &out,
            ),
        )
    }
}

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
fn render_command(
    meshes: &[PathBuf],
    titles: &[String],
    scalars: &[String],
    range: Option<&str>,
    label: &str,
    yaw: f64,
    pitch: f64,
    size: usize,
    out: &Path,
) -> Result<serde_json::Value> {
    if !(64..=4096).contains(&size) {
        return Err(format!("--size must be in 64..=4096 pixels, got {size}"));
    }
    let mut panels = Vec::new();
    for (i, m) in meshes.iter().enumerate() {
        let mesh = load(m)?;
        let title = titles.get(i).cloned().unwrap_or_else(|| {
            m.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        panels.push(super::plot::Panel {
            mesh,
            title,
            values: None,
        });
    }
    let mut all = Vec::new();
    for s in scalars {
        let (panel, file) = s
            .split_once(':')
            .ok_or_else(|| format!("--scalar takes PANEL:FILE, got '{s}'"))?;
        let k: usize = panel
            .parse()
            .ok()
            .filter(|&k| k >= 1 && k <= panels.len())
            .ok_or_else(|| format!("--scalar panel '{panel}' is not in 1..={}", panels.len()))?;
        let text = std::fs::read_to_string(file).map_err(|e| format!("{file}: {e}"))?;
        let values: Vec<f64> = text
            .split_whitespace()
            .map(|t| t.parse::<f64>().map_err(|_| format!("{file}: '{t}' is not a number")))
            .collect::<Result<_>>()?;
        let n = panels[k - 1].mesh.vertex_count();
        if values.len() != n {
            return Err(format!(
                "{file}: {} values for the {n} vertices of panel {k}",
                values.len()
            ));
        }
        all.extend(values.iter().copied().filter(|v| v.is_finite()));
        panels[k - 1].values = Some(values);
    }
    let range = match range {
        Some(r) => parse_range(r)?,
        None => {
            all.sort_by(f64::total_cmp);
            let hi = all.get((all.len() as f64 * 0.95) as usize).copied().unwrap_or(1.0);
            [0.0, if hi > 0.0 { hi } else { 1.0 }]
        }
    };
    super::plot::render_panels(out, &panels, range, label, yaw, pitch, size)?;
    eprintln!("rendered {} panel(s) to {}", panels.len(), out.display());
    Ok(serde_json::json!({
        "out": out,
        "panels": panels.iter().map(|p| serde_json::json!({
            "title": p.title,
            "vertices": p.mesh.vertex_count(),
            "coloured": p.values.is_some(),
        })).collect::<Vec<_>>(),
        "range": range,
        "width_px": size * panels.len(),
    }))
}

fn parse_range(r: &str) -> Result<[f64; 2]> {
    let v: Vec<f64> = r.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    match v[..] {
        [lo, hi] if lo.is_finite() && hi.is_finite() && hi > lo => Ok([lo, hi]),
        _ => Err(format!("--range takes LOW,HIGH with LOW < HIGH, got '{r}'")),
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
