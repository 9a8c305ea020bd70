//! Building a two-PCA model from faces in correspondence (paper §4):
//! identity PCA on the neutral faces, expression PCA on each expressive
//! face's offset from its identity's neutral face.
//!
//! Two ways to the principal directions, both in f64 after centring:
//! - exact: the `N × N` Gram matrix of the centred samples and its eigen
//!   decomposition (the samples held in memory: `8 N d` bytes);
//! - randomized: the range finder of Halko, Martinsson and Tropp (2011)
//!   with power iterations (`2q + 2` passes over the samples), on the
//!   samples in memory when they fit the memory budget, else streamed from
//!   their source block by block (memory `O(d (k + p))` plus one block), so
//!   sets larger than memory build from disk.
//!
//! `Auto` takes the exact way up to 2,000 samples in memory.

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
    /// Exact up to 2,000 samples held in memory, randomized otherwise.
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

/// How the training faces are brought into one frame before the PCA.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Alignment {
    /// Used as given (they already share a frame).
    None,
    /// Generalised Procrustes: rotation and translation of every face onto
    /// the mean neutral face (iterated from the first neutral face).
    Rigid,
    /// As `Rigid` with a scale per face: faces in different units or of
    /// different sizes come to one size (size then leaves the model).
    Similarity,
}

/// Settings of [`build_model`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BuildOptions {
    pub identity: Truncation,
    pub expression: Truncation,
    /// Components of the colour PCA ([`build_colour_model`]).
    pub colour: Truncation,
    pub method: PcaMethod,
    pub expression_origin: ExpressionOrigin,
    /// Procrustes alignment of the faces first (the model is in the frame of
    /// the mean neutral face, which starts at the first neutral face's).
    pub alignment: Alignment,
    /// Samples loaded and processed together.
    pub block_size: usize,
    /// Samples are held in memory (read once) while they take at most this
    /// many bytes as f64, and streamed from their source otherwise (read
    /// once per pass of the randomized method).
    pub memory_budget: usize,
    /// Seed of the randomized method's test matrix.
    pub seed: u64,
}

