//! What a registration does, stage by stage, and how hard it holds to what.
//! The measurements behind the defaults are in `docs/tuning.md`.

use super::RegisterError;
use crate::checks::non_negative;
use crate::model::prior::ShapePrior;
use crate::spatial::correspondence::CorrespondenceRules;
use serde::Serialize;

/// The fitting method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Method {
    /// The paper's: smoothness of the deformation gradients with auxiliary normals.
    Laplacian,
    /// Amberg, Romdhani and Vetter's optimal-step NICP: one affine map per
    /// vertex, stiffness on the maps' differences along edges.
    Nicp,
}

/// How the non-rigid fit proceeds, stage by stage. A registration that
/// starts from a fitted shape prior and one that starts from the
/// landmark-aligned template (the plain method) need different ones:
/// [`Schedule::with_prior`] and [`Schedule::without_prior`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Schedule {
    /// Stiffness α of each stage, decreasing.
    pub stiffness: Vec<f64>,
    /// Gauss-Newton iterations per stage (fewer when the mesh stops moving).
    /// The system matrix is factorised once per stage (see the fallback
    /// targets in the fitting loop); each iteration costs new closest
    /// points and three solves.
    pub iterations_per_stage: usize,
    /// Landmark weight γ at the first and the last stage, geometric in between.
    pub landmark_weight: [f64; 2],
    /// Robust (Geman-McClure) weights with this scale, in mean template edges; 0: off.
    pub robust_scale: f64,
    /// Hold the template's neck boundary on the plane it spans at the start.
    pub neck_plane: bool,
    /// Weight of the scan-to-template data term, per unit of scan area
    /// relative to the template-to-scan term (each scan point pulls the
    /// closest point of the template surface); 0: off. It holds parts of the
    /// template on the parts of the scan they should cover, which the
    /// template's own closest points let slide away.
    pub scan_to_template: f64,
}

impl Schedule {
    /// After a prior fit: the fitted instance already has the person's
    /// proportions, placed by the landmarks, so the fit starts fairly loose,
    /// the landmarks are light (annotations carry millimetres of noise that
    /// drag vertices sideways) and the neck plane spanned by the instance is
    /// the person's. Two stages of five iterations: each stage costs a
    /// factorisation, and after the prior fit a third stage no longer pays
    /// for it (facebench with landmarks: the same error to 0.2 µm on dev and
    /// its held-out seeds, 0.09 s less a case; docs/tuning.md).
    pub fn with_prior() -> Schedule {
        Schedule {
            stiffness: vec![100.0, 3.0],
            iterations_per_stage: 5,
            landmark_weight: [1.0, 0.1],
            robust_scale: 1.0,
            neck_plane: true,
            scan_to_template: 0.0,
        }
    }

    /// Without a prior (the plain method): the aligned template has the mean
    /// proportions, so the fit starts much stiffer (the first stages move
    /// the whole head as smoothly as a warp) and takes more iterations per
    /// stage, the landmarks are all that hold the face's parts in place
    /// along the surface, the data term tolerates the larger residuals of
    /// the first stages, the neck plane stays off (the template's neck
    /// boundary is not the person's), and the scan also pulls the template,
    /// which keeps it from sliding off the scanned surface's parts
    /// (facebench dev: 2.036 -> 1.950 mm; the prior path gains 0.01 mm from
    /// it at 30 % more time, so it is off there).
    pub fn without_prior() -> Schedule {
        Schedule {
            stiffness: vec![10000.0, 3000.0, 1000.0, 300.0, 100.0, 30.0, 10.0, 3.0],
            iterations_per_stage: 5,
            landmark_weight: [30.0, 3.0],
            robust_scale: 3.0,
            neck_plane: false,
            scan_to_template: 0.5,
        }
    }

    fn validate(&self, name: &str) -> Result<(), RegisterError> {
        if self.stiffness.is_empty() || self.stiffness.iter().any(|a| !(a.is_finite() && *a > 0.0)) {
            return Err(RegisterError::Invalid(format!(
                "{name}.stiffness needs positive finite values, got {:?}",
                self.stiffness
            )));
        }
        if self.iterations_per_stage == 0 {
            return Err(RegisterError::Invalid(format!(
                "{name}.iterations_per_stage must be at least 1"
            )));
        }
        non_negative(
            &format!("{name}."),
            &[
                ("landmark_weight[0]", self.landmark_weight[0]),
                ("landmark_weight[1]", self.landmark_weight[1]),
                ("robust_scale", self.robust_scale),
                ("scan_to_template", self.scan_to_template),
            ],
        )
        .map_err(RegisterError::Invalid)
    }
}

