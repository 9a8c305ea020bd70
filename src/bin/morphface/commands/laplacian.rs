//! `morphface laplacian`.

use crate::{Result, emit, load};
use clap::ValueEnum;
use morphface::io;
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use std::path::{Path, PathBuf};

/// `morphface laplacian`.
#[derive(clap::Args)]
pub(crate) struct LaplacianArgs {
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long, value_enum, default_value_t = Kind::Cotangent)]
    kind: Kind,
    #[arg(long)]
    out: PathBuf,
}

impl LaplacianArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let LaplacianArgs { mesh, kind, out } = self;
        emit(json, write_laplacian(&mesh, kind, &out))
    }
}

fn write_laplacian(mesh_path: &Path, kind: Kind, out: &Path) -> Result<serde_json::Value> {
    let mesh = load(mesh_path)?;
    let kind = match kind {
        Kind::Uniform => LaplacianKind::Uniform,
        Kind::Cotangent => LaplacianKind::Cotangent,
    };
    let l = laplacian(&mesh, kind).map_err(|e| format!("{}: {e}", mesh_path.display()))?;
    io::write_atomically(out, |w| {
        let e = |r: std::io::Result<()>| {
            r.map_err(|source| io::IoError::Os {
                path: out.to_path_buf(),
                source,
            })
        };
        e(writeln!(w, "%%MatrixMarket matrix coordinate real general"))?;
        e(writeln!(
            w,
            "% {:?} Laplacian of {} (morphface {})",
            kind,
            mesh_path.display(),
            env!("CARGO_PKG_VERSION")
        ))?;
        e(writeln!(w, "{} {} {}", l.rows(), l.cols(), l.nnz()))?;
        for (v, (i, j)) in l.iter() {
            e(writeln!(w, "{} {} {}", i + 1, j + 1, v))?;
        }
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {} ({}x{}, {} entries)",
        out.display(),
        l.rows(),
        l.cols(),
        l.nnz()
    );
    Ok(serde_json::json!({"out": out, "kind": format!("{kind:?}"), "rows": l.rows(), "entries": l.nnz()}))
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Uniform,
    Cotangent,
}
