//! `morphface denoise`.

use crate::Result;
use crate::registration::{Output, register};
use std::path::PathBuf;

/// `morphface denoise`.
#[derive(clap::Args)]
pub(crate) struct DenoiseArgs {
    #[arg(long)]
    scan: PathBuf,
    #[arg(long)]
    scan_landmarks: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    report: Option<PathBuf>,
}

impl DenoiseArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let DenoiseArgs {
            scan,
            scan_landmarks,
            out,
            report,
        } = self;
        register(
            &scan,
            Some(&scan_landmarks),
            &out,
            None,
            None,
            report.as_deref(),
            None,
            "auto",
            "laplacian",
            None,
            if json { Output::Json } else { Output::Normal },
        )
    }
}
