//! `morphface sample`.

use crate::{Result, emit};
use morphface::io::{self, WriteOptions};
use morphface::model::morphable::MorphableModel;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface sample`.
#[derive(clap::Args)]
pub(crate) struct SampleArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 10)]
    count: usize,
    /// Scale of the coefficients (1: the model's distribution).
    #[arg(long, default_value_t = 1.0)]
    spread: f64,
    /// Neutral faces only.
    #[arg(long)]
    neutral: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SampleArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let SampleArgs {
            model: m,
            out,
            count,
            spread,
            neutral,
            seed,
        } = self;
        emit(json, sample(&m, &out, count, spread, neutral, seed))
    }
}

pub fn sample(model_path: &Path, out: &Path, count: usize, spread: f64, neutral: bool, seed: u64) -> Result<Value> {
    if !(spread.is_finite() && spread >= 0.0) || count == 0 || count > 100_000 {
        return Err("--count must be in 1..=100000 and --spread finite and non-negative".into());
    }
    let model = MorphableModel::open(model_path).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = Vec::with_capacity(count);
    for i in 0..count {
        let mut c = model.random_coefficients(seed.wrapping_add(i as u64));
        c.identity.iter_mut().for_each(|x| *x *= spread);
        c.expression.iter_mut().for_each(|x| *x *= spread);
        c.colour.iter_mut().for_each(|x| *x *= spread);
        if neutral {
            c.expression.clear();
        }
        let mesh = model.mesh(&c).map_err(|e| e.to_string())?;
        let path = out.join(format!("sample_{i:04}.ply"));
        io::write_mesh(&path, &mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
        files.push(json!({"file": path, "identity": c.identity, "expression": c.expression, "colour": c.colour}));
    }
    eprintln!("wrote {count} random faces to {}", out.display());
    Ok(json!({"out": out, "count": count, "spread": spread, "neutral": neutral, "seed": seed, "samples": files}))
}
