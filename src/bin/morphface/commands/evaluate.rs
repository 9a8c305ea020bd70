//! `morphface evaluate`.

use crate::model::{mesh_loader, read_manifest};
use crate::{Result, emit, load};
use morphface::model::build::{BuildOptions, build_model};
use morphface::model::morphable::ModelError;
use nalgebra::Point3;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// `morphface evaluate`.
#[derive(clap::Args)]
pub(crate) struct EvaluateArgs {
    #[arg(long)]
    manifest: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Identities left out in turn (spread over the set).
    #[arg(long, default_value_t = 10)]
    folds: usize,
    /// Random samples for specificity.
    #[arg(long, default_value_t = 100)]
    samples: usize,
}

impl EvaluateArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let EvaluateArgs {
            manifest,
            out,
            folds,
            samples,
        } = self;
        emit(json, evaluate(&manifest, &out, folds, samples))
    }
}

fn evaluate(manifest_path: &Path, out: &Path, folds: usize, samples: usize) -> Result<Value> {
    use morphface::model::evaluate::{compactness, generalisation, specificity, write_curve_csv};
    let manifest = read_manifest(manifest_path)?;
    let first_neutral = manifest
        .faces
        .iter()
        .position(|f| f.expression == "neutral")
        .ok_or_else(|| format!("{}: no face is marked neutral", manifest_path.display()))?;
    let first = load(&manifest.meshes[first_neutral])?;
    let loader = mesh_loader(&manifest.meshes, first.triangles.clone());
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let options = BuildOptions::default();
    let (model, _) = build_model(&manifest.faces, &loader, first.triangles.clone(), Vec::new(), &options)
        .map_err(|e| format!("building the model: {e}"))?;
    let err = |e: ModelError| e.to_string();
    write_curve_csv(&out.join("compactness_identity.csv"), &compactness(&model.identity)).map_err(err)?;
    write_curve_csv(&out.join("compactness_expression.csv"), &compactness(&model.expression)).map_err(err)?;
    let max = model.identity.components().max(1);
    let counts: Vec<usize> = [1, 2, 5, 10, 20, 30, 40, 60, 80]
        .into_iter()
        .filter(|&k| k < max)
        .chain([max])
        .collect();
    let g = generalisation(&manifest.faces, &loader, &first.triangles, &counts, folds, &options).map_err(err)?;
    write_curve_csv(&out.join("generalisation.csv"), &g).map_err(err)?;
    let neutrals: Vec<Vec<Point3<f64>>> = manifest
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| f.expression == "neutral")
        .map(|(i, _)| loader(i))
        .collect::<std::result::Result<_, _>>()
        .map_err(err)?;
    let s = specificity(&model, &neutrals, &counts, samples, 1).map_err(err)?;
    write_curve_csv(&out.join("specificity.csv"), &s).map_err(err)?;
    use crate::plot::{Series, curves};
    let (ci, ce) = (compactness(&model.identity), compactness(&model.expression));
    curves(
        &out.join("compactness.png"),
        "Compactness",
        "components",
        "fraction of the variance retained",
        &[
            Series {
                name: "identity",
                points: &ci,
            },
            Series {
                name: "expression",
                points: &ce,
            },
        ],
    )?;
    curves(
        &out.join("generalisation.png"),
        &format!("Generalisation (leave one identity out, {folds} folds)"),
        "identity components",
        "mean vertex error (data units), ±1 sd",
        &[Series {
            name: "held-out faces",
            points: &g,
        }],
    )?;
    curves(
        &out.join("specificity.png"),
        &format!("Specificity ({samples} random faces)"),
        "identity components",
        "distance to the nearest training face, ±1 sd",
        &[Series {
            name: "random neutral faces",
            points: &s,
        }],
    )?;
    for (name, c) in [("generalisation", &g), ("specificity", &s)] {
        let line: Vec<String> = c.iter().map(|p| format!("{}: {:.3}", p.components, p.mean)).collect();
        eprintln!("{name} (components: mean vertex error): {}", line.join(", "));
    }
    eprintln!(
        "wrote compactness, generalisation and specificity as CSV and PNG to {}",
        out.display()
    );
    let curve = |c: &[morphface::model::evaluate::CurvePoint]| -> Vec<Value> {
        c.iter()
            .map(|p| json!({"components": p.components, "mean": p.mean, "sd": p.sd}))
            .collect()
    };
    Ok(json!({
        "out": out,
        "faces": manifest.faces.len(),
        "folds": folds,
        "samples": samples,
        "compactness_identity": curve(&ci),
        "compactness_expression": curve(&ce),
        "generalisation": curve(&g),
        "specificity": curve(&s),
    }))
}
