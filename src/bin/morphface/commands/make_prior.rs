//! `morphface make-prior`.

use crate::{Result, emit};
use std::path::PathBuf;

/// `morphface make-prior`.
#[derive(clap::Args)]
pub(crate) struct MakePriorArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long, default_value_t = 100)]
    identity_modes: usize,
    #[arg(long)]
    out: PathBuf,
    /// Write the expression shapes to this second archive instead of --out.
    #[arg(long)]
    expression_out: Option<PathBuf>,
    /// Finest quantisation step of the identity modes, in the model's units (0: full 16-bit resolution).
    #[arg(long, default_value_t = 0.0)]
    min_step: f32,
}

impl MakePriorArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let MakePriorArgs {
            model,
            identity_modes,
            out,
            expression_out,
            min_step,
        } = self;
        emit(
            json,
            morphface::model::ict::IctModel::load(&model)
                .and_then(|m| {
                    morphface::model::prior::ShapePrior::from_ict(&m, identity_modes).save_parts(
                        &out,
                        expression_out.as_deref(),
                        min_step,
                    )
                })
                .map(|()| serde_json::json!({"out": out, "expression_out": expression_out, "identity_modes": identity_modes}))
                .map_err(|e| e.to_string()),
        )
    }
}
