//! Finding the face in a scan without landmarks: its units, its pose and
//! the template's landmarks on it.
//!
//! 1. **Units**: the template is scaled by the power of ten that brings its
//!    extent nearest the scan's (a scan in mm, cm or m), or by the extent
//!    ratio itself when no power of ten is near (unknown units).
//! 2. **Pose**: a global search over rotations. The template's face (its
//!    front, within about an inter-ocular distance of the nose tip) is
//!    turned to look along directions spread over the sphere, at several
//!    roll angles, placed three ways: its nose tip on the scan's most
//!    forward point in that direction, its head's centre on the scan's, or
//!    its face's centre on the scan's. Each start is refined by
//!    point-to-plane ICP on a subsample of the scan and scored by the
//!    fraction of face points with a scan point close by whose normal
//!    agrees. The best starts are refined further, the scale with them, and
//!    (in a known unit) once more at the unit's size: a head's size prior
//!    ranks the two.
//! 3. **Shape**: the shape prior (when there is one) fitted from that pose,
//!    without landmarks.
//! 4. **Landmarks**: the fitted face's landmark vertices; one the scan does
//!    not show (farther from it than a fraction of the IOD) is NaN.
//!
//! A scan in which no start covers enough of the face is refused
//! ([`RegisterError::NoFace`]), and so is one where two far-apart poses
//! score alike ([`RegisterError::SeveralFaces`]): a confident wrong
//! registration is worse than none.

