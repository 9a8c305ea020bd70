//! `morphface caricature`.

use crate::{Result, emit, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::model::fit::{FitOptions, fit_mesh};
use morphface::model::morphable::MorphableModel;
use nalgebra::Point3;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface caricature`.
#[derive(clap::Args)]
pub(crate) struct CaricatureArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long, default_value_t = 1.8)]
    factor: f64,
    #[arg(long)]
    out: PathBuf,
}

impl CaricatureArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let CaricatureArgs {
            model: m,
            mesh,
            factor,
            out,
        } = self;
        emit(json, caricature(&m, &mesh, factor, &out))
    }
}

/// Euclidean norm of coefficients in standard-deviation units.
fn norm(c: &[f64]) -> f64 {
    c.iter().map(|x| x * x).sum::<f64>().sqrt()
}

pub fn caricature(model_path: &Path, mesh_path: &Path, factor: f64, out: &Path) -> Result<Value> {
    if !factor.is_finite() {
        return Err(format!("--factor must be finite, got {factor}"));
    }
    let model = MorphableModel::open(model_path).map_err(|e| e.to_string())?;
    let mesh = load(mesh_path)?;
    let fit = fit_mesh(
        &model,
        &mesh.positions,
        None,
        &FitOptions {
            rigid: true,
            ..FitOptions::default()
        },
    )
    .map_err(|e| format!("fit failed: {e}"))?;
    let c = morphface::apps::model_caricature(&fit.coefficients, factor);
    let face = model.instance(&c).map_err(|e| e.to_string())?;
    // The person's detail outside the model's span is kept as it is.
    let positions: Vec<Point3<f64>> = face
        .iter()
        .zip(&fit.positions)
        .zip(&mesh.positions)
        .map(|((p, f), m)| fit.pose.apply(p) + (m - f))
        .collect();
    io::write_mesh(
        out,
        &TriMesh::new(positions, model.triangles.clone()),
        WriteOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    eprintln!("caricature x{factor} of {} -> {}", mesh_path.display(), out.display());
    Ok(json!({
        "mesh": mesh_path,
        "out": out,
        "factor": factor,
        "fit_rms_residual": fit.rms_residual,
        "identity_norm_sd": norm(&fit.coefficients.identity),
        "caricature_identity_norm_sd": norm(&c.identity),
    }))
}
