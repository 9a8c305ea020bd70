//! `morphface animate`.

use crate::{Result, emit, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::model::fit::{FitOptions, ModelFit, fit_mesh};
use morphface::model::morphable::MorphableModel;
use nalgebra::Point3;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface animate`.
#[derive(clap::Args)]
pub(crate) struct AnimateArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    face: PathBuf,
    #[arg(long)]
    expression: PathBuf,
    #[arg(long, default_value_t = 12)]
    frames: usize,
    #[arg(long)]
    out: PathBuf,
}

impl AnimateArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let AnimateArgs {
            model: m,
            face,
            expression,
            frames,
            out,
        } = self;
        emit(json, animate(&m, &face, &expression, frames, &out))
    }
}

pub fn animate(model_path: &Path, face: &Path, expression: &Path, frames: usize, out: &Path) -> Result<Value> {
    if !(2..=10_000).contains(&frames) {
        return Err(format!("--frames must be in 2..=10000, got {frames}"));
    }
    let model = MorphableModel::open(model_path).map_err(|e| e.to_string())?;
    let options = FitOptions {
        rigid: true,
        ..FitOptions::default()
    };
    let fit = |p: &Path| -> Result<ModelFit> {
        let m = load(p)?;
        fit_mesh(&model, &m.positions, None, &options).map_err(|e| format!("{}: fit failed: {e}", p.display()))
    };
    let (person, expr) = (fit(face)?, fit(expression)?);
    let start = morphface::model::morphable::Coefficients {
        identity: person.coefficients.identity.clone(),
        expression: Vec::new(),
        colour: person.coefficients.colour.clone(),
    };
    let end = expr.coefficients.with_identity_of(&person.coefficients);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    for f in 0..frames {
        let c = start.lerp(&end, f as f64 / (frames - 1) as f64);
        let positions: Vec<Point3<f64>> = model
            .instance(&c)
            .map_err(|e| e.to_string())?
            .iter()
            .map(|p| person.pose.apply(p))
            .collect();
        io::write_mesh(
            out.join(format!("frame_{f:04}.ply")),
            &TriMesh::new(positions, model.triangles.clone()),
            WriteOptions::default(),
        )
        .map_err(|e| e.to_string())?;
    }
    eprintln!(
        "wrote {frames} frames to {}: {}'s person from neutral to {}'s expression",
        out.display(),
        face.display(),
        expression.display()
    );
    Ok(json!({
        "out": out,
        "frames": frames,
        "face_fit_rms_residual": person.rms_residual,
        "expression_fit_rms_residual": expr.rms_residual,
        "identity": person.coefficients.identity,
        "expression": end.expression,
    }))
}
