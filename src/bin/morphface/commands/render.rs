//! `morphface render`.

use crate::plot::parse_range;
use crate::{Result, emit, load};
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
        panels.push(crate::plot::Panel {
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
    crate::plot::render_panels(out, &panels, range, label, yaw, pitch, size)?;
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