use super::lips;
use super::start::{check_topology, prior_frame};
use super::{RegisterError, Template};
use crate::face;
use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::model::prior::{FitTarget, PriorFitOptions, ShapePrior, fit_prior};
use crate::rigid::Similarity;
use crate::schedule::{geometric, progress};
use crate::spatial::{PointIndex, SurfaceIndex};
use nalgebra::{Point3, Rotation3, SMatrix, SVector, Unit, Vector3};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// Settings of [`detect_landmarks`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DetectionOptions {
    /// Directions the face may look along, spread evenly over the sphere.
    pub directions: usize,
    /// Roll angles about each direction.
    pub rolls: usize,
    /// Every start is refined by `coarse_iterations` of ICP on
    /// `coarse_points` scan points (a subsample); the best `coarse_kept`
    /// by `search_iterations` more on `search_points`.
    pub coarse_points: usize,
    pub coarse_iterations: usize,
    pub coarse_kept: usize,
    /// The share of the starts (at least `coarse_kept`) that go on after
    /// the first half of the coarse iterations (rounded down), the best
    /// scoring there; 1: all. Most starts are hopeless from their first
    /// steps, and the first steps are the costly ones (no nearby answer
    /// bounds the query yet). facebench without landmarks: a quarter leaves
    /// dev, any pose and their seeds + 7000 and + 9000 as they were, but
    /// for p12 (3.50 -> 3.48 mm) and two gross failures (k10 and k08 at
    /// seeds + 9000, 59 -> 30 and 10.6 -> 11.6 mm, both flagged
    /// uncertain), in about 0.1 s less; a tenth sends p10 astray (6.0 ->
    /// 27.6 mm; docs/tuning.md).
    pub coarse_halfway_kept: f64,
    pub search_points: usize,
    pub search_iterations: usize,
    /// The best this many distinct poses are refined further, with scale,
    /// on `refine_points` scan points.
    pub refine_candidates: usize,
    pub refine_points: usize,
    /// ICP iterations of each refinement. The prior fit that follows moves
    /// the pose too, and 12 measure about as 20 did in 0.05-0.07 s less
    /// (facebench without landmarks: dev 1.138 against 1.140 mm, any pose
    /// 4.02 against 3.99, their seeds + 7000 1.186 against 1.180 and 2.49
    /// against 2.54; detected landmarks on any pose 3.61 against 3.45 mm,
    /// on its seeds + 7000 2.46 against 2.58).
    pub refine_iterations: usize,
    /// Distance at which a scan point stops counting as on the template,
    /// as a fraction of the template's inter-ocular distance.
    pub tolerance_iod: f64,
    /// A face needs at least this score (the scan's share on the template).
    pub min_score: f64,
    /// Relative standard deviation of a head's size about the template's,
    /// in the candidates' ranking when the scan's unit is a power of ten of
    /// the template's (a guess from its extent; none for other units).
    pub size_sd: f64,
    /// A second pose more than an IOD from the best that scores this
    /// fraction of the best, on scan points of which more than
    /// `second_face_new` the best pose leaves off the template, is a second face.
    pub second_face_ratio: f64,
    pub second_face_new: f64,
    /// A pose more than an IOD from the best that scores this fraction of
    /// the best, on any scan points, makes the face ambiguous (facebench's
    /// faces in any pose: at most 0.92).
    pub ambiguous_ratio: f64,
    /// A landmark farther than this from the scan (fraction of the IOD) is not shown.
    pub shown_distance_iod: f64,
    /// What the detected landmarks weigh in the non-rigid fit that follows,
    /// relative to annotated ones. They are the fitted face's own reading
    /// of the scan, no information the surface does not hold, and their
    /// millimetres of bias pulled the fits sideways while a second prior
    /// fit read them too (facebench dev without landmarks: 1.325 mm at 1,
    /// 1.269 at 0.1, 1.270 at 0.03). Since the registration starts from
    /// the detection's face, the weight barely matters (1.140 mm at 0.3,
    /// 0.1 and 0.03).
    pub landmark_weight: f64,
    /// A face coverage ([`Detection::face_coverage`]) below this makes the
    /// detection `uncertain`. On facebench's any-pose suite and its seeds +
    /// 7000, six scans from behind the head register 2.6-14 mm off. Five
    /// of them cover 0.005-0.25 (h15, 2.6 mm off, at 0.249) and one (p04,
    /// 5 mm) 0.35. Every other scan covers 0.29 or more (p06, 1.1 mm off, at
    /// 0.293), the real scans 0.90-0.94.
    pub uncertain_coverage: f64,
    /// A detection is also `uncertain` when the face coverage is below
    /// `uncertain_margin_coverage` and the best pose an IOD away
    /// ([`Detection::runner_up_score`]) scores within `uncertain_margin` of
    /// the best: a partial scan that fits nearly as well in a second pose
    /// ([`Detection::ambiguous_pose`]). On facebench's any-pose suite and
    /// its seeds + 7000 and + 9000 (48 scans), that adds scans from behind
    /// that cover 0.28-0.40 and register 2.8-10.6 mm off (margins
    /// 0.068-0.105: p04, p15 and k08, a face turned 155° away). The scans
    /// registered within 1.5 mm with margins under 0.11 cover 0.90 or more.
    pub uncertain_margin: f64,
    pub uncertain_margin_coverage: f64,
    /// The prior fit's robust scale narrows to `prior_fit.robust_scale[1]`,
    /// and narrows further in front of the face by
    /// `prior_fit.front_robust_factor`, only when the template at the
    /// found pose covers at least this share of the face (measured as
    /// [`Detection::face_coverage`]); below it the scale stays at
    /// `robust_scale[0]`, the same on both sides. The tight end keeps hair and
    /// the like off a face the scan shows, but a scan from behind gives
    /// the fit few face points, and it dropped them. facebench without
    /// landmarks, dev / any pose / their seeds + 7000, with `robust_scale`
    /// 1 to 0.6: 0.972 / 3.723 / 0.965 / 2.262 mm with the scale wide for
    /// every scan; 0.937 / 4.040 / 0.948 / 2.242 tight for every scan (p11
    /// 5.9 -> 9.0 mm, p14 4.4 -> 6.5); 0.937 / 3.731 / 0.948 / 2.254 at
    /// 0.4 (the scans from behind cover 0.00-0.35 at their pose, p01
    /// 0.59). James's inner 51 / FLAME, % of the pupils' IOD: 6.15 / 5.82
    /// wide, 6.07 / 5.63 at 0.4.
    pub tight_robust_coverage: f64,
    /// The prior fit after the search reads the scan resampled to this many
    /// mean template edges, as the registration does
    /// ([`super::RegistrationOptions::scan_resolution`]); `None`: as it is.
    /// A dense scan's surface index then costs a fraction of the raw one's.
    pub scan_resolution: Option<f64>,
    /// The prior fit that reads the shape off the scan from the found pose.
    /// Twice the registration's iterations: without landmarks only the
    /// surface moves the face, and it moves it slowly (facebench, mean
    /// visible error of the registration that follows, at 60 / 120
    /// iterations: any pose 4.22 / 3.88 mm, its held-out seeds without the
    /// crop that shows 33 face vertices 1.90 / 1.51; upright scans lose a
    /// little: dev 1.202 / 1.226, held-out 1.513 / 1.574). It costs about
    /// 0.12 s. Its prior ends weak for the shape (`noise_iod` 0.04 to
    /// 0.01: the identity and the detail fit closest) and stronger for the
    /// expression (`expression_noise_iod` 0.04 to 0.025). With the
    /// expression as weak, a neutral real face is fitted with its brows
    /// raised and its eyes narrowed: the blendshapes take the person's own
    /// shape, which facebench's faces, drawn from the same model, never ask
    /// of them. Mean visible error without landmarks on facebench dev /
    /// any pose / their seeds + 7000, and feature-point error (% of the
    /// pupils' IOD) of James's inner 51 and the FLAME scan, with one
    /// schedule 0.04 to 0.02: 1.022 / 3.753 / 1.034 / 2.355 mm, 6.11 /
    /// 5.94 %; one 0.04 to 0.01: 0.919 / 3.559 / 0.909 / 2.258, 6.66 /
    /// 6.37; 0.04 to 0.01 with the expression's to 0.025: 0.972 / 3.723 /
    /// 0.965 / 2.262, 6.15 / 5.82; to 0.03: 0.997 / 3.969 (a scan from
    /// behind slid off) / 0.993 / 2.247, 6.07 / 5.66. Its robust scale
    /// ends at 0.6 edges for a scan that shows the face, at 1 for one
    /// that does not (see `tight_robust_coverage`). For a scan that shows
    /// the face, the scan points in front of it (hair, a hand) have a
    /// robust scale 0.75 times that of the points behind it
    /// (`front_robust_factor`). Against symmetric weights, on the same
    /// suites and scans: 0.952 / 2.377 / 0.945 / 2.254 mm and 6.07 / 5.68 %
    /// become 0.927 / 2.326 / 0.943 / 2.304 and 5.90 / 5.48 (the hair
    /// cases d05 1.48 -> 1.00, p05 1.16 -> 0.81, p12 4.07 -> 3.51; the
    /// sphere over an eye, h08, 1.86 -> 2.61); at 0.85, 0.926 / 2.337 /
    /// 0.947 / 2.263 and 6.03 / 5.66. Its last 48 iterations read the
    /// fine sample (every 4th vertex), 72 the coarse one: with only 16
    /// fine, dev / its seeds + 7000 / + 9000 gave 0.918 / 0.917 / 0.907
    /// mm against 0.886 / 0.897 / 0.894, at 0.07-0.26 s more
    /// (docs/tuning.md).
    pub prior_fit: PriorFitOptions,
    /// Where the scan shows a gap between the lips at the found pose (an
    /// open mouth), the prior fit keeps the template's inner-lip landmarks
    /// (iBUG 61-63 and 65-67) within reach of the gap's upper and lower
    /// rims ([`Detection::lips_from_mouth_opening`] says whether it did;
    /// `register::lips`). Without them a fit may slide the lips shut over
    /// the opening, where no scan holds them. facebench without landmarks,
    /// mean visible error, without / with the rims: dev 0.927 / 0.934 mm
    /// (d16, the random tangential field, 1.42 -> 1.52: the lips' vertices
    /// join the fit's sample), its seeds + 7000 0.943 / 0.943, seeds + 9000
    /// 1.147 / 1.061 (k13, a fearful face fitted with its mouth shut, 2.27
    /// -> 0.81); any pose 2.326 / 2.327, its seeds + 7000 2.304 / 2.304 and
    /// + 9000 5.383 / 5.383. The real scans' mouths are closed and unchanged.
    pub lips_from_mouth_opening: bool,
}

