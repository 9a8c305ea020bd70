//! `morphface reconstruct`.

use crate::Result;
use crate::model::{FitRequest, fit};
use std::path::PathBuf;

/// `morphface reconstruct`.
#[derive(clap::Args)]
pub(crate) struct ReconstructArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    observed: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Rings of observed vertices over which registered and model faces are blended.
    #[arg(long, default_value_t = 4)]
    blend_rings: usize,
    /// Do not fit a pose (rotation and translation; scale from the mean
    /// face's alignment): the mesh is already in the model's frame.
    #[arg(long)]
    no_pose: bool,
    #[arg(long)]
    report: Option<PathBuf>,
    #[arg(long)]
    uncertainty: Option<PathBuf>,
}

impl ReconstructArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ReconstructArgs {
            model: m,
            mesh,
            observed,
            out,
            blend_rings,
            no_pose,
            report,
            uncertainty,
        } = self;
        fit(FitRequest {
            model: &m,
            mesh: &mesh,
            observed: Some(&observed),
            out: &out,
            report: report.as_deref(),
            uncertainty: uncertainty.as_deref(),
            rigid: !no_pose,
            robust: false,
            identity_components: None,
            expression_components: None,
            reconstruct_blend_rings: Some(blend_rings),
            json,
        })
    }
}
