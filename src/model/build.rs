//! Building a two-PCA model from faces in correspondence (paper §4):
//! identity PCA on the neutral faces, expression PCA on each expressive
//! face's offset from its identity's neutral face.
//!
//! Two ways to the principal directions, both in f64 after centring:
//! - exact: the `N × N` Gram matrix of the centred samples and its eigen
//!   decomposition (the samples held in memory: `8 N d` bytes);
//! - randomized: the range finder of Halko, Martinsson and Tropp (2011)
//!   with power iterations, streaming the samples from their source in
//!   blocks, `2q + 3` passes; memory `O(d (k + p))` plus one block, so sets
//!   too large for memory build from disk.
//!
//! `Auto` takes the exact way while the samples fit in 2 GiB.

use super::morphable::{ModelError, MorphableModel, Subspace};
use crate::linalg::{column, column_mut, gram_product, product};
use faer::{Mat, Side};
use nalgebra::Point3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::time::Instant;

/// How many components to keep.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Truncation {
    /// At most this many (fewer when the data has fewer).
    Count(usize),
    /// The fewest that retain this fraction (0, 1] of the total variance.
    Variance(f64),
}

/// How the principal directions are computed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum PcaMethod {
    /// Exact when the samples fit in 2 GiB, randomized otherwise.
    Auto,
    Exact,
    /// Streaming randomized SVD: `oversampling` extra directions, `power_iterations` passes pairs.
    Randomized {
        oversampling: usize,
        power_iterations: usize,
    },
}

/// Where the expression subspace is centred.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum ExpressionOrigin {
    /// At the zero offset: α_exp = 0 is the neutral face, and the PCA is of
    /// the offsets' second moment. The default: animation starts from neutral.
    Neutral,
    /// At the mean offset, as a plain PCA of the offsets (the paper's
    /// `6 n_id − 1` components); α_exp = 0 is then the average expression.
    Mean,
}

/// Settings of [`build_model`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BuildOptions {
    pub identity: Truncation,
    pub expression: Truncation,
    pub method: PcaMethod,
    pub expression_origin: ExpressionOrigin,
    /// Samples loaded and processed together (randomized method).
    pub block_size: usize,
    /// Seed of the randomized method's test matrix.
    pub seed: u64,
}

impl Default for BuildOptions {
    /// 40 + 40 components, as the paper.
    fn default() -> Self {
        BuildOptions {
            identity: Truncation::Count(40),
            expression: Truncation::Count(40),
            method: PcaMethod::Auto,
            expression_origin: ExpressionOrigin::Neutral,
            block_size: 256,
            seed: 1,
        }
    }
}

/// One training face: who and which expression (`"neutral"` marks the
/// identity's neutral face, exactly one per identity).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrainingFace {
    pub identity: String,
    pub expression: String,
}

/// What the build did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BuildReport {
    pub identities: usize,
    pub expression_samples: usize,
    pub identity_components: usize,
    pub expression_components: usize,
    /// Fraction of the total variance the kept components retain.
    pub identity_retained: f64,
    pub expression_retained: f64,
    /// "exact" or "randomized".
    pub method: String,
    /// Times each face was read.
    pub passes: usize,
    pub seconds: f64,
}

/// Loads training face `i` (its vertex positions in template topology).
pub type FaceLoader<'a> = dyn Fn(usize) -> Result<Vec<Point3<f64>>, ModelError> + Sync + 'a;