/// Registration settings. The defaults suit face scans of any unit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RegistrationOptions {
    pub method: Method,
    /// The schedule of a registration that starts from a fitted prior.
    pub with_prior: Schedule,
    /// The schedule of one that starts from the aligned template, or from a
    /// prior of fewer than `with_prior_min_modes` identity modes.
    pub without_prior: Schedule,
    /// The fewest identity modes a prior needs for its fit to be followed by
    /// `with_prior`'s short, loose schedule. A prior of fewer modes (a model
    /// built from a few registered faces: the bootstrapping's second round)
    /// gives a start that lacks the person's proportions, which
    /// `without_prior`'s longer, stiffer schedule still corrects; 0: every
    /// prior takes `with_prior`.
    pub with_prior_min_modes: usize,
    /// Weight β tying the auxiliary normals to the previous iterate's.
    pub normal_weight: f64,
    /// Correspondence rules; the distance limit shrinks from `distance_limit[0]`
    /// to `distance_limit[1]` mean template edges over the stages.
    pub rules: CorrespondenceRules,
    pub distance_limit: [f64; 2],
    /// Drop scan parts farther than this fraction of the IOD from the aligned template.
    pub clean_distance_iod: Option<f64>,
    /// Hold the back of the head to the start shape where the scan has no data.
    pub back_shell: bool,
    /// Match the template's mouth loop to the scan's inner-lip curve (from
    /// landmarks 60-67; open mouths only). Off by default: it folds the lips
    /// of the ICT template, whose mouth hole lies behind the lips' contact line.
    pub mouth_curve: bool,
    /// Weights of the three constraints.
    pub constraint_weight: f64,
    /// Scans much denser than this mean edge (in mean template edges) are
    /// resampled to it before anything else (see
    /// [`crate::mesh::resample::resample_to_edge`]), so that a scan of a
    /// million points costs about what one at this density does. `None`
    /// fits every triangle.
    pub scan_resolution: Option<f64>,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        RegistrationOptions {
            method: Method::Laplacian,
            with_prior: Schedule::with_prior(),
            without_prior: Schedule::without_prior(),
            with_prior_min_modes: 30,
            normal_weight: 1.0,
            rules: CorrespondenceRules::default(),
            distance_limit: [10.0, 4.0],
            clean_distance_iod: Some(0.35),
            back_shell: true,
            mouth_curve: false,
            constraint_weight: 1.0,
            scan_resolution: Some(0.6),
        }
    }
}

impl RegistrationOptions {
    /// The schedule a registration follows: `with_prior` after the fit of a
    /// prior of at least `with_prior_min_modes` identity modes, else
    /// `without_prior`.
    pub fn schedule(&self, prior: Option<&ShapePrior>) -> &Schedule {
        if prior.is_some_and(|p| p.identity.len() >= self.with_prior_min_modes) {
            &self.with_prior
        } else {
            &self.without_prior
        }
    }

    /// Checks that every weight and limit is finite and in range, naming the first that is not.
    pub fn validate(&self) -> Result<(), RegisterError> {
        self.with_prior.validate("with_prior")?;
        self.without_prior.validate("without_prior")?;
        non_negative(
            "",
            &[
                ("normal_weight", self.normal_weight),
                ("distance_limit[0]", self.distance_limit[0]),
                ("distance_limit[1]", self.distance_limit[1]),
                ("constraint_weight", self.constraint_weight),
            ],
        )
        .map_err(RegisterError::Invalid)?;
        // The optional settings, where they are set.
        let set: Vec<(&str, f64)> = [
            ("scan_resolution", self.scan_resolution),
            ("clean_distance_iod", self.clean_distance_iod),
        ]
        .into_iter()
        .filter_map(|(what, v)| Some((what, v?)))
        .collect();
        crate::checks::positive("", &set).map_err(RegisterError::Invalid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::prior::ExpressionKind;
    use nalgebra::Point3;

    fn prior_of(modes: usize) -> ShapePrior {
        ShapePrior {
            mean: vec![Point3::origin(); 4],
            identity: vec![vec![0.0; 12]; modes],
            expressions: Vec::new(),
            expression_kind: ExpressionKind::Gaussian,
        }
    }

    #[test]
    fn priors_of_few_modes_take_the_plain_schedule() {
        let o = RegistrationOptions::default();
        assert_eq!(o.schedule(None), &o.without_prior);
        assert_eq!(o.schedule(Some(&prior_of(7))), &o.without_prior);
        assert_eq!(o.schedule(Some(&prior_of(o.with_prior_min_modes))), &o.with_prior);
        assert_eq!(o.schedule(Some(&prior_of(100))), &o.with_prior);
        let every_prior = RegistrationOptions {
            with_prior_min_modes: 0,
            ..Default::default()
        };
        assert_eq!(every_prior.schedule(Some(&prior_of(0))), &every_prior.with_prior);
    }

    #[test]
    fn optional_settings_out_of_range_are_named() {
        let message = |o: RegistrationOptions| match o.validate() {
            Err(RegisterError::Invalid(m)) => m,
            other => panic!("expected an invalid setting, got {other:?}"),
        };
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let o = RegistrationOptions {
                scan_resolution: Some(bad),
                ..Default::default()
            };
            assert!(message(o).starts_with("scan_resolution must be positive"), "{bad}");
            let o = RegistrationOptions {
                clean_distance_iod: Some(bad),
                ..Default::default()
            };
            assert!(message(o).starts_with("clean_distance_iod must be positive"), "{bad}");
        }
        let unset = RegistrationOptions {
            scan_resolution: None,
            clean_distance_iod: None,
            ..Default::default()
        };
        assert!(unset.validate().is_ok());
    }
}
