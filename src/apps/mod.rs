//! The applications of the paper's section 5 built on registration and the
//! morphable model: reconstruction of occluded parts, compression of faces
//! as coefficients, caricatures. (Denoising is registration itself: the
//! registered template is the smooth version of a noisy scan.)

use crate::mesh::topology::vertex_neighbors;
use crate::model::fit::{FitOptions, ModelFit, fit_mesh};
use crate::model::morphable::{Coefficients, ModelError, MorphableModel};
use nalgebra::Point3;

/// A face with its occluded part replaced by the model.
#[derive(Clone, Debug)]
pub struct Reconstruction {
    /// The reconstructed face: the registered mesh where it was observed,
    /// the model instance where it was not, blended across the seam.
    pub positions: Vec<Point3<f64>>,
    /// The model fitted to the observed vertices (with its posterior).
    pub fit: ModelFit,
    /// Per vertex, the share of the registered mesh in the result (0 on
    /// unobserved vertices, rising to 1 over `blend_rings` rings).
    pub blend: Vec<f64>,
}

/// Reconstructs the occluded parts of a registered face (paper §5.2): fits
/// `model` to the `observed` vertices of `registered` (in the model's
/// topology, e.g. registration's `v_corresp`) and replaces the rest by the
/// fitted instance; across `blend_rings` rings of observed vertices next to
/// the unobserved ones the two are blended smoothly (smoothstep in the ring
/// distance), so no step appears at the seam.
pub fn reconstruct_occluded(
    model: &MorphableModel,
    registered: &[Point3<f64>],
    observed: &[u32],
    blend_rings: usize,
    options: &FitOptions,
) -> Result<Reconstruction, ModelError> {
    let fit = fit_mesh(model, registered, Some(observed), options)?;
    let n = model.vertex_count();
    let mut seen = vec![false; n];
    for &v in observed {
        seen[v as usize] = true;
    }
    // Ring distance of every vertex from the unobserved set (breadth-first).
    let mesh = crate::mesh::TriMesh::new(registered.to_vec(), model.triangles.clone());
    let neighbours = vertex_neighbors(&mesh);
    let mut ring = vec![usize::MAX; n];
    let mut queue = std::collections::VecDeque::new();
    for v in 0..n {
        if !seen[v] {
            ring[v] = 0;
            queue.push_back(v);
        }
    }
    while let Some(v) = queue.pop_front() {
        for &w in neighbours.row(v) {
            let w = w as usize;
            if ring[w] == usize::MAX {
                ring[w] = ring[v] + 1;
                queue.push_back(w);
            }
        }
    }
    let blend: Vec<f64> = ring
        .iter()
        .map(|&r| {
            if r == 0 {
                0.0
            } else if blend_rings == 0 || r >= blend_rings {
                1.0
            } else {
                let t = r as f64 / blend_rings as f64;
                t * t * (3.0 - 2.0 * t)
            }
        })
        .collect();
    let positions = fit
        .positions
        .iter()
        .zip(registered)
        .zip(&blend)
        .map(|((m, r), &w)| if w > 0.0 { m + (r - m) * w } else { *m })
        .collect();
    Ok(Reconstruction { positions, fit, blend })
}

/// One point of a compression curve.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CompressionPoint {
    pub identity_coefficients: usize,
    pub expression_coefficients: usize,
    /// Bytes per face as 32-bit coefficients (a mesh in f32 takes 12 n).
    pub bytes: usize,
    /// Mean vertex distance between the faces and their decoded versions.
    pub mean_error: f64,
    /// Largest vertex distance over all faces.
    pub max_error: f64,
}

/// Encodes a face (model topology) as its first `identity` and
/// `expression` coefficients: the least-squares fit with a negligible
/// prior, i.e. the projection onto the model's span.
pub fn compress(
    model: &MorphableModel,
    face: &[Point3<f64>],
    identity: usize,
    expression: usize,
) -> Result<Coefficients, ModelError> {
    // The prior's shrinkage of a component is σ_j² / (σ_j² + σ²): with σ a
    // thousandth of the smallest σ_j used, every kept coefficient is exact
    // to 1e-6 while the system stays regularised.
    let sd = |s: &crate::model::Subspace, k: usize| s.standard_deviations().into_iter().take(k).collect::<Vec<_>>();
    let scale = sd(&model.identity, identity)
        .into_iter()
        .chain(sd(&model.expression, expression))
        .filter(|&s| s > 0.0)
        .fold(f64::INFINITY, f64::min);
    let scale = if scale.is_finite() { scale } else { 1.0 };
    let fit = fit_mesh(
        model,
        face,
        None,
        &FitOptions {
            identity_components: Some(identity),
            expression_components: Some(expression),
            noise_sd: Some(1e-3 * scale),
            ..FitOptions::default()
        },
    )?;
    Ok(fit.coefficients)
}

/// The face that `coefficients` encode.
pub fn decompress(model: &MorphableModel, coefficients: &Coefficients) -> Result<Vec<Point3<f64>>, ModelError> {
    model.instance(coefficients)
}

/// Compression error of `faces` for each (identity, expression) coefficient count.
pub fn compression_curve(
    model: &MorphableModel,
    faces: &[Vec<Point3<f64>>],
    counts: &[(usize, usize)],
) -> Result<Vec<CompressionPoint>, ModelError> {
    counts
        .iter()
        .map(|&(ki, ke)| {
            let (mut sum, mut count, mut worst) = (0.0, 0usize, 0.0f64);
            for f in faces {
                let c = compress(model, f, ki, ke)?;
                let d = decompress(model, &c)?;
                for (a, b) in d.iter().zip(f) {
                    let e = (a - b).norm();
                    sum += e;
                    worst = worst.max(e);
                }
                count += f.len();
            }
            Ok(CompressionPoint {
                identity_coefficients: ki.min(model.identity.components()),
                expression_coefficients: ke.min(model.expression.components()),
                bytes: 4 * (ki.min(model.identity.components()) + ke.min(model.expression.components())),
                mean_error: sum / count.max(1) as f64,
                max_error: worst,
            })
        })
        .collect()
}

/// Caricature of a registered face against the template it was registered
/// from: `template + k (registered − template)` (k > 1 exaggerates, k < 1
/// attenuates, k = 0 gives the template).
pub fn caricature(
    template: &[Point3<f64>],
    registered: &[Point3<f64>],
    k: f64,
) -> Result<Vec<Point3<f64>>, ModelError> {
    if template.len() != registered.len() {
        return Err(ModelError::VertexCount {
            got: registered.len(),
            expected: template.len(),
        });
    }
    if !k.is_finite() {
        return Err(ModelError::Invalid(format!("caricature factor {k} is not finite")));
    }
    Ok(template.iter().zip(registered).map(|(t, r)| t + (r - t) * k).collect())
}

/// Caricature in the model: the identity's distance from the mean face
/// scaled by `k`, the expression kept.
pub fn model_caricature(coefficients: &Coefficients, k: f64) -> Coefficients {
    Coefficients {
        identity: coefficients.identity.iter().map(|a| a * k).collect(),
        expression: coefficients.expression.clone(),
        colour: coefficients.colour.clone(),
    }
}
