//! `morphface register`.

use crate::Result;
use crate::registration::{Output, register};
use std::path::PathBuf;

/// `morphface register`.
#[derive(clap::Args)]
pub(crate) struct RegisterArgs {
    #[arg(long)]
    scan: PathBuf,
    /// Without it, the face, its units, pose and landmarks are found in
    /// the scan itself (see `morphface landmarks`).
    #[arg(long)]
    scan_landmarks: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, requires = "template_landmarks")]
    template: Option<PathBuf>,
    #[arg(long)]
    template_landmarks: Option<PathBuf>,
    /// Write the metrics, v_corresp count and timings as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Also write the indices of the corresponded vertices (v_corresp), one per line.
    #[arg(long)]
    corresponded: Option<PathBuf>,
    /// Shape prior the fit starts from: `auto` (the built-in ICT prior
    /// when the template has the ICT topology, else none), `none` (the
    /// plain method: the landmark-aligned template), or a file: a prior
    /// from make-prior, a model from build-model (.npz) or a BFM 2017 /
    /// statismo .h5, on the template's topology.
    #[arg(long, default_value = "auto")]
    prior: String,
    /// laplacian (the paper's, default) or nicp (Amberg's optimal-step NICP).
    #[arg(long, default_value = "laplacian")]
    method: String,
    /// Scans much denser than this mean edge length, in mean template
    /// edges, are resampled to it first, so that the cost stops growing
    /// with the scan (default: the library's, 0.6); `none` fits every
    /// scan triangle.
    #[arg(long)]
    scan_resolution: Option<String>,
}

impl RegisterArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let RegisterArgs {
            scan,
            scan_landmarks,
            out,
            template,
            template_landmarks,
            report,
            corresponded,
            prior,
            method,
            scan_resolution,
        } = self;
        register(
            &scan,
            scan_landmarks.as_deref(),
            &out,
            template.as_deref(),
            template_landmarks.as_deref(),
            report.as_deref(),
            corresponded.as_deref(),
            &prior,
            &method,
            scan_resolution.as_deref(),
            if json { Output::Json } else { Output::Normal },
        )
    }
}
