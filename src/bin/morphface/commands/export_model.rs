//! `morphface export-model`.

#[cfg(not(feature = "hdf5"))]
use crate::model::NO_HDF5;
use crate::{Result, emit};
use morphface::model::morphable::MorphableModel;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface export-model`.
#[derive(clap::Args)]
pub(crate) struct ExportModelArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    format: String,
    #[arg(long)]
    out: PathBuf,
}

impl ExportModelArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ExportModelArgs { model: m, format, out } = self;
        emit(json, export(&m, &format, &out))
    }
}

pub fn export(model: &Path, format: &str, out: &Path) -> Result<Value> {
    let m = MorphableModel::open(model).map_err(|e| e.to_string())?;
    match format {
        "bfm2017-h5" => export_h5(&m, out),
        "npz" => m.save(out).map_err(|e| e.to_string()),
        f => Err(format!("unknown --format '{f}' (bfm2017-h5, npz)")),
    }?;
    eprintln!("exported {} -> {} ({format})", model.display(), out.display());
    Ok(json!({"model": model, "format": format, "out": out}))
}

#[cfg(feature = "hdf5")]
fn export_h5(m: &MorphableModel, out: &Path) -> Result<()> {
    morphface::model::hdf5::export_bfm2017(m, out).map_err(|e| e.to_string())
}

#[cfg(not(feature = "hdf5"))]
fn export_h5(_: &MorphableModel, _: &Path) -> Result<()> {
    Err(NO_HDF5.into())
}
