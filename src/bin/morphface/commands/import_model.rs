//! `morphface import-model`.

#[cfg(not(feature = "hdf5"))]
use crate::model::NO_HDF5;
use crate::{Result, emit};
use morphface::model::morphable::MorphableModel;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface import-model`.
#[derive(clap::Args)]
pub(crate) struct ImportModelArgs {
    #[arg(long)]
    format: String,
    #[arg(long = "in")]
    input: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Standard deviation given to the ICT blendshape weights.
    #[arg(long, default_value_t = 0.5)]
    expression_sd: f64,
}

impl ImportModelArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ImportModelArgs {
            format,
            input,
            out,
            expression_sd,
        } = self;
        emit(json, import(&format, &input, &out, expression_sd))
    }
}

#[cfg(feature = "hdf5")]
fn import_h5(input: &Path) -> Result<MorphableModel> {
    morphface::model::hdf5::import_bfm2017(input).map_err(|e| e.to_string())
}

#[cfg(not(feature = "hdf5"))]
fn import_h5(_: &Path) -> Result<MorphableModel> {
    Err(NO_HDF5.into())
}

pub fn import(format: &str, input: &Path, out: &Path, expression_sd: f64) -> Result<Value> {
    let m = match format {
        "bfm2017-h5" => import_h5(input)?,
        "ict-npz" => {
            let ict = morphface::model::ict::IctModel::load(input).map_err(|e| e.to_string())?;
            MorphableModel::from_ict(&ict, expression_sd).map_err(|e| e.to_string())?
        }
        f => return Err(format!("unknown --format '{f}' (bfm2017-h5, ict-npz)")),
    };
    m.save(out).map_err(|e| e.to_string())?;
    eprintln!(
        "imported {} ({format}) -> {}: {} vertices, {} identity and {} expression components",
        input.display(),
        out.display(),
        m.vertex_count(),
        m.identity.components(),
        m.expression.components()
    );
    Ok(json!({
        "input": input,
        "format": format,
        "out": out,
        "vertices": m.vertex_count(),
        "identity_components": m.identity.components(),
        "expression_components": m.expression.components(),
    }))
}
