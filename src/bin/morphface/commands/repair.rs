//! `morphface repair`.

use crate::{Result, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::repair::{RepairOptions, repair};
use std::path::{Path, PathBuf};

/// `morphface repair`.
#[derive(clap::Args)]
pub(crate) struct RepairArgs {
    input: PathBuf,
    output: PathBuf,
}

impl RepairArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let RepairArgs { input, output } = self;
        repair_command(&input, &output, json)
    }
}

fn repair_command(input: &Path, output: &Path, json: bool) -> Result<()> {
    let mut mesh = load(input)?;
    let report = repair(&mut mesh, &RepairOptions::default()).map_err(|e| e.to_string())?;
    io::write_mesh(output, &mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    if json {
        println!("{text}");
    } else {
        eprintln!("repaired {} -> {}: {text}", input.display(), output.display());
    }
    Ok(())
}