impl Default for BuildOptions {
    /// 40 + 40 components, as the paper.
    fn default() -> Self {
        BuildOptions {
            identity: Truncation::Count(40),
            expression: Truncation::Count(40),
            colour: Truncation::Count(40),
            method: PcaMethod::Auto,
            expression_origin: ExpressionOrigin::Neutral,
            alignment: Alignment::None,
            block_size: 256,
            memory_budget: 2 << 30,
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
    /// The method of each PCA ("exact" or "randomized").
    pub method: String,
    /// Passes over the data, identity and expression PCA together (1 per PCA when held in memory).
    pub passes: usize,
    pub seconds: f64,
}

/// Loads training face `i` (its vertex positions in template topology).
pub type FaceLoader<'a> = dyn Fn(usize) -> Result<Vec<Point3<f64>>, ModelError> + Sync + 'a;

/// Loads training face `i`'s vertex colours (RGB in [0, 1], one per
/// vertex), `None` when it has none.
pub type ColourLoader<'a> = dyn Fn(usize) -> Result<Option<Vec<[f64; 3]>>, ModelError> + Sync + 'a;

/// What [`build_colour_model`] did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ColourReport {
    /// Neutral faces with colours, the PCA's samples.
    pub samples: usize,
    /// Neutral faces without colours, left out.
    pub without_colour: usize,
    pub components: usize,
    /// Fraction of the colour variance the kept components retain.
    pub retained: f64,
    pub method: String,
}

/// The colour PCA of a training set (the paper's future work): per-vertex
/// RGB in [0, 1] of each identity's neutral face (albedo is the person's,
/// not the expression's; expressive faces are not read), centred at their
/// mean, truncated by `options.colour`. Neutral faces without colours are
/// left out (the report counts them); `None` when fewer than two have
/// colours, so a training set without colour builds a model without it.
/// Set the result as [`MorphableModel::colour`] of the [`build_model`]
/// model of the same faces.
pub fn build_colour_model(
    faces: &[TrainingFace],
    load: &ColourLoader,
    options: &BuildOptions,
) -> Result<Option<(Subspace, ColourReport)>, ModelError> {
    let neutrals: Vec<usize> = (0..faces.len()).filter(|&i| faces[i].expression == "neutral").collect();
    let mut coloured = Vec::new();
    let mut d = None;
    // The colours read to find the coloured faces are kept for the PCA while
    // they take at most a quarter of the memory budget, rather than re-read.
    let mut cache = std::collections::HashMap::<usize, Vec<[f64; 3]>>::new();
    let mut cached_bytes = 0usize;
    for &i in &neutrals {
        if let Some(c) = load(i)? {
            match d {
                None => d = Some(3 * c.len()),
                Some(d) if d != 3 * c.len() => {
                    return Err(ModelError::Training(format!(
                        "face {i} has {} vertex colours, the first coloured neutral face {}",
                        c.len(),
                        d / 3
                    )));
                }
                Some(_) => {}
            }
            coloured.push(i);
            cached_bytes += 24 * c.len();
            if cached_bytes <= options.memory_budget / 4 {
                cache.insert(i, c);
            }
        }
    }
    let Some(d) = d.filter(|_| coloured.len() >= 2) else {
        return Ok(None);
    };
    let rows = |r: usize| -> Result<Vec<f64>, ModelError> {
        let i = coloured[r];
        let c = match cache.get(&i) {
            Some(c) => c.clone(),
            None => load(i)?.ok_or_else(|| ModelError::Training(format!("face {i} lost its colours")))?,
        };
        if 3 * c.len() != d || c.iter().flatten().any(|x| !x.is_finite()) {
            return Err(ModelError::Training(format!("face {i} has unusable colours")));
        }
        Ok(c.into_iter().flatten().collect())
    };
    let (subspace, stats) = pca(&rows, coloured.len(), d, true, options.colour, options)?;
    let report = ColourReport {
        samples: coloured.len(),
        without_colour: neutrals.len() - coloured.len(),
        components: subspace.components(),
        retained: stats.retained,
        method: stats.method.to_string(),
    };
    Ok(Some((subspace, report)))
}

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
    let raw = |i: usize| -> Result<Vec<Point3<f64>>, ModelError> {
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
        Ok(p)
    };
    let transforms = align_faces(faces.len(), &neutrals, &raw, options.alignment)?;
    let checked = |i: usize| -> Result<Vec<f64>, ModelError> {
        let mut p = raw(i)?;
        if let Some(t) = &transforms {
            p.iter_mut().for_each(|q| *q = t[i].apply(q));
        }
        Ok(super::morphable::to_coordinates(&p))
    };
    let identity_rows = |r: usize| checked(neutrals[r]);
    let (identity, id_stats) = pca(&identity_rows, neutrals.len(), d, true, options.identity, options)?;
    // Every offset needs its neutral face: keep the neutral faces in memory
    // when they take at most a quarter of the budget, rather than re-read them.
    let cache: std::collections::HashMap<usize, Vec<f64>> =
        if !pairs.is_empty() && (neutrals.len() as f64) * (d as f64) * 8.0 <= options.memory_budget as f64 / 4.0 {
            let loaded: Vec<Result<(usize, Vec<f64>), ModelError>> =
                crate::parallel::install(|| neutrals.par_iter().map(|&n| checked(n).map(|x| (n, x))).collect());
            loaded.into_iter().collect::<Result<_, _>>()?
        } else {
            std::collections::HashMap::new()
        };
    let expression_rows = |r: usize| -> Result<Vec<f64>, ModelError> {
        let (e, n) = pairs[r];
        let mut x = checked(e)?;
        match cache.get(&n) {
            Some(neutral) => x.iter_mut().zip(neutral).for_each(|(a, b)| *a -= b),
            None => x.iter_mut().zip(checked(n)?).for_each(|(a, b)| *a -= b),
        }
        Ok(x)
    };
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
        method: if pairs.is_empty() {
            format!("identity {}", id_stats.method)
        } else {
            format!("identity {}, expression {}", id_stats.method, ex_stats.method)
        },
        passes: id_stats.passes + ex_stats.passes,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let model = MorphableModel {
        colour: None,
        identity,
        expression,
        triangles,
        landmarks,
        expression_labels: labels.into_iter().collect(),
        provenance: format!(
            "built by morphface {} from {} identities and {} expressive faces: {ki} identity and {ke} expression components (PCA: {})",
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

/// Per face, the transform onto the mean neutral face (generalised
/// Procrustes, two rounds from the first neutral face), or `None` unaligned.
fn align_faces(
    count: usize,
    neutrals: &[usize],
    raw: &(dyn Fn(usize) -> Result<Vec<Point3<f64>>, ModelError> + Sync),
    alignment: Alignment,
) -> Result<Option<Vec<crate::rigid::Similarity>>, ModelError> {
    let with_scale = match alignment {
        Alignment::None => return Ok(None),
        Alignment::Rigid => false,
        Alignment::Similarity => true,
    };
    let fit = |i: usize, reference: &[Point3<f64>]| -> Result<crate::rigid::Similarity, ModelError> {
        crate::rigid::umeyama(&raw(i)?, reference, None, with_scale)
            .map_err(|e| ModelError::Training(format!("aligning face {i}: {e}")))
    };
    let mut reference = raw(neutrals[0])?;
    for _ in 0..2 {
        let moved: Vec<Result<Vec<Point3<f64>>, ModelError>> = crate::parallel::install(|| {
            neutrals
                .par_iter()
                .map(|&i| {
                    let t = fit(i, &reference)?;
                    Ok(raw(i)?.iter().map(|p| t.apply(p)).collect())
                })
                .collect()
        });
        let mut mean = vec![nalgebra::Vector3::zeros(); reference.len()];
        for m in moved {
            for (a, p) in mean.iter_mut().zip(m?) {
                *a += p.coords;
            }
        }
        reference = mean
            .into_iter()
            .map(|a| Point3::from(a / neutrals.len() as f64))
            .collect();
    }
    let all: Vec<Result<crate::rigid::Similarity, ModelError>> =
        crate::parallel::install(|| (0..count).into_par_iter().map(|i| fit(i, &reference)).collect());
    Ok(Some(all.into_iter().collect::<Result<_, _>>()?))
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
    let fits = (count as f64) * (d as f64) * 8.0 <= options.memory_budget as f64;
    let exact = match options.method {
        PcaMethod::Exact => true,
        PcaMethod::Randomized { .. } => false,
        // The Gram matrix's eigen decomposition grows as N³ (1.4 s at 2,000 here).
        PcaMethod::Auto => fits && count <= 2000,
    };
    let mut reads = 0;
    // Samples as the columns of X (d × N), centred, when they fit in memory.
    let mut held: Option<(Mat<f64>, Vec<f64>)> = None;
    if exact || fits {
        let mut x = Mat::<f64>::zeros(d, count);
        stream(
            row,
            count,
            options.block_size.max(1),
            None,
            &mut reads,
            &mut |start, xb| {
                for j in 0..xb.ncols() {
                    column_mut(x.as_mut(), start + j).copy_from_slice(column(xb, j));
                }
            },
        )?;
        let mean = sample_mean(&x, centre);
        for j in 0..count {
            column_mut(x.as_mut(), j)
                .iter_mut()
                .zip(&mean)
                .for_each(|(a, m)| *a -= m);
        }
        held = Some((x, mean));
    }
    if exact {
        // G = Xᵀ X; X v / sqrt(λ) are the directions.
        let (x, mean) = held.expect("loaded above");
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
        return finish(mean, &dirs, variances, total, k, d, "exact", reads);
    }
    let (oversampling, power_iterations) = match options.method {
        PcaMethod::Randomized {
            oversampling,
            power_iterations,
        } => (oversampling, power_iterations),
        // Passes over samples in memory are cheap: as many power iterations
        // as scikit-learn's default; streamed ones cost a read of every face.
        _ => (20, if held.is_some() { 7 } else { 4 }),
    };
    let wanted = match truncation {
        Truncation::Count(k) => k,
        Truncation::Variance(_) => 200,
    }
    .min(count)
    .max(1);
    let l = (wanted + oversampling).min(count);
    let block = options.block_size.max(1);
    // The mean: from memory, or one pass.
    let mean = match &held {
        Some((_, m)) => m.clone(),
        None => {
            let mut mean = vec![0.0; d];
            if centre {
                stream(row, count, block, None, &mut reads, &mut |_, xb| {
                    for j in 0..xb.ncols() {
                        mean.iter_mut().zip(column(xb, j)).for_each(|(m, x)| *m += x);
                    }
                })?;
                mean.iter_mut().for_each(|m| *m /= count as f64);
            }
            mean
        }
    };
    // One pass over the centred samples, from memory or streamed from the source.
    let sweep = |reads: &mut usize, f: &mut dyn FnMut(usize, faer::MatRef<'_, f64>)| -> Result<(), ModelError> {
        match &held {
            Some((x, _)) => {
                f(0, x.as_ref());
                Ok(())
            }
            None => stream(row, count, block, Some(&mean), reads, f),
        }
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(options.seed);
    let omega = Mat::<f64>::from_fn(d, l, |_, _| StandardNormal.sample(&mut rng));
    // Y = X Ω (N × l, the centred samples as the rows of X), with the total sum of squares.
    let mut y = Mat::<f64>::zeros(count, l);
    let mut total = 0.0;
    sweep(&mut reads, &mut |start, xb| {
        total += (0..xb.ncols())
            .map(|j| column(xb, j).iter().map(|v| v * v).sum::<f64>())
            .sum::<f64>();
        let yb = gram_product(xb, omega.as_ref());
        y.subrows_mut(start, xb.ncols()).copy_from(&yb);
    })?;
    let total = total / dof;
    // Z = Xᵀ Q (d × l), accumulated block by block.
    let transpose_times = |q: &Mat<f64>, reads: &mut usize| -> Result<Mat<f64>, ModelError> {
        let mut z = Mat::<f64>::zeros(d, l);
        sweep(reads, &mut |start, xb| {
            z += product(xb, q.subrows(start, xb.ncols()));
        })?;
        Ok(z)
    };
    let mut q = y.qr().compute_thin_Q();
    for _ in 0..power_iterations {
        let z = transpose_times(&q, &mut reads)?.qr().compute_thin_Q();
        let mut y = Mat::<f64>::zeros(count, l);
        let mut fill = |start: usize, xb: faer::MatRef<'_, f64>| {
            let yb = gram_product(xb, z.as_ref());
            y.subrows_mut(start, xb.ncols()).copy_from(&yb);
        };
        match &held {
            Some((x, _)) => fill(0, x.as_ref()),
            None => stream(row, count, block, Some(&mean), &mut reads, &mut fill)?,
        }
        q = y.qr().compute_thin_Q();
    }
    // B = Qᵀ X, i.e. Z = Xᵀ Q = U S Wᵀ: U are the directions, S² / dof the variances.
    let z = transpose_times(&q, &mut reads)?;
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
    finish(mean, &dirs, variances, total, k, d, "randomized", reads)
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
