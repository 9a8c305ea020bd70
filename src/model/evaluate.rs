//! Model quality as Styner et al. (2003) define it, and as the LSFM and BFM
//! 2017 papers report it: compactness (variance retained against the
//! number of components), generalisation (error reconstructing faces of
//! identities left out of training) and specificity (distance of random
//! model samples from their nearest training face).

use super::build::{BuildOptions, FaceLoader, TrainingFace, build_model};
use super::fit::{FitOptions, fit_mesh};
use super::morphable::{Coefficients, ModelError, MorphableModel, Subspace};
use nalgebra::Point3;

/// One point of a curve over the number of components.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CurvePoint {
    pub components: usize,
    pub mean: f64,
    /// Standard deviation over the faces (or samples).
    pub sd: f64,
}

/// Fraction of the total variance the first k components retain, k = 1..K
/// (the total includes the PPCA noise variance of the dropped part).
pub fn compactness(sub: &Subspace) -> Vec<CurvePoint> {
    let dropped = sub.noise_variance * (sub.dimension() as f64 - sub.components() as f64).max(0.0);
    let total: f64 = sub.variances.iter().sum::<f64>() + dropped;
    let mut acc = 0.0;
    sub.variances
        .iter()
        .enumerate()
        .map(|(i, v)| {
            acc += v;
            CurvePoint {
                components: i + 1,
                mean: if total > 0.0 { acc / total } else { 1.0 },
                sd: 0.0,
            }
        })
        .collect()
}

fn mean_distance(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q).norm()).sum::<f64>() / a.len().max(1) as f64
}

fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let m = values.iter().sum::<f64>() / n;
    let v = values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    (m, v.sqrt())
}

/// Leave-one-identity-out generalisation: for each of (at most `folds`,
/// spread over the set) identities, the model is built without that
/// identity and each of its faces is fitted (all vertices, identity
/// components k of `counts`, all expression components); the curve holds
/// the mean vertex error over those faces.
pub fn generalisation(
    faces: &[TrainingFace],
    load: &FaceLoader,
    triangles: &[[u32; 3]],
    counts: &[usize],
    folds: usize,
    options: &BuildOptions,
) -> Result<Vec<CurvePoint>, ModelError> {
    let mut identities: Vec<&str> = faces.iter().map(|f| f.identity.as_str()).collect();
    identities.sort_unstable();
    identities.dedup();
    if identities.len() < 3 {
        return Err(ModelError::Training(
            "generalisation needs at least 3 identities".into(),
        ));
    }
    let folds = folds.clamp(1, identities.len());
    let chosen: Vec<&str> = (0..folds).map(|i| identities[i * identities.len() / folds]).collect();
    let max_k = counts.iter().copied().max().unwrap_or(0);
    let mut errors: Vec<Vec<f64>> = vec![Vec::new(); counts.len()];
    for left_out in chosen {
        let train: Vec<usize> = (0..faces.len()).filter(|&i| faces[i].identity != left_out).collect();
        let test: Vec<usize> = (0..faces.len()).filter(|&i| faces[i].identity == left_out).collect();
        let train_faces: Vec<TrainingFace> = train.iter().map(|&i| faces[i].clone()).collect();
        let sub_load = |j: usize| load(train[j]);
        let mut opts = options.clone();
        opts.identity = super::build::Truncation::Count(max_k);
        let (model, _) = build_model(&train_faces, &sub_load, triangles.to_vec(), Vec::new(), &opts)?;
        for &i in &test {
            let face = load(i)?;
            for (slot, &k) in counts.iter().enumerate() {
                let fit = fit_mesh(
                    &model,
                    &face,
                    None,
                    &FitOptions {
                        identity_components: Some(k),
                        ..FitOptions::default()
                    },
                )?;
                errors[slot].push(mean_distance(&fit.positions, &face));
            }
        }
    }
    Ok(counts
        .iter()
        .zip(errors)
        .map(|(&k, e)| {
            let (mean, sd) = mean_sd(&e);
            CurvePoint {
                components: k,
                mean,
                sd,
            }
        })
        .collect())
}

/// Specificity of the identity model: `samples` random neutral faces
/// using the first k identity components (k of `counts`), each compared
/// with its nearest training face (mean vertex distance).
pub fn specificity(
    model: &MorphableModel,
    training: &[Vec<Point3<f64>>],
    counts: &[usize],
    samples: usize,
    seed: u64,
) -> Result<Vec<CurvePoint>, ModelError> {
    if training.is_empty() {
        return Err(ModelError::Training("specificity needs training faces".into()));
    }
    counts
        .iter()
        .map(|&k| {
            let k = k.min(model.identity.components());
            let mut d = Vec::with_capacity(samples);
            for s in 0..samples {
                let mut c = model.random_coefficients(seed.wrapping_add(s as u64));
                c.identity.truncate(k);
                let face = model.instance(&Coefficients {
                    identity: c.identity,
                    ..Coefficients::default()
                })?;
                let nearest = training
                    .iter()
                    .map(|t| mean_distance(&face, t))
                    .fold(f64::INFINITY, f64::min);
                d.push(nearest);
            }
            let (mean, sd) = mean_sd(&d);
            Ok(CurvePoint {
                components: k,
                mean,
                sd,
            })
        })
        .collect()
}

/// Writes a curve as CSV (`components,mean,sd`), atomically.
pub fn write_curve_csv(path: &std::path::Path, curve: &[CurvePoint]) -> Result<(), ModelError> {
    crate::io::write_atomically(path, |out| {
        let e = crate::io::IoError::stream;
        writeln!(out, "components,mean,sd").map_err(e)?;
        for p in curve {
            writeln!(out, "{},{},{}", p.components, p.mean, p.sd).map_err(e)?;
        }
        Ok(())
    })?;
    Ok(())
}