impl Default for DetectionOptions {
    fn default() -> Self {
        DetectionOptions {
            directions: 48,
            rolls: 8,
            coarse_points: 150,
            coarse_iterations: 4,
            coarse_kept: 96,
            coarse_halfway_kept: 0.25,
            search_points: 400,
            search_iterations: 8,
            refine_candidates: 8,
            refine_points: 2000,
            refine_iterations: 12,
            tolerance_iod: 0.08,
            min_score: 0.2,
            size_sd: 0.2,
            second_face_ratio: 0.5,
            second_face_new: 0.6,
            ambiguous_ratio: 0.97,
            shown_distance_iod: 0.08,
            landmark_weight: 0.1,
            uncertain_coverage: 0.27,
            uncertain_margin: 0.11,
            uncertain_margin_coverage: 0.5,
            tight_robust_coverage: 0.4,
            scan_resolution: Some(0.6),
            prior_fit: PriorFitOptions {
                iterations: 120,
                coarse_iterations: 72,
                noise_iod: [0.04, 0.01],
                expression_noise_iod: Some([0.04, 0.025]),
                // Its only landmarks are the inner lips' rims, which pull
                // only from beyond their tolerance; the registration's weaker
                // end (0.3) was measured for annotated landmarks, this fit
                // at 1.
                landmark_weight: [10.0, 1.0],
                robust_scale: [1.0, 0.6],
                front_robust_factor: 0.75,
                pose_iterations: 20,
                ..PriorFitOptions::default()
            },
            lips_from_mouth_opening: true,
        }
    }
}

/// What [`detect_landmarks`] found.
#[derive(Clone, Debug, Serialize)]
pub struct Detection {
    /// One point per template landmark, in the scan's frame and units; NaN
    /// where the scan does not show it (or the template has no such vertex).
    #[serde(skip)]
    pub landmarks: Vec<Point3<f64>>,
    /// The same, the hidden ones included: the fitted face's guess of them.
    #[serde(skip)]
    pub fitted_landmarks: Vec<Point3<f64>>,
    /// The fitted face in the template's topology, the scan's frame and
    /// units: the prior's instance, or the posed template without a prior.
    #[serde(skip)]
    pub face: Vec<Point3<f64>>,
    /// Per landmark in [0, 1]: the pose's score times the face coverage,
    /// lowered by the landmark's distance from the scan (0 where it is NaN).
    pub confidence: Vec<f64>,
    /// Takes the template's frame to the scan's.
    #[serde(skip)]
    pub pose: Similarity,
    /// Scan units per template unit: the units guess, and the fitted scale.
    pub scale_guess: f64,
    pub scale: f64,
    /// The scan's share on the template at the best pose (a kernel of the
    /// distances, in [0, 1]), and at the best pose at least an IOD away
    /// from it (0 when none).
    pub score: f64,
    pub runner_up_score: f64,
    /// The share of the face (the template's vertices within an IOD of the
    /// nose tip) that the scan shows, at the fitted face: near 0 for a scan
    /// of the back or top of a head, whose pose and landmarks are guesses
    /// (the per-landmark `confidence` includes it).
    pub face_coverage: f64,
    /// The scan shows part of the face only, and a second pose an IOD away
    /// fits it nearly as well ([`DetectionOptions::uncertain_margin`]).
    pub ambiguous_pose: bool,
    /// The face coverage is below [`DetectionOptions::uncertain_coverage`],
    /// or the pose is ambiguous: the pose and landmarks are no more than a
    /// guess (the registration still runs; callers should treat its result
    /// as such).
    pub uncertain: bool,
    /// Starts searched.
    pub starts: usize,
    /// Whether the landmarks come from a fitted prior or the rigidly placed template.
    pub prior_fitted: bool,
    /// Whether the prior fit read the inner lips off the rim of the scan's
    /// mouth opening ([`DetectionOptions::lips_from_mouth_opening`]).
    pub lips_from_mouth_opening: bool,
    pub seconds: f64,
}

/// A pose hypothesis and its score.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    pose: Similarity,
    score: f64,
    /// The score weighted by the size prior, which orders the final poses.
    rank: f64,
}

