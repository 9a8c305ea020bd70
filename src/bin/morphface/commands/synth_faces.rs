//! `morphface synth-faces`.

use crate::{Result, emit};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface synth-faces`.
#[derive(clap::Args)]
pub(crate) struct SynthFacesArgs {
    /// The ICT model archive (ict_face_only.npz); without it, the built-in model.
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 20)]
    identities: usize,
    /// Index of the first person (sets of different first indices do not share people).
    #[arg(long, default_value_t = 0)]
    first_identity: usize,
    /// Comma-separated expressions, or "all" (neutral is always included).
    #[arg(long, default_value = "all")]
    expressions: String,
    #[arg(long, default_value_t = 1.5)]
    detail_mm: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SynthFacesArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let SynthFacesArgs {
            model: m,
            out,
            identities,
            first_identity,
            expressions,
            detail_mm,
            seed,
        } = self;
        emit(
            json,
            synth_faces(
                m.as_deref(),
                &out,
                first_identity..first_identity + identities,
                &expressions,
                detail_mm,
                seed,
            ),
        )
    }
}

pub fn synth_faces(
    model: Option<&Path>,
    out: &Path,
    identities: std::ops::Range<usize>,
    expressions: &str,
    detail_mm: f64,
    seed: u64,
) -> Result<Value> {
    use morphface::model::ict::Expression;
    if !(detail_mm.is_finite() && detail_mm >= 0.0) {
        return Err(format!(
            "--detail-mm must be a finite non-negative number, got {detail_mm}"
        ));
    }
    if identities.is_empty() {
        return Err("--identities must be at least 1".into());
    }
    let mut list = vec![Expression::Neutral];
    if expressions == "all" {
        list = Expression::ALL.to_vec();
    } else {
        for name in expressions.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            let e = Expression::ALL.into_iter().find(|e| e.name() == name).ok_or_else(|| {
                format!("unknown expression '{name}' (neutral, happy, sad, surprise, anger, disgust, fear)")
            })?;
            if !list.contains(&e) {
                list.push(e);
            }
        }
    }
    let ict = super::synth::load_ict(model)?;
    let dir = out.join("faces");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from("mesh,identity,expression\n");
    let count = identities.len();
    // One person at a time keeps memory flat for large sets.
    for person in identities {
        for f in morphface::synth::face_set(&ict, person..person + 1, &list, detail_mm, seed) {
            let name = format!("faces/p{:05}_{}.ply", f.identity, f.expression.name());
            let mesh = TriMesh::new(f.positions, ict.neutral.triangles.clone());
            io::write_mesh(
                out.join(&name),
                &mesh,
                WriteOptions {
                    binary: true,
                    single_precision: true,
                },
            )
            .map_err(|e| e.to_string())?;
            csv.push_str(&format!("{name},p{:05},{}\n", f.identity, f.expression.name()));
        }
    }
    let manifest = out.join("train.csv");
    io::write_atomically(&manifest, |w| w.write_all(csv.as_bytes()).map_err(io::IoError::stream))
        .map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {count} people x {} expressions to {} (manifest {})",
        list.len(),
        dir.display(),
        manifest.display()
    );
    Ok(json!({
        "identities": count,
        "expressions": list.iter().map(|e| e.name()).collect::<Vec<_>>(),
        "faces": count * list.len(),
        "manifest": manifest,
    }))
}
