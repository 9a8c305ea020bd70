//! `morphface fit`.

use crate::Result;
use crate::model::{FitRequest, fit};
use std::path::PathBuf;

/// `morphface fit`.
#[derive(clap::Args)]
pub(crate) struct FitArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    observed: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    /// Write the coefficients, residual, noise and pose as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the posterior standard deviation of every vertex, one per line.
    #[arg(long)]
    uncertainty: Option<PathBuf>,
    /// Do not fit a pose (rotation and translation; scale from the mean
    /// face's alignment): the mesh is already in the model's frame.
    #[arg(long)]
    no_pose: bool,
    /// Down-weight outlying vertices (Huber, then Tukey's biweight).
    #[arg(long)]
    robust: bool,
    /// Identity components used (default: all).
    #[arg(long)]
    identity_components: Option<usize>,
    /// Expression components used (default: all).
    #[arg(long)]
    expression_components: Option<usize>,
}

impl FitArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let FitArgs {
            model: m,
            mesh,
            observed,
            out,
            report,
            uncertainty,
            no_pose,
            robust,
            identity_components,
            expression_components,
        } = self;
        fit(FitRequest {
            model: &m,
            mesh: &mesh,
            observed: observed.as_deref(),
            out: &out,
            report: report.as_deref(),
            uncertainty: uncertainty.as_deref(),
            rigid: !no_pose,
            robust,
            identity_components,
            expression_components,
            reconstruct_blend_rings: None,
            json,
        })
    }
}
