//! Stage 3: the shape the non-rigid fit starts from: the landmark-aligned
//! template, or the instance of a shape prior fitted to the scan (the
//! person's proportions before any smoothness is traded for data).

use super::RegisterError;
use super::align::Aligned;
use super::template::Template;
use crate::model::prior::{FitTarget, PriorFitBasis, PriorFitOptions, ShapePrior, fitted_landmarks};
use crate::rigid::Similarity;
use crate::spatial::SurfaceIndex;
use nalgebra::Point3;

/// Where the non-rigid fit starts.
#[derive(Clone, Debug, PartialEq)]
pub struct StartShape {
    /// Template topology, scan frame.
    pub positions: Vec<Point3<f64>>,
    /// The factor on the landmark weights that the prior fit found the
    /// landmarks worth ([`crate::model::prior::PriorFit::landmark_trust`];
    /// 1 without a prior). The non-rigid fit applies it too.
    pub landmark_trust: f64,
}

/// The start shape in the scan's frame: `aligned`'s vertices without a
/// prior; with one (on the template's topology), its instance fitted to
/// `scan` and `scan_landmarks` from the alignment. `landmark_weight` scales
/// the prior fit's landmark weights: 1 for annotated landmarks,
/// [`super::DetectionOptions::landmark_weight`] for detected ones.
pub fn start_shape(
    template: &Template,
    prior: Option<&ShapePrior>,
    aligned: &Aligned,
    scan: &SurfaceIndex,
    scan_landmarks: &[Point3<f64>],
    landmark_weight: f64,
) -> Result<StartShape, RegisterError> {
    match prior {
        None => Ok(StartShape {
            positions: aligned.mesh.positions.clone(),
            landmark_trust: 1.0,
        }),
        Some(prior) => {
            Ok(StartPlan::new(template, prior, scan_landmarks, landmark_weight)?.fit(aligned, scan, scan_landmarks))
        }
    }
}

/// The prior fit's iterations, and how many of them on its coarse sample,
/// when some of the template's landmarks have no scan position (51 iBUG
/// points without the jaw, or only those a scan shows): the default's 8
/// fine iterations after 112 coarse ones instead of 52. facebench with only
/// the landmarks each scan shows (`benches/facebench_suite.py
/// --shown-landmarks`), mean visible error: dev 0.855 -> 0.824 mm, its
/// seeds + 7000 0.883 -> 0.855 and + 9000 0.921 -> 0.872 (k11, one view,
/// 1.67 -> 1.36), any pose 1.373 -> 1.350; about 0.6 s more per
/// registration on a slow machine (docs/tuning.md). Measured with the
/// landmark weight ending at 1; with the landmarked fit's weaker ends
/// (0.3, the prior's 0.01, the robust scale's 0.7), dev gives 0.744 and
/// any pose 1.262.
const PARTIAL_LANDMARKS_ITERATIONS: (usize, usize) = (120, 112);

/// The half of [`start_shape`] with a prior that needs no scan: the prior's
/// frame and the fit's basis ([`PriorFitBasis`]). [`super::register`]
/// builds it while the scan is being cleaned.
pub(crate) struct StartPlan<'a> {
    basis: PriorFitBasis<'a>,
    /// Takes the prior's frame onto the template's.
    prior_to_template: Similarity,
}

impl<'a> StartPlan<'a> {
    /// The plan for a fit to landmarks finite where `scan_landmarks` are.
    pub(crate) fn new(
        template: &'a Template,
        prior: &'a ShapePrior,
        scan_landmarks: &[Point3<f64>],
        landmark_weight: f64,
    ) -> Result<StartPlan<'a>, RegisterError> {
        check_topology(prior, template)?;
        // The prior may live in another frame and unit than the template (a
        // model built from registered scans in mm): same topology, so all
        // vertices give the similarity between them.
        let prior_to_template = prior_frame(prior, &template.mesh.positions)?;
        let defaults = PriorFitOptions::default();
        // Fewer landmarks leave more of the face to the surface, and the
        // surface moves it slowly: the fit runs longer on its coarse sample.
        let partial = fitted_landmarks(&template.landmarks, scan_landmarks).len()
            < template.landmarks.iter().filter(|&&v| v != u32::MAX).count();
        let (iterations, coarse_iterations) = if partial {
            PARTIAL_LANDMARKS_ITERATIONS
        } else {
            (defaults.iterations, defaults.coarse_iterations)
        };
        let options = PriorFitOptions {
            landmark_weight: defaults.landmark_weight.map(|w| w * landmark_weight),
            iterations,
            coarse_iterations,
            ..defaults
        };
        Ok(StartPlan {
            basis: PriorFitBasis::new(
                prior,
                &template.mesh.triangles,
                &template.landmarks,
                scan_landmarks,
                &options,
            ),
            prior_to_template,
        })
    }

    /// The prior's instance fitted to `scan` and `scan_landmarks` (the ones
    /// the plan was made for) from the alignment.
    pub(crate) fn fit(&self, aligned: &Aligned, scan: &SurfaceIndex, scan_landmarks: &[Point3<f64>]) -> StartShape {
        let target = FitTarget {
            curves: &[],
            scan,
            landmarks: scan_landmarks,
            edge: aligned.edge,
        };
        let fit = self
            .basis
            .fit(&target, &aligned.transform.then_after(&self.prior_to_template));
        StartShape {
            positions: fit.positions,
            landmark_trust: fit.landmark_trust,
        }
    }
}

/// A prior must have the template's vertex count (and so its topology).
pub(crate) fn check_topology(prior: &ShapePrior, template: &Template) -> Result<(), RegisterError> {
    if prior.mean.len() != template.mesh.vertex_count() {
        return Err(RegisterError::Invalid(format!(
            "the prior has {} vertices, the template {}",
            prior.mean.len(),
            template.mesh.vertex_count()
        )));
    }
    Ok(())
}

/// The similarity taking the prior's frame onto the template's (identity
/// when the prior's mean is the template mesh, as for the built-in pair).
pub(crate) fn prior_frame(prior: &ShapePrior, template: &[Point3<f64>]) -> Result<Similarity, RegisterError> {
    if prior.mean.as_slice() == template {
        return Ok(Similarity::identity());
    }
    crate::rigid::umeyama(&prior.mean, template, None, true)
        .map_err(|e| RegisterError::Invalid(format!("the prior's mean face cannot be aligned to the template: {e}")))
}