/// Builds a model from `faces`, whose vertex positions `load(i)` gives, on
/// the topology `triangles` with `landmarks`.
pub fn build_model(
    faces: &[TrainingFace],
    load: &FaceLoader,
    triangles: Vec<[u32; 3]>,
    landmarks: Vec<u32>,
    options: &BuildOptions,
) -> Result<(MorphableModel, BuildReport), ModelError> {
    let t0 = Instant::now();
    // Pair every expressive face with its identity's neutral face.
    let mut neutral_of = std::collections::BTreeMap::<&str, usize>::new();
    for (i, f) in faces.iter().enumerate() {
        if f.expression == "neutral" && neutral_of.insert(f.identity.as_str(), i).is_some() {
            return Err(ModelError::Training(format!(
                "identity '{}' has more than one neutral face",
                f.identity
            )));
        }
    }
    let neutrals: Vec<usize> = neutral_of.values().copied().collect();
    let mut pairs = Vec::new();
    let mut labels = std::collections::BTreeSet::new();
    for (i, f) in faces.iter().enumerate() {
        if f.expression != "neutral" {
            let n = *neutral_of.get(f.identity.as_str()).ok_or_else(|| {
                ModelError::Training(format!(
                    "identity '{}' has an expression '{}' but no neutral face",
                    f.identity, f.expression
                ))
            })?;
            pairs.push((i, n));
            labels.insert(f.expression.clone());
        }
    }
    if neutrals.len() < 2 {
        return Err(ModelError::Training(format!(
            "an identity PCA needs at least 2 neutral faces, got {}",
            neutrals.len()
        )));
    }
    let first = load(neutrals[0])?;
    let d = 3 * first.len();
    if d == 0 {
        return Err(ModelError::Training("the first neutral face has no vertices".into()));
    }
    let checked = |i: usize| -> Result<Vec<f64>, ModelError> {
        let p = load(i)?;
        if 3 * p.len() != d {
            return Err(ModelError::Training(format!(
                "face {i} has {} vertices, the first neutral face {}",
                p.len(),
                d / 3
            )));
        }
        if p.iter().any(|q| !q.iter().all(|x| x.is_finite())) {
            return Err(ModelError::Training(format!("face {i} has a non-finite coordinate")));
        }
        Ok(super::morphable::to_coordinates(&p))
    };
    let identity_rows = |r: usize| checked(neutrals[r]);
    let expression_rows = |r: usize| -> Result<Vec<f64>, ModelError> {
        let (e, n) = pairs[r];
        let mut x = checked(e)?;
        x.iter_mut().zip(checked(n)?).for_each(|(a, b)| *a -= b);
        Ok(x)
    };
    let (identity, id_stats) = pca(&identity_rows, neutrals.len(), d, true, options.identity, options)?;
    let (expression, ex_stats) = if pairs.is_empty() {
        (Subspace::empty(vec![0.0; d]), PcaStats::default())
    } else {
        pca(
            &expression_rows,
            pairs.len(),
            d,
            options.expression_origin == ExpressionOrigin::Mean,
            options.expression,
            options,
        )?
    };
    let (ki, ke) = (identity.components(), expression.components());
    let report = BuildReport {
        identities: neutrals.len(),
        expression_samples: pairs.len(),
        identity_components: ki,
        expression_components: ke,
        identity_retained: id_stats.retained,
        expression_retained: ex_stats.retained,
        method: id_stats.method.to_string(),
        passes: id_stats.passes + 2 * ex_stats.passes,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let model = MorphableModel {
        identity,
        expression,
        triangles,
        landmarks,
        expression_labels: labels.into_iter().collect(),
        provenance: format!(
            "built by morphface {} from {} identities and {} expressive faces: {ki} identity and {ke} expression components ({} PCA)",
            env!("CARGO_PKG_VERSION"),
            report.identities,
            report.expression_samples,
            report.method
        ),
    };
    model.validate()?;
    Ok((model, report))
}

#[derive(Default)]
struct PcaStats {
    retained: f64,
    method: &'static str,
    passes: usize,
}

/// The principal subspace of `count` samples `row(r)` of dimension `d`,
/// centred at their mean when `centre`, else at zero.
fn pca(
    row: &(dyn Fn(usize) -> Result<Vec<f64>, ModelError> + Sync),
    count: usize,
    d: usize,
    centre: bool,
    truncation: Truncation,
    options: &BuildOptions,
) -> Result<(Subspace, PcaStats), ModelError> {
    if let Truncation::Variance(f) = truncation {
        if !(f > 0.0 && f <= 1.0) {
            return Err(ModelError::Invalid(format!(
                "retained variance must be in (0, 1], got {f}"
            )));
        }
    }
    let dof = if centre { count.saturating_sub(1) } else { count }.max(1) as f64;
    let exact = match options.method {
        PcaMethod::Exact => true,
        PcaMethod::Randomized { .. } => false,
        PcaMethod::Auto => (count as f64) * (d as f64) * 8.0 <= 2.0 * (1u64 << 30) as f64 && count <= 4000,
    };
    if exact {
        // Samples as columns of X (d × N), centred; G = Xᵀ X; X v / sqrt(λ) are the directions.
        let mut x = Mat::<f64>::zeros(d, count);
        let rows: Vec<Result<Vec<f64>, ModelError>> =
            crate::parallel::install(|| (0..count).into_par_iter().map(row).collect());
        for (j, r) in rows.into_iter().enumerate() {
            column_mut(x.as_mut(), j).copy_from_slice(&r?);
        }
        let mean = sample_mean(&x, centre);
        for j in 0..count {
            column_mut(x.as_mut(), j)
                .iter_mut()
                .zip(&mean)
                .for_each(|(a, m)| *a -= m);
        }
        let g = gram_product(x.as_ref(), x.as_ref());
        let total: f64 = (0..count).map(|j| g[(j, j)]).sum::<f64>() / dof;
        let eig = g
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| ModelError::Numerical(format!("eigen decomposition of the Gram matrix: {e:?}")))?;
        let s = eig.S().column_vector();
        let u = eig.U();
        // Descending eigenvalues, numerically zero ones dropped (rank ≤ N − 1 after centring).
        let top = s[count - 1].max(0.0);
        let order: Vec<usize> = (0..count).rev().filter(|&j| s[j] > 1e-12 * top && top > 0.0).collect();
        let variances: Vec<f64> = order.iter().map(|&j| s[j] / dof).collect();
        let k = kept(&variances, total, truncation);
        let v = Mat::<f64>::from_fn(count, k, |i, c| u[(i, order[c])] / s[order[c]].sqrt());
        let dirs = product(x.as_ref(), v.as_ref());
        finish(mean, &dirs, variances, total, k, d, "exact", 1)
    } else {
        let (oversampling, power_iterations) = match options.method {
            PcaMethod::Randomized {
                oversampling,
                power_iterations,
            } => (oversampling, power_iterations),
            _ => (10, 3),
        };
        let wanted = match truncation {
            Truncation::Count(k) => k,
            Truncation::Variance(_) => 200,
        }
        .min(count)
        .max(1);
        let l = (wanted + oversampling).min(count);
        let block = options.block_size.max(1);
        let mut passes = 0;
        let mut mean = vec![0.0; d];
        if centre {
            stream(row, count, block, None, &mut passes, &mut |_, xb| {
                for j in 0..xb.ncols() {
                    mean.iter_mut().zip(column(xb, j)).for_each(|(m, x)| *m += x);
                }
            })?;
            mean.iter_mut().for_each(|m| *m /= count as f64);
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(options.seed);
        let omega = Mat::<f64>::from_fn(d, l, |_, _| StandardNormal.sample(&mut rng));
        // Y = X Ω (N × l, the centred samples as the rows of X), with the total sum of squares.
        let mut y = Mat::<f64>::zeros(count, l);
        let mut total = 0.0;
        stream(row, count, block, Some(&mean), &mut passes, &mut |start, xb| {
            total += (0..xb.ncols())
                .map(|j| column(xb, j).iter().map(|v| v * v).sum::<f64>())
                .sum::<f64>();
            let yb = gram_product(xb, omega.as_ref());
            y.subrows_mut(start, xb.ncols()).copy_from(&yb);
        })?;
        let total = total / dof;
        // Z = Xᵀ Q (d × l), accumulated block by block.
        let transpose_times = |q: &Mat<f64>, passes: &mut usize| -> Result<Mat<f64>, ModelError> {
            let mut z = Mat::<f64>::zeros(d, l);
            stream(row, count, block, Some(&mean), passes, &mut |start, xb| {
                z += product(xb, q.subrows(start, xb.ncols()));
            })?;
            Ok(z)
        };
        let mut q = y.qr().compute_thin_Q();
        for _ in 0..power_iterations {
            let z = transpose_times(&q, &mut passes)?.qr().compute_thin_Q();
            let mut y = Mat::<f64>::zeros(count, l);
            stream(row, count, block, Some(&mean), &mut passes, &mut |start, xb| {
                let yb = gram_product(xb, z.as_ref());
                y.subrows_mut(start, xb.ncols()).copy_from(&yb);
            })?;
            q = y.qr().compute_thin_Q();
        }
        // B = Qᵀ X, i.e. Z = Xᵀ Q = U S Wᵀ: U are the directions, S² / dof the variances.
        let z = transpose_times(&q, &mut passes)?;
        let svd = z
            .thin_svd()
            .map_err(|e| ModelError::Numerical(format!("SVD of the projected samples: {e:?}")))?;
        let s = svd.S().column_vector();
        let top = s[0];
        let variances: Vec<f64> = (0..l)
            .filter(|&j| s[j] > 1e-9 * top && top > 0.0)
            .map(|j| s[j] * s[j] / dof)
            .take(wanted)
            .collect();
        let k = kept(&variances, total, truncation);
        let dirs = svd.U().subcols(0, k).to_owned();
        finish(mean, &dirs, variances, total, k, d, "randomized", passes)
    }
}

/// One pass over the samples in blocks of `block`: `f(first sample, d × b block)`,
/// each sample minus `centre` when given; the samples of a block load in parallel.
fn stream(
    row: &(dyn Fn(usize) -> Result<Vec<f64>, ModelError> + Sync),
    count: usize,
    block: usize,
    centre: Option<&[f64]>,
    passes: &mut usize,
    f: &mut dyn FnMut(usize, faer::MatRef<'_, f64>),
) -> Result<(), ModelError> {
    *passes += 1;
    for start in (0..count).step_by(block) {
        let end = (start + block).min(count);
        let rows: Vec<Result<Vec<f64>, ModelError>> =
            crate::parallel::install(|| (start..end).into_par_iter().map(row).collect());
        let d = centre.map_or(0, |c| c.len());
        let mut xb = Mat::<f64>::zeros(0, 0);
        for (j, r) in rows.into_iter().enumerate() {
            let r = r?;
            if xb.ncols() == 0 {
                xb = Mat::<f64>::zeros(r.len().max(d), end - start);
            }
            let col = column_mut(xb.as_mut(), j);
            col.copy_from_slice(&r);
            if let Some(c) = centre {
                col.iter_mut().zip(c).for_each(|(a, m)| *a -= m);
            }
        }
        f(start, xb.as_ref());
    }
    Ok(())
}

fn sample_mean(x: &Mat<f64>, centre: bool) -> Vec<f64> {
    let mut mean = vec![0.0; x.nrows()];
    if centre {
        for j in 0..x.ncols() {
            mean.iter_mut().zip(column(x.as_ref(), j)).for_each(|(m, v)| *m += v);
        }
        mean.iter_mut().for_each(|m| *m /= x.ncols() as f64);
    }
    mean
}

/// The number of components the truncation keeps out of `variances` (descending).
fn kept(variances: &[f64], total: f64, truncation: Truncation) -> usize {
    match truncation {
        Truncation::Count(k) => k.min(variances.len()),
        Truncation::Variance(f) => {
            let mut acc = 0.0;
            for (i, v) in variances.iter().enumerate() {
                acc += v;
                if acc >= f * total * (1.0 - 1e-12) {
                    return i + 1;
                }
            }
            variances.len()
        }
    }
}

#[allow(clippy::too_many_arguments)] // the pieces of one subspace
fn finish(
    mean: Vec<f64>,
    dirs: &Mat<f64>,
    mut variances: Vec<f64>,
    total: f64,
    k: usize,
    d: usize,
    method: &'static str,
    passes: usize,
) -> Result<(Subspace, PcaStats), ModelError> {
    variances.truncate(k);
    let retained: f64 = variances.iter().sum();
    let mut basis = Vec::with_capacity(d * k);
    for j in 0..k {
        basis.extend_from_slice(column(dirs.as_ref(), j));
    }
    let sub = Subspace {
        mean,
        basis,
        variances,
        noise_variance: ((total - retained).max(0.0)) / (d as f64 - k as f64).max(1.0),
    };
    if sub.basis.iter().any(|x| !x.is_finite()) {
        return Err(ModelError::Numerical("a principal direction is not finite".into()));
    }
    Ok((
        sub,
        PcaStats {
            retained: if total > 0.0 { retained / total } else { 1.0 },
            method,
            passes,
        },
    ))
}