/// Points spread evenly over the unit sphere (Fibonacci lattice).
fn sphere_directions(count: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / count as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vector3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// The rotation turning `from` onto `to` (both unit), including the antipodal case.
fn rotation_onto(from: &Vector3<f64>, to: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::rotation_between(from, to).unwrap_or_else(|| {
        let axis = if from.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let axis = Unit::new_normalize(from.cross(&axis));
        Rotation3::from_axis_angle(&axis, std::f64::consts::PI)
    })
}

/// Scan points with their normals (a subsample of the scan's vertices).
struct ScanPoints {
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
}

impl ScanPoints {
    fn every(&self, count: usize) -> ScanPoints {
        let stride = self.points.len().div_ceil(count).max(1);
        ScanPoints {
            points: self.points.iter().step_by(stride).copied().collect(),
            normals: self.normals.iter().step_by(stride).copied().collect(),
        }
    }
}

/// How far the search's ICP pairs a scan point with a template vertex at
/// its first step, in the template's IOD (the reach shrinks to a tenth of
/// the IOD over the steps).
const SEARCH_REACH_IOD: f64 = 0.5;

/// The template's surface in its own frame: the scan is moved onto it, so
/// that what the scan shows, face or back of the head, is what is matched
/// (a scan may show the face from behind or barely at all), and scan parts
/// the template lacks (shoulders, hair, hands) count the same against
/// every pose.
struct TemplateSurface {
    index: PointIndex,
    normals: Vec<Vector3<f64>>,
}

/// Each scan point's nearest template vertex at the last ICP step (`None`:
/// none within that step's reach, or no step yet): the next query's hint.
/// The pose moves little from one step to the next, and the hint's distance
/// bounds the query's ball (the search's queries are most of its time).
type Hints = Vec<Option<u32>>;

/// A pose hypothesis with its ICP's [`Hints`] on the sample it was refined on.
struct Refined {
    pose: Similarity,
    hints: Hints,
}

impl TemplateSurface {
    /// The distance of scan point `p` (normal `m`) to the template under
    /// pose `q` (scan to template frame), when it lies on it: within
    /// `tolerance` and with normals that agree in either orientation (the
    /// scan's winding is unknown).
    /// `hint`, when given, is a vertex probably near (it changes no answer).
    fn on_template(
        &self,
        q: &Similarity,
        p: &Point3<f64>,
        m: &Vector3<f64>,
        tolerance: f64,
        hint: Option<u32>,
    ) -> Option<f64> {
        let moved = q.apply(p);
        let (j, d) = match hint {
            Some(hint) => self.index.nearest_within_hinted(&moved, tolerance, hint),
            None => self.index.nearest_within(&moved, tolerance),
        }?;
        (q.apply_vector(m).dot(&self.normals[j as usize]).abs() > 0.7).then_some(d)
    }

    /// Scores a pose `q` in [0, 1]: the mean over scan points of
    /// `1 − (d / tolerance)²` for those on the template, 0 for the others.
    /// `hints` are the ICP's that ended at `q` on `scan`, or empty.
    fn score(&self, q: &Similarity, scan: &ScanPoints, tolerance: f64, hints: &[Option<u32>]) -> f64 {
        let total: f64 = scan
            .points
            .iter()
            .zip(&scan.normals)
            .enumerate()
            .filter_map(|(i, (p, m))| self.on_template(q, p, m, tolerance, hints.get(i).copied().flatten()))
            .map(|d| 1.0 - (d / tolerance).powi(2))
            .sum();
        total / scan.points.len() as f64
    }

    /// Which scan points a pose puts on the template (the score's support).
    fn explained(&self, q: &Similarity, scan: &ScanPoints, tolerance: f64) -> Vec<bool> {
        scan.points
            .iter()
            .zip(&scan.normals)
            .map(|(p, m)| self.on_template(q, p, m, tolerance, None).is_some())
            .collect()
    }

    /// Point-to-plane ICP of the scan points onto the template from `q`:
    /// pairs within a distance that shrinks from `far` to `near`, with
    /// agreeing normals; the scale is updated too, within `scale_bounds`,
    /// when they are given.
    fn refine(
        &self,
        q: Similarity,
        scan: &ScanPoints,
        iterations: usize,
        far: f64,
        near: f64,
        scale_bounds: Option<(f64, f64)>,
    ) -> Refined {
        let start = Refined {
            pose: q,
            hints: Vec::new(),
        };
        self.refine_steps(start, scan, 0..iterations, iterations, far, near, scale_bounds)
    }

    /// Iterations `steps` of [`refine`](Self::refine)'s `iterations`, from
    /// `start`'s pose and hints (on `scan`; empty: none yet).
    #[allow(clippy::too_many_arguments)]
    fn refine_steps(
        &self,
        start: Refined,
        scan: &ScanPoints,
        steps: std::ops::Range<usize>,
        iterations: usize,
        far: f64,
        near: f64,
        scale_bounds: Option<(f64, f64)>,
    ) -> Refined {
        let template = self.index.points();
        let Refined {
            pose: mut q,
            hints: mut last,
        } = start;
        last.resize(scan.points.len(), None);
        for it in steps {
            let limit = geometric([far, near], progress(it, iterations));
            let moved: Vec<Point3<f64>> = scan.points.iter().map(|p| q.apply(p)).collect();
            // Unknowns: rotation (small angles), translation and a relative
            // scale change about the pairs' centre, lengths in `near` units so
            // that the system is equally well scaled in any unit.
            let mut pairs: Vec<(usize, u32)> = Vec::with_capacity(moved.len());
            for (i, (p, m)) in moved.iter().zip(&scan.normals).enumerate() {
                last[i] = match last[i] {
                    Some(hint) => self.index.nearest_within_hinted(p, limit, hint),
                    None => self.index.nearest_within(p, limit),
                }
                .map(|(j, _)| j);
                if let Some(j) = last[i] {
                    if q.apply_vector(m).dot(&self.normals[j as usize]).abs() >= 0.5 {
                        pairs.push((i, j));
                    }
                }
            }
            if pairs.len() < 12 {
                break;
            }
            let centre = pairs.iter().map(|&(i, _)| moved[i].coords).sum::<Vector3<f64>>() / pairs.len() as f64;
            let mut a = SMatrix::<f64, 7, 7>::zeros();
            let mut b = SVector::<f64, 7>::zeros();
            for &(i, j) in &pairs {
                let n = self.normals[j as usize];
                let r = (moved[i].coords - centre) / near;
                let residual = (moved[i] - template[j as usize]).dot(&n) / near;
                let rn = r.cross(&n);
                let jac = SVector::<f64, 7>::from_column_slice(&[rn.x, rn.y, rn.z, n.x, n.y, n.z, r.dot(&n)]);
                a += jac * jac.transpose();
                b -= jac * residual;
            }
            // Damping keeps the step sane where the pairs leave a direction
            // free (a flat patch); without scale bounds δ is pinned.
            let trace = a.trace() / 7.0;
            for k in 0..7 {
                a[(k, k)] += 1e-6 * trace;
            }
            if scale_bounds.is_none() {
                a[(6, 6)] += 1e6 * trace.max(1.0);
            }
            let Some(x) = a.cholesky().map(|c| c.solve(&b)) else {
                break;
            };
            let rotation = Rotation3::new(Vector3::new(x[0], x[1], x[2]));
            let scale = match scale_bounds {
                Some((lo, hi)) => (q.scale * (1.0 + x[6])).clamp(lo, hi) / q.scale,
                None => 1.0,
            };
            // p ↦ centre + scale R (p − centre) + t
            let step = Similarity {
                scale,
                rotation,
                translation: centre - rotation * centre * scale + Vector3::new(x[3], x[4], x[5]) * near,
            };
            q = step.then_after(&q);
        }
        Refined { pose: q, hints: last }
    }
}

/// Finds the face in `scan` (any frame, orientation and unit) and returns
/// the template's landmarks on it, in the template's landmark order. With a
/// `prior` (on the template's topology) the landmarks are read off the prior
/// fitted to the scan; without one, off the rigidly placed template.
pub fn detect_landmarks(
    template: &Template,
    prior: Option<&ShapePrior>,
    scan: &TriMesh,
    options: &DetectionOptions,
) -> Result<Detection, RegisterError> {
    let t_start = Instant::now();
    scan.validate().map_err(RegisterError::Scan)?;
    template.mesh.validate().map_err(RegisterError::Template)?;
    if let Some(p) = prior {
        check_topology(p, template)?;
    }
    if options.directions == 0
        || options.rolls == 0
        || options.coarse_kept == 0
        || options.refine_candidates == 0
        || options
            .coarse_points
            .min(options.search_points)
            .min(options.refine_points)
            < 12
    {
        return Err(RegisterError::Invalid(
            "detection needs at least one direction, roll and candidate, and 12 scan points per stage".into(),
        ));
    }
    crate::checks::positive(
        "",
        &[
            ("tolerance_iod", options.tolerance_iod),
            ("min_score", options.min_score),
            ("size_sd", options.size_sd),
            ("second_face_ratio", options.second_face_ratio),
            ("second_face_new", options.second_face_new),
            ("ambiguous_ratio", options.ambiguous_ratio),
            ("shown_distance_iod", options.shown_distance_iod),
            ("landmark_weight", options.landmark_weight),
            ("uncertain_coverage", options.uncertain_coverage),
            ("uncertain_margin", options.uncertain_margin),
            ("uncertain_margin_coverage", options.uncertain_margin_coverage),
            ("tight_robust_coverage", options.tight_robust_coverage),
            ("coarse_halfway_kept", options.coarse_halfway_kept),
        ],
    )
    .map_err(RegisterError::Invalid)?;
    options
        .prior_fit
        .validate()
        .map_err(|e| RegisterError::Invalid(format!("prior_fit: {e}")))?;
    let tpos = &template.mesh.positions;
    let landmark = |l: usize| {
        template
            .landmarks
            .get(l)
            .filter(|&&v| v != u32::MAX)
            .map(|&v| tpos[v as usize])
    };
    let (Some(nose), Some(_), Some(_)) = (
        landmark(face::NOSE_TIP),
        landmark(face::RIGHT_EYE_OUTER),
        landmark(face::LEFT_EYE_OUTER),
    ) else {
        return Err(RegisterError::Invalid(
            "landmark detection needs the template's nose tip (30) and outer eye corners (36, 45)".into(),
        ));
    };
    let iod_t = crate::face::inter_ocular_distance(&template.landmark_points(tpos));
    if !(iod_t.is_finite() && iod_t > 0.0) {
        return Err(RegisterError::Invalid("the template's eye landmarks coincide".into()));
    }
    let tnormals = vertex_normals(&template.mesh, NormalWeighting::Angle);
    // The face: the template's vertices within an IOD of the nose tip; its
    // forward direction, their mean normal.
    let face_region: Vec<usize> = (0..tpos.len()).filter(|&i| (tpos[i] - nose).norm() < iod_t).collect();
    let forward = face_region
        .iter()
        .map(|&i| tnormals[i])
        .sum::<Vector3<f64>>()
        .try_normalize(0.0)
        .ok_or_else(|| RegisterError::Invalid("the template's face has no forward direction".into()))?;
    // The search's queries, most of its time, mostly miss from the poses far
    // off. Cells of 0.07 IOD: on dev and dev_any_pose.json's 32 scans the
    // search took a median of 0.62 s without the grid and 0.50 s with it,
    // its 0.02 s included (0.1 / 0.05 IOD: 0.51 / 0.51 s), and found the
    // same landmarks to the bit. A little beyond the reach, so that
    // rounding in the ICP's schedule never leaves its first step outside.
    let index = PointIndex::new(tpos).map_err(RegisterError::Template)?.with_grid(
        0.07 * iod_t,
        1.01 * SEARCH_REACH_IOD * iod_t,
        1 << 21,
    );
    let surface = TemplateSurface {
        index,
        normals: tnormals,
    };

    // The scan's points with normals.
    let snormals = vertex_normals(scan, NormalWeighting::Angle);
    let usable: Vec<usize> = (0..scan.vertex_count())
        .filter(|&i| snormals[i] != Vector3::zeros())
        .collect();
    if usable.len() < 12 {
        return Err(RegisterError::NoFace { score: 0.0 });
    }
    let all = ScanPoints {
        points: usable.iter().map(|&i| scan.positions[i]).collect(),
        normals: usable.iter().map(|&i| snormals[i]).collect(),
    };
    let search_scan = all.every(options.search_points);
    let coarse_scan = all.every(options.coarse_points);
    let refine_scan = all.every(options.refine_points);

    // 1. Units from the extents (bounding-box diagonals).
    let diagonal =
        |pts: &[Point3<f64>]| crate::mesh::geometry::points_bounding_box(pts).map_or(0.0, |(lo, hi)| (hi - lo).norm());
    let ratio = diagonal(&all.points) / diagonal(tpos);
    if !(ratio.is_finite() && ratio > 0.0) {
        return Err(RegisterError::NoFace { score: 0.0 });
    }
    // Faces differ in size by about ±20 %; an extent ratio, by more (a
    // face crop, a scan with shoulders). A guess whose refined scale ends
    // on a bound was the wrong unit: the next one in that direction is tried.
    // Scans show less than the template's whole head more often than more
    // (facebench: 0.3 to 1.2 of its extent), hence the 0.8.
    let nominal = (ratio / 0.8).log10();
    let decade = nominal.round();
    let snapped = (nominal - decade).abs() < 0.3;
    let (first_guess, spread, step) = if snapped {
        (10f64.powf(decade), 1.25, 10.0)
    } else {
        (ratio, 1.6, 2.5)
    };

    // 2. The global search, for one scale guess: the refined poses, best first.
    let scan_centre = all.points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / all.points.len() as f64;
    let template_centre = tpos.iter().map(|p| p.coords).sum::<Vector3<f64>>() / tpos.len() as f64;
    let face_centre = face_region.iter().map(|&i| tpos[i].coords).sum::<Vector3<f64>>() / face_region.len() as f64;
    let tolerance = options.tolerance_iod * iod_t;
    // The nose tip of a pose, in the scan's frame.
    let nose_of = |c: &Candidate| c.pose.inverse().apply(&nose);
    let directions = sphere_directions(options.directions);
    let search = |scale_guess: f64| -> Vec<Candidate> {
        let starts: Vec<Similarity> = directions
            .iter()
            .flat_map(|&d| {
                // The nose on the scan's most forward point along d (past the
                // top half-percent, which spikes may hold).
                let mut along: Vec<f64> = search_scan.points.iter().map(|p| p.coords.dot(&d)).collect();
                let k = (((along.len() as f64) * 0.995) as usize).min(along.len() - 1);
                let (_, &mut h, _) = along.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
                let tip = search_scan
                    .points
                    .iter()
                    .min_by(|a, b| (a.coords.dot(&d) - h).abs().total_cmp(&(b.coords.dot(&d) - h).abs()))
                    .copied()
                    .unwrap_or(Point3::from(scan_centre));
                let turn = rotation_onto(&forward, &d);
                (0..options.rolls).flat_map(move |r| {
                    let roll = Rotation3::from_axis_angle(
                        &Unit::new_normalize(d),
                        2.0 * std::f64::consts::PI * r as f64 / options.rolls as f64,
                    );
                    let rotation = roll * turn;
                    // Template to scan: nose on the tip, the head's centre on
                    // the scan's (a scan of the head), or the face's centre on
                    // the scan's (a scan of the face alone, whose most forward
                    // point seen from behind is no nose tip).
                    [
                        tip.coords - rotation * nose.coords * scale_guess,
                        scan_centre - rotation * template_centre * scale_guess,
                        scan_centre - rotation * face_centre * scale_guess,
                    ]
                    .map(|translation| {
                        Similarity {
                            scale: scale_guess,
                            rotation,
                            translation,
                        }
                        .inverse()
                    })
                })
            })
            .collect();
        // Coarse to fine: every start a few iterations on a sparse sample
        // (most starts are far off, and far queries are the costly ones),
        // the best of them more on a denser one. Steps `steps` of an ICP of
        // `iterations`, each start scored at the end.
        let run_steps = |starts: Vec<Refined>,
                         scan: &ScanPoints,
                         steps: std::ops::Range<usize>,
                         iterations: usize|
         -> Vec<(Candidate, Hints)> {
            let mut c: Vec<(Candidate, Hints)> = crate::parallel::install(|| {
                starts
                    .into_par_iter()
                    .map(|start| {
                        let Refined { pose, hints } = surface.refine_steps(
                            start,
                            scan,
                            steps.clone(),
                            iterations,
                            SEARCH_REACH_IOD * iod_t,
                            0.1 * iod_t,
                            None,
                        );
                        let score = surface.score(&pose, scan, tolerance, &hints);
                        let candidate = Candidate {
                            pose,
                            score,
                            rank: score,
                        };
                        (candidate, hints)
                    })
                    .collect()
            });
            c.sort_by(|a, b| b.0.score.total_cmp(&a.0.score));
            c
        };
        // The best `count` of `ranked`, to go on (on the same sample, with
        // their hints, or from their poses alone on another).
        let best = |ranked: Vec<(Candidate, Hints)>, count: usize, same_sample: bool| -> Vec<Refined> {
            ranked
                .into_iter()
                .take(count)
                .map(|(c, hints)| Refined {
                    pose: c.pose,
                    hints: if same_sample { hints } else { Vec::new() },
                })
                .collect()
        };
        let n = options.coarse_iterations;
        let starts: Vec<Refined> = starts
            .into_iter()
            .map(|pose| Refined {
                pose,
                hints: Vec::new(),
            })
            .collect();
        let going_on = ((starts.len() as f64 * options.coarse_halfway_kept).ceil() as usize).max(options.coarse_kept);
        let halfway = run_steps(starts, &coarse_scan, 0..n / 2, n);
        let coarse = run_steps(best(halfway, going_on, true), &coarse_scan, n / 2..n, n);
        let m = options.search_iterations;
        let candidates: Vec<Candidate> = run_steps(best(coarse, options.coarse_kept, false), &search_scan, 0..m, m)
            .into_iter()
            .map(|(c, _)| c)
            .collect();
        // The best distinct poses (a start converging onto another's pose adds nothing).
        let iod_scan = iod_t * scale_guess;
        let mut distinct: Vec<Candidate> = Vec::new();
        for c in &candidates {
            let same = |o: &Candidate| {
                (nose_of(o) - nose_of(c)).norm() < 0.2 * iod_scan
                    && crate::rigid::rotation_angle_deg(&(o.pose.rotation * c.pose.rotation.inverse())) < 15.0
            };
            if !distinct.iter().any(same) {
                distinct.push(*c);
            }
            if distinct.len() >= options.refine_candidates {
                break;
            }
        }
        // The pose q takes the scan to the template's frame: its scale is the inverse.
        let q_bounds = (1.0 / (scale_guess * spread), spread / scale_guess);
        // Ranked with a prior on the head's size when the unit is known: the
        // score alone favours a larger template, which covers more of the
        // scan (hair, the neck) at the price of sliding the face. For the
        // same reason a pose is also refined at the unit's size, and the
        // better-ranked of the two kept: a right pose whose free scale
        // drifted would otherwise lose to a wrong one of a likelier size.
        let ranked = |Refined { pose, hints }: Refined| {
            let score = surface.score(&pose, &refine_scan, tolerance, &hints);
            let rank = if snapped {
                let log_size = (1.0 / (pose.scale * scale_guess)).ln();
                score * (-0.5 * (log_size / options.size_sd).powi(2)).exp()
            } else {
                score
            };
            Candidate { pose, score, rank }
        };
        let mut refined: Vec<Candidate> = crate::parallel::install(|| {
            distinct
                .par_iter()
                .map(|c| {
                    let refine = |bounds| {
                        surface.refine(
                            c.pose,
                            &refine_scan,
                            options.refine_iterations,
                            0.15 * iod_t,
                            0.04 * iod_t,
                            bounds,
                        )
                    };
                    let free = ranked(refine(Some(q_bounds)));
                    if !snapped {
                        return free;
                    }
                    let fixed = ranked(refine(None));
                    if fixed.rank > free.rank { fixed } else { free }
                })
                .collect()
        });
        refined.sort_by(|a, b| b.rank.total_cmp(&a.rank));
        refined
    };
    // +1 / −1: the best pose's scale ended on the upper / lower bound.
    let saturation = |refined: &[Candidate], guess: f64| {
        let fitted = 1.0 / refined[0].pose.scale;
        if fitted >= 0.99 * spread * guess {
            1
        } else if fitted <= 1.01 * guess / spread {
            -1
        } else {
            0
        }
    };
    let mut scale_guess = first_guess;
    let mut refined = search(scale_guess);
    let mut starts = options.directions * options.rolls * 3;
    let direction = saturation(&refined, scale_guess);
    if direction != 0 {
        let next = if direction > 0 {
            scale_guess * step
        } else {
            scale_guess / step
        };
        let again = search(next);
        starts *= 2;
        // The other unit, unless its fit points back to the first.
        if saturation(&again, next) != -direction {
            scale_guess = next;
            refined = again;
        }
    }
    let iod_scan = iod_t * scale_guess;
    let best = refined[0];
    if best.score < options.min_score {
        return Err(RegisterError::NoFace { score: best.score });
    }
    // A second face explains scan points the best pose leaves unexplained;
    // another pose of the same face (a partial scan can be ambiguous)
    // explains mostly the same ones.
    let on_best = surface.explained(&best.pose, &refine_scan, tolerance);
    // And a surface that fits as well in two far-apart poses (a sheet, a
    // sphere) is nothing the search can tell for a face.
    let mut runner_up = 0.0;
    for c in refined
        .iter()
        .skip(1)
        .filter(|c| (nose_of(c) - nose_of(&best)).norm() > iod_scan)
    {
        runner_up = f64::max(runner_up, c.score);
        let on_this = surface.explained(&c.pose, &refine_scan, tolerance);
        let count = on_this.iter().filter(|&&x| x).count();
        let new = on_this.iter().zip(&on_best).filter(|&(&x, &b)| x && !b).count();
        let second_face =
            c.rank >= options.second_face_ratio * best.rank && new as f64 > options.second_face_new * count as f64;
        if second_face || c.rank >= options.ambiguous_ratio * best.rank {
            return Err(RegisterError::SeveralFaces {
                score: best.score,
                second: c.score,
            });
        }
    }
    let pose = best.pose.inverse();

    // 3. The shape: the prior fitted from the pose, without landmarks.
    let edge =
        crate::mesh::geometry::mean_edge_length(&template.mesh, &crate::mesh::topology::Edges::new(&template.mesh))
            * pose.scale;
    let resampled = options
        .scan_resolution
        .and_then(|k| crate::mesh::resample::resample_to_edge(scan, k * edge))
        .map(|m| TriMesh::new(m.positions, m.triangles));
    let scan_surface = SurfaceIndex::new(resampled.as_ref().unwrap_or(scan)).map_err(RegisterError::Scan)?;
    // How near the scan a face point must be to count as shown.
    let shown = options.shown_distance_iod * iod_t * pose.scale;
    let mut lips_read = false;
    let face: Vec<Point3<f64>> = match prior {
        Some(prior) => {
            // No landmarks, except the inner lips where the scan shows the
            // mouth open: each kept within reach of its lip's rim.
            let mut landmarks = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); template.landmarks.len()];
            let curves = options
                .lips_from_mouth_opening
                .then(|| lips::mouth_opening_rims(template, &pose, &forward, scan_surface.mesh()))
                .flatten()
                .map(|rims| rims.curves(template, &pose, &forward, iod_t * pose.scale))
                .unwrap_or_default();
            for c in &curves {
                let v = template.landmarks[c.landmark] as usize;
                landmarks[c.landmark] = c.closest(&pose.apply(&tpos[v]));
            }
            lips_read = !curves.is_empty();
            let target = FitTarget {
                scan: &scan_surface,
                landmarks: &landmarks,
                curves: &curves,
                edge,
            };
            let prior_to_scan = pose.then_after(&prior_frame(prior, tpos)?);
            // A tight robust scale at the end of the fit, tighter still in
            // front of the face, keeps hair off it, but a scan from behind
            // gives the fit too few face points to keep: there the scale
            // stays wide and symmetric.
            let posed = face_region.iter().map(|&v| pose.apply(&tpos[v]));
            let mut fit_options = options.prior_fit.clone();
            if coverage(&scan_surface, posed, shown) < options.tight_robust_coverage {
                fit_options.robust_scale[1] = fit_options.robust_scale[0];
                fit_options.front_robust_factor = 1.0;
            }
            fit_prior(
                prior,
                &template.mesh.triangles,
                &template.landmarks,
                &target,
                &prior_to_scan,
                &fit_options,
            )
            .positions
        }
        None => tpos.iter().map(|p| pose.apply(p)).collect(),
    };

    // 4. The landmarks, and whether the scan shows them.
    let face_coverage = coverage(&scan_surface, face_region.iter().map(|&v| face[v]), shown);
    let mut landmarks = Vec::with_capacity(template.landmarks.len());
    let mut fitted = Vec::with_capacity(template.landmarks.len());
    let mut confidence = Vec::with_capacity(template.landmarks.len());
    for &v in &template.landmarks {
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        let p = if v == u32::MAX { nan } else { face[v as usize] };
        fitted.push(p);
        match scan_surface.closest_point_within(&p, shown).map(|h| h.distance) {
            Some(d) if p.x.is_finite() => {
                landmarks.push(p);
                confidence.push(best.score * face_coverage * (1.0 - d / shown));
            }
            _ => {
                landmarks.push(nan);
                confidence.push(0.0);
            }
        }
    }
    let ambiguous_pose = is_ambiguous_pose(options, face_coverage, best.score, runner_up);
    Ok(Detection {
        landmarks,
        fitted_landmarks: fitted,
        face,
        confidence,
        pose,
        scale_guess,
        scale: pose.scale,
        score: best.score,
        runner_up_score: runner_up,
        face_coverage,
        ambiguous_pose,
        uncertain: face_coverage < options.uncertain_coverage || ambiguous_pose,
        starts,
        prior_fitted: prior.is_some(),
        lips_from_mouth_opening: lips_read,
        seconds: t_start.elapsed().as_secs_f64(),
    })
}

/// Whether a scan showing `face_coverage` of the face fits a second pose
/// (`runner_up` against `score`) nearly as well as the best
/// ([`DetectionOptions::uncertain_margin`]).
fn is_ambiguous_pose(options: &DetectionOptions, face_coverage: f64, score: f64, runner_up: f64) -> bool {
    face_coverage < options.uncertain_margin_coverage && score - runner_up < options.uncertain_margin
}

/// The share of `points` within `distance` of the scan.
fn coverage(scan: &SurfaceIndex, points: impl ExactSizeIterator<Item = Point3<f64>>, distance: f64) -> f64 {
    let n = points.len();
    let shown = points
        .filter(|p| scan.closest_point_within(p, distance).is_some())
        .count();
    shown as f64 / n.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hints bound queries, never answers: an ICP split in two with its
    /// hints carried over, and one restarted without them, end where the
    /// whole ICP does, and a pose scores the same with its ICP's hints.
    #[test]
    fn hints_change_no_pose_and_no_score() {
        let template = Template::default_ict().unwrap();
        let tpos = &template.mesh.positions;
        let surface = TemplateSurface {
            index: PointIndex::new(tpos).unwrap(),
            normals: vertex_normals(&template.mesh, NormalWeighting::Angle),
        };
        // Every 37th template vertex in mm, turned 24° and shifted 14 mm:
        // the scan, and the pose that takes it back is the one sought.
        let truth = Similarity {
            scale: 1.0,
            rotation: Rotation3::from_euler_angles(0.2, 0.35, -0.1),
            translation: Vector3::new(12.0, -5.0, 4.0),
        };
        let scan = ScanPoints {
            points: tpos.iter().step_by(37).map(|p| truth.apply(p)).collect(),
            normals: surface
                .normals
                .iter()
                .step_by(37)
                .map(|n| truth.apply_vector(n))
                .collect(),
        };
        let start = || Refined {
            pose: Similarity::identity(),
            hints: Vec::new(),
        };
        let (far, near) = (30.0, 6.0);
        let whole = surface.refine_steps(start(), &scan, 0..8, 8, far, near, None);
        let first = surface.refine_steps(start(), &scan, 0..4, 8, far, near, None);
        assert!(first.hints.iter().any(Option::is_some));
        let first_pose = first.pose;
        let carried = surface.refine_steps(first, &scan, 4..8, 8, far, near, None);
        let restarted = surface.refine_steps(
            Refined {
                pose: first_pose,
                hints: Vec::new(),
            },
            &scan,
            4..8,
            8,
            far,
            near,
            None,
        );
        for other in [&carried, &restarted] {
            assert_eq!(other.pose.rotation, whole.pose.rotation);
            assert_eq!(other.pose.translation, whole.pose.translation);
        }
        // Near the truth (and so a test of something that moves).
        let back = whole.pose.then_after(&truth);
        assert!(crate::rigid::rotation_angle_deg(&back.rotation) < 1.0, "{back:?}");
        let tolerance = 5.0;
        let hinted = surface.score(&whole.pose, &scan, tolerance, &whole.hints);
        assert_eq!(hinted, surface.score(&whole.pose, &scan, tolerance, &[]));
        assert!(hinted > 0.5, "{hinted}");
    }

    #[test]
    fn a_close_second_pose_is_ambiguous_only_on_a_partial_scan() {
        let o = DetectionOptions::default();
        // facebench scans seen from behind (coverage, score, runner-up): a
        // face turned 155° away, 10.6 mm off, and one 5.1 mm off.
        assert!(is_ambiguous_pose(&o, 0.396, 0.498, 0.419));
        assert!(is_ambiguous_pose(&o, 0.351, 0.569, 0.501));
        // A whole face with a close second pose, registered 0.8 mm off.
        assert!(!is_ambiguous_pose(&o, 0.935, 0.554, 0.463));
        // A partial scan whose best pose stands out, 1.7 mm off.
        assert!(!is_ambiguous_pose(&o, 0.461, 0.759, 0.371));
    }
}
