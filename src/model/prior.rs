//! A linear shape prior for registration: a mean face plus identity modes
//! (coefficients ~ N(0, 1)) and expression blendshapes (weights in [0, 1]),
//! on the template's topology, and its fit to a raw scan by model-space ICP
//! (closest points on the scan alternated with a regularised linear solve
//! and a similarity update). Registration starts from the fitted instance,
//! so the non-rigid stage only has to recover what the prior cannot.
//!
//! The default prior, compiled into the library, is the whole ICT model: its
//! 100 identity modes and 53 expressions, stored as 16-bit integers per mode
//! (`data/template/ict_prior_{identity,expression}.npz`, 3.8 and 1.3 MB; see
//! `data/template/README.md` for the quantisation). The fit adds smooth
//! personal detail along the normals ([`PriorFitOptions::detail_modes`]),
//! which no linear face model spans.

use super::MorphableModel;
use super::ict::IctModel;
use crate::io::IoError;
use crate::io::npz::{NpyData, read_array_from, write_npz};
use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::rigid::{Similarity, umeyama};
use crate::schedule::{geometric, linear, progress};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, CorrespondenceRules, DistanceLimit, RobustWeight, Status, Target};
use nalgebra::{DMatrix, DVector, Point3};
use std::path::Path;

/// How the expression modes of a prior are weighted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum ExpressionKind {
    /// Blendshapes (the ICT model's): weights in [0, 1], each with the prior
    /// standard deviation [`PriorFitOptions::expression_sigma`].
    Blendshapes,
    /// PCA components scaled by their standard deviations (a model built by
    /// this library, BFM): coefficients N(0, 1), unbounded.
    Gaussian,
}

/// Mean shape and modes; every mode has one offset per vertex coordinate.
/// Identity coefficients are N(0, 1); expression weights as `expression_kind` says.
#[derive(Clone, Debug)]
pub struct ShapePrior {
    pub mean: Vec<Point3<f64>>,
    pub identity: Vec<Vec<f32>>,
    pub expressions: Vec<Vec<f32>>,
    pub expression_kind: ExpressionKind,
}

/// 16-bit integers per mode with one scale each: the mode's largest offset
/// over 32767, or `min_step` (in the prior's units) when that is coarser,
/// which keeps small modes as small integers that compress well.
fn quantise(modes: &[Vec<f32>], min_step: f32) -> (Vec<i16>, Vec<f32>) {
    let mut data = Vec::new();
    let mut scales = Vec::new();
    for m in modes {
        let scale = (m.iter().fold(0.0f32, |a, x| a.max(x.abs())) / 32767.0).max(min_step);
        let s = if scale > 0.0 { scale } else { 1.0 };
        data.extend(m.iter().map(|x| (x / s).round() as i16));
        scales.push(s);
    }
    (data, scales)
}

impl ShapePrior {
    /// The ICT model's neutral face, its first `identity_modes` identity
    /// modes and all its expression shapes.
    pub fn from_ict(model: &IctModel, identity_modes: usize) -> ShapePrior {
        ShapePrior {
            mean: model.neutral.positions.clone(),
            identity: model.identity.iter().take(identity_modes).cloned().collect(),
            expressions: model.expressions.clone(),
            expression_kind: ExpressionKind::Blendshapes,
        }
    }

    /// A two-PCA morphable model as a prior: the mean face (identity mean
    /// plus mean expression offset), each component scaled by its standard
    /// deviation, expression coefficients Gaussian. A model built from
    /// registered scans becomes the prior of the next round of registration.
    pub fn from_model(model: &MorphableModel) -> ShapePrior {
        let d = model.identity.dimension();
        let mean: Vec<f64> = (0..d)
            .map(|i| model.identity.mean[i] + model.expression.mean.get(i).copied().unwrap_or(0.0))
            .collect();
        let modes = |s: &super::Subspace| -> Vec<Vec<f32>> {
            s.standard_deviations()
                .iter()
                .enumerate()
                .map(|(j, sd)| s.direction(j).iter().map(|x| (x * sd) as f32).collect())
                .collect()
        };
        ShapePrior {
            mean: mean.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect(),
            identity: modes(&model.identity),
            expressions: modes(&model.expression),
            expression_kind: ExpressionKind::Gaussian,
        }
    }

    /// Any prior or model file the library reads: a prior written by
    /// [`ShapePrior::save`], a native model `.npz` ([`MorphableModel::load`]),
    /// or (with the `hdf5` feature) a BFM 2017 / statismo `.h5`.
    pub fn load_any(path: impl AsRef<Path>) -> Result<ShapePrior, super::ModelError> {
        let path = path.as_ref();
        let is_prior = crate::io::npz::read_array(path, "identity_scale").is_ok();
        if is_prior {
            return Ok(Self::load(path)?);
        }
        Ok(Self::from_model(&MorphableModel::open(path)?))
    }

    /// The prior compiled into the library (see the module documentation).
    pub fn default_ict() -> Result<ShapePrior, IoError> {
        // Two archives, each under the project's 4 MiB per data file: the
        // mean and identity modes, and the expression shapes.
        const IDENTITY: &[u8] = include_bytes!("../../data/template/ict_prior_identity.npz");
        const EXPRESSION: &[u8] = include_bytes!("../../data/template/ict_prior_expression.npz");
        Self::read(|name| {
            let archive = if name.starts_with("expression") {
                EXPRESSION
            } else {
                IDENTITY
            };
            read_array_from(std::io::Cursor::new(archive), name)
        })
    }

    /// The built-in prior when `template` has the ICT topology (the built-in
    /// template's vertex count and triangles), else `None`: what
    /// registration's `auto` prior means.
    pub fn auto_for(template: &TriMesh) -> Result<Option<ShapePrior>, IoError> {
        let ict = crate::register::Template::default_ict().map_err(|e| match e {
            crate::register::TemplateError::Io(e) => e,
            other => IoError::malformed("PLY", "built-in template", other.to_string()),
        })?;
        if template.vertex_count() == ict.mesh.vertex_count() && template.triangles == ict.mesh.triangles {
            Ok(Some(Self::default_ict()?))
        } else {
            Ok(None)
        }
    }

    /// Reads a prior written by [`ShapePrior::save`].
    pub fn load(path: impl AsRef<Path>) -> Result<ShapePrior, IoError> {
        let path = path.as_ref();
        Self::read(|name| crate::io::npz::read_array(path, name))
    }

    fn read(get: impl Fn(&str) -> Result<crate::io::npz::Array, IoError>) -> Result<ShapePrior, IoError> {
        let mean = get("mean")?;
        let n3 = mean.data.len();
        if n3 == 0 || n3 % 3 != 0 {
            return Err(IoError::malformed("NPZ", "mean", "expected a (vertices, 3) array"));
        }
        let modes = |name: &str| -> Result<Vec<Vec<f32>>, IoError> {
            let q = get(name)?;
            let s = get(&format!("{name}_scale"))?;
            if q.data.len() != s.data.len() * n3 {
                return Err(IoError::malformed(
                    "NPZ",
                    name.to_string(),
                    "mode count and scales disagree",
                ));
            }
            Ok(q.data
                .chunks_exact(n3)
                .zip(&s.data)
                .map(|(m, &sc)| m.iter().map(|&x| (x * sc) as f32).collect())
                .collect())
        };
        Ok(ShapePrior {
            mean: mean
                .data
                .chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2]))
                .collect(),
            identity: modes("identity")?,
            expressions: modes("expression")?,
            expression_kind: match get("expression_gaussian") {
                Ok(a) if a.data.first().is_some_and(|&x| x != 0.0) => ExpressionKind::Gaussian,
                _ => ExpressionKind::Blendshapes,
            },
        })
    }

    /// Writes the prior as one `.npz` (mean as f32, modes as i16 with
    /// per-mode scales, identity steps no finer than `min_step` in the
    /// prior's units; 0 keeps each mode's full 16-bit resolution).
    pub fn save(&self, path: impl AsRef<Path>, min_step: f32) -> Result<(), IoError> {
        self.save_parts(path.as_ref(), None, min_step)
    }

    /// Like [`ShapePrior::save`], with the expression arrays in a second
    /// archive when `expression_path` is given (the built-in prior ships so).
    pub fn save_parts(&self, path: &Path, expression_path: Option<&Path>, min_step: f32) -> Result<(), IoError> {
        let n = self.mean.len() as u64;
        let mean: Vec<f32> = self
            .mean
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect();
        let (id, id_s) = quantise(&self.identity, min_step);
        let (ex, ex_s) = quantise(&self.expressions, 0.0);
        let gaussian = [f32::from(u8::from(self.expression_kind == ExpressionKind::Gaussian))];
        let identity = [
            ("mean", vec![n, 3], NpyData::F32(&mean)),
            ("identity", vec![self.identity.len() as u64, n, 3], NpyData::I16(&id)),
            ("identity_scale", vec![id_s.len() as u64], NpyData::F32(&id_s)),
        ];
        let expression = [
            (
                "expression",
                vec![self.expressions.len() as u64, n, 3],
                NpyData::I16(&ex),
            ),
            ("expression_scale", vec![ex_s.len() as u64], NpyData::F32(&ex_s)),
            ("expression_gaussian", vec![1], NpyData::F32(&gaussian)),
        ];
        match expression_path {
            Some(e) => {
                write_npz(e, &expression)?;
                write_npz(path, &identity)
            }
            None => write_npz(path, &identity.into_iter().chain(expression).collect::<Vec<_>>()),
        }
    }

    /// `mean + Σ identity_k a_k + Σ expression_j b_j`.
    pub fn instance(&self, identity: &[f64], expression: &[f64]) -> Vec<Point3<f64>> {
        use rayon::prelude::*;
        let mut p: Vec<f64> = self.mean.iter().flat_map(|q| [q.x, q.y, q.z]).collect();
        let active: Vec<(&Vec<f32>, f64)> = self
            .identity
            .iter()
            .zip(identity)
            .chain(self.expressions.iter().zip(expression))
            .filter(|(_, a)| **a != 0.0)
            .map(|(m, &a)| (m, a))
            .collect();
        // Memory-bound (every mode is read once): chunks of coordinates on
        // the pool's threads, each summing the modes in order.
        const CHUNK: usize = 4096;
        crate::parallel::install(|| {
            p.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
                let range = c * CHUNK..c * CHUNK + out.len();
                for (mode, a) in &active {
                    out.iter_mut()
                        .zip(&mode[range.clone()])
                        .for_each(|(x, &m)| *x += a * m as f64);
                }
            })
        });
        p.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect()
    }
}

/// `(landmark index, template vertex)` of the landmarks a prior fit uses:
/// those with a template vertex (`landmarks[l]`, `u32::MAX`: none) and a
/// finite scan position.
pub(crate) fn fitted_landmarks(landmarks: &[u32], scan_landmarks: &[Point3<f64>]) -> Vec<(usize, usize)> {
    landmarks
        .iter()
        .zip(scan_landmarks)
        .enumerate()
        .filter(|(_, (v, q))| **v != u32::MAX && q.iter().all(|x| x.is_finite()))
        .map(|(l, (&v, _))| (l, v as usize))
        .collect()
}

/// Settings of [`fit_prior`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PriorFitOptions {
    pub iterations: usize,
    /// Use every `stride`-th vertex (plus the landmark vertices) in the solve.
    pub stride: usize,
    /// Expected residual per coordinate, as a fraction of the template's
    /// IOD, at the first iteration and `noise_iod[1]` at the last
    /// (geometric in between): the balance between data and prior. A
    /// strong prior first holds the face together while the pose and the
    /// closest points settle; a weak one at the end lets the modes and the
    /// detail take the person's shape (0.04 and 0.01 of a 65 mm IOD: 2.6
    /// and 0.65 mm). How weak the end may be depends on how hard the
    /// landmarks pull there ([`landmark_weight`](Self::landmark_weight)):
    /// with the landmark weight ending at 1, facebench with landmarks gave
    /// on dev / its seeds + 7000 / any pose 0.902 / 0.941 / 1.221 mm at a
    /// fixed 0.03, 0.830 / 0.861 / 1.183 at 0.04 to 0.015 and 0.843 / 0.881
    /// at 0.04 to 0.01; ending at 0.3, dev 0.772 / 0.750 / 0.743 at 0.04 to
    /// 0.015 / 0.012 / 0.01 (docs/tuning.md).
    pub noise_iod: [f64; 2],
    /// The same schedule for the expression weights alone (`None`: they
    /// follow `noise_iod`). A fit without landmarks reads the expression
    /// off the surface only, and there a weak end lets the blendshapes
    /// take the person's own shape: a neutral real face fitted with its
    /// brows raised and its eyes narrowed ([`crate::register::DetectionOptions::prior_fit`]).
    pub expression_noise_iod: Option<[f64; 2]>,
    /// Prior standard deviation of the expression weights.
    pub expression_sigma: f64,
    /// A landmark counts as this many vertices at the first iteration and
    /// `landmark_weight[1]` at the last: landmarks carry annotation noise of
    /// millimetres, so the surface takes over once it is close. facebench
    /// (landmarks with 1.5-4 mm of noise), mean visible error on dev at an
    /// end of 1 / 0.5 / 0.3 / 0.2 / 0.1: 0.813 / 0.777 / 0.772 / 0.780 /
    /// 0.808 mm with the prior's end at 0.015, 0.743 at 0.3 with the
    /// default 0.01 and 0.734 with the robust scale's end at 0.7 too
    /// (docs/tuning.md). The registered landmark
    /// vertices then sit farther from hand-placed annotations, which also
    /// mark what the surface does not show (eyebrow hair, a jaw drawn on the
    /// silhouette): James 4.48 -> 5.39 % of the pupils' IOD with the
    /// defaults, while his point-to-surface error falls 0.99 -> 0.83 %.
    pub landmark_weight: [f64; 2],
    /// Distance limit, in mean template edges, at the first and the last iteration.
    pub distance_limit: [f64; 2],
    /// Scale of the Geman-McClure weights of the closest points, in mean
    /// template edges, at the first iteration and `robust_scale[1]` at the
    /// last (geometric in between). Wide while the face is far from the
    /// scan; tighter at the end, when the skin lies within a fraction of an
    /// edge and hair millimetres off it would otherwise keep pulling.
    /// facebench with landmarks, the landmark weight then ending at 1, mean
    /// visible error on dev / its seeds + 7000 / any pose: 0.830 / 0.861 /
    /// 1.183 mm at a fixed 1; 0.813 / 0.855 / 1.185 at 1 to 0.8 (the hair
    /// cases d05 1.010 -> 0.779, d12 0.807 -> 0.696); 0.813 on dev at 0.7;
    /// 0.816 / 0.845 / 1.190 at 0.6. With its end at 0.3 (and the prior's at
    /// 0.01), dev / seeds + 7000 / + 9000 gave 0.743 / 0.782 / 0.715 at 0.8,
    /// 0.734 / 0.774 / 0.710 at 0.7 and 0.733 / 0.767 / 0.707 at 0.6, the
    /// hair and sphere cases gaining. A tighter end also lets go of the real
    /// scans' coarser parts: James (6,393 vertices), with the landmark
    /// weight ending at 1, at 1 / 0.8 / 0.6 had point-to-surface errors of
    /// 0.86 / 0.99 / 1.29 % of the pupils' IOD, the rise under the nose,
    /// where the fit no longer follows his scan; with its end at 0.3, 0.82
    /// / 0.83 / 0.91 % at 0.8 / 0.7 / 0.6.
    pub robust_scale: [f64; 2],
    /// A factor on the robust scale for the scan points in front of the
    /// face (along its outward normal): hair, hands and glasses lie in
    /// front of the skin, never behind it, so those points may be let go
    /// sooner. 1: the weights are symmetric. The registration's fit keeps
    /// 1; the detection's uses 0.75 ([`crate::register::DetectionOptions::prior_fit`]).
    /// A factor well below 1 pulls the face into the skin: facebench dev
    /// without landmarks 0.952 mm at 1, 0.927 at 0.75, 1.013 at 0.5
    /// (d16's off-model bumps 1.36 -> 2.40).
    pub front_robust_factor: f64,
    /// Prior standard deviation of the relative size change δ (0: the
    /// landmark similarity's scale stays).
    pub size_sigma: f64,
    /// The first this many iterations use every third sampled vertex only
    /// (far from the answer, a sparser sample moves the fit just as well).
    /// The schedules (landmark weight, distance limit) move slowly, and a
    /// long coarse phase follows them more closely than a short fine one of
    /// the same cost; the fine iterations at the end settle the detail.
    pub coarse_iterations: usize,
    /// Personal detail outside the prior's span: this many smooth bumps
    /// along the mean face's normals, fitted with the modes.
    pub detail_modes: usize,
    /// Radius of each bump (Gaussian σ), as a fraction of the IOD.
    pub detail_width_iod: f64,
    /// Prior standard deviation of each bump's height, as a fraction of the IOD (0: no detail).
    pub detail_sd_iod: f64,
    /// Rounds of neighbour averaging of the normals the bumps move along.
    pub detail_normal_smoothing: usize,
    /// The landmarks' expected median residual, as a fraction of the IOD.
    /// Halfway through the coarse iterations, a median residual `m` above
    /// it scales every landmark weight by `(landmark_noise_iod / m)⁴` for
    /// the rest of the fit ([`PriorFit::landmark_trust`]): annotations
    /// with about 1.5 mm of noise sit at 0.025-0.036 IOD there, with 4 mm at
    /// 0.065-0.09 (facebench), and those pull the face sideways. 0: off.
    pub landmark_noise_iod: f64,
    /// The pose step after each solve: one point-to-plane Gauss-Newton
    /// step (true), or a weighted Umeyama fit of the closest points
    /// (false). Closest points hold a pose back along the surface (a head
    /// pitched about its ears, a face slid up under a fringe): without
    /// landmarks the Umeyama step left facebench's any-pose scans 2-12 mm
    /// off; with them, dev 0.935 -> 0.912 mm.
    pub point_to_plane_pose: bool,
    /// Weight of the point-to-point pull of each sampled vertex towards
    /// its closest point (towards where it is when it has none), beside the
    /// point-to-plane residual of weight 1. It steadies the solve, but it
    /// holds the face back along the surface as point-to-point ICP does, so
    /// a fit without landmarks (which only the surface can move) converges
    /// slowly. facebench, mean visible error at 0.1 / 0.03: any pose without
    /// landmarks 4.67 / 4.22 mm, dev without landmarks 1.270 / 1.202, its
    /// held-out seeds 1.618 / 1.513; with landmarks dev 0.915 / 0.902 and
    /// held-out 0.965 / 0.967. Lower still (0.01) sends scans that show
    /// little of the face astray.
    pub point_weight: f64,
    /// Iterations of a first, stiff fit (coarse sample, the prior's weight
    /// held at its start, `noise_iod[0]`) whose pose the fit then starts
    /// from, with the shape back at the mean; 0: none. A start several
    /// degrees off is turned right by the full fit, whose shape softens as
    /// it goes, but what the scan shows only at a grazing angle (the ears)
    /// stays where the wrong pose first put it. The registration's fit,
    /// placed by landmarks, has none; the detection's, placed by its search,
    /// 20 ([`crate::register::DetectionOptions::prior_fit`]).
    pub pose_iterations: usize,
}

impl Default for PriorFitOptions {
    fn default() -> Self {
        PriorFitOptions {
            iterations: 60,
            stride: 4,
            noise_iod: [0.04, 0.01],
            expression_noise_iod: None,
            expression_sigma: 0.5,
            landmark_weight: [10.0, 0.3],
            distance_limit: [10.0, 3.0],
            robust_scale: [1.0, 0.7],
            front_robust_factor: 1.0,
            size_sigma: 0.05,
            coarse_iterations: 52,
            detail_modes: 100,
            detail_width_iod: 0.32,
            detail_sd_iod: 0.008,
            detail_normal_smoothing: 10,
            landmark_noise_iod: 0.04,
            point_to_plane_pose: true,
            point_weight: 0.03,
            pose_iterations: 0,
        }
    }
}

impl PriorFitOptions {
    /// Checks the settings; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), String> {
        if self.iterations == 0 || self.stride == 0 {
            return Err(format!(
                "iterations and stride must be at least 1, got {} and {}",
                self.iterations, self.stride
            ));
        }
        crate::checks::positive(
            "",
            &[
                ("noise_iod[0]", self.noise_iod[0]),
                ("noise_iod[1]", self.noise_iod[1]),
                (
                    "expression_noise_iod[0]",
                    self.expression_noise_iod.map_or(1.0, |n| n[0]),
                ),
                (
                    "expression_noise_iod[1]",
                    self.expression_noise_iod.map_or(1.0, |n| n[1]),
                ),
                ("expression_sigma", self.expression_sigma),
                ("landmark_weight[0]", self.landmark_weight[0]),
                ("landmark_weight[1]", self.landmark_weight[1]),
                ("distance_limit[0]", self.distance_limit[0]),
                ("distance_limit[1]", self.distance_limit[1]),
                ("robust_scale[0]", self.robust_scale[0]),
                ("robust_scale[1]", self.robust_scale[1]),
                ("front_robust_factor", self.front_robust_factor),
                ("detail_width_iod", self.detail_width_iod),
            ],
        )?;
        crate::checks::non_negative(
            "",
            &[
                ("size_sigma", self.size_sigma),
                ("detail_sd_iod", self.detail_sd_iod),
                ("landmark_noise_iod", self.landmark_noise_iod),
                ("point_weight", self.point_weight),
            ],
        )
    }
}

/// A fitted prior instance.
#[derive(Clone, Debug)]
pub struct PriorFit {
    pub identity: Vec<f64>,
    pub expression: Vec<f64>,
    /// Relative size change δ of the mean about its centroid (the instance
    /// is `mean + δ (mean − centroid) + modes`).
    pub size_change: f64,
    /// Takes the prior's frame to the scan's.
    pub similarity: Similarity,
    /// The instance in the scan's frame and units.
    pub positions: Vec<Point3<f64>>,
    /// The factor on the landmark weights the residuals called for (1 for
    /// landmarks as good as expected; see
    /// [`PriorFitOptions::landmark_noise_iod`]).
    pub landmark_trust: f64,
}

/// What the prior is fitted to.
pub struct FitTarget<'a> {
    pub scan: &'a SurfaceIndex,
    /// Scan position of each landmark, in the template's landmark order (NaN: missing).
    pub landmarks: &'a [Point3<f64>],
    /// Landmarks bounded by a curve (a lip's rim) rather than placed: at
    /// every iteration each is pulled towards its curve only when the fit
    /// has it farther away than the curve's tolerance ([`LandmarkCurve::target`]).
    /// Their `landmarks` entries must be finite (a point on the curve).
    pub curves: &'a [LandmarkCurve],
    /// Mean template edge length in scan units (scales the distance limits).
    pub edge: f64,
}

/// A polyline in the scan's frame along which a landmark may slide.
pub struct LandmarkCurve {
    /// The landmark's index in the template's landmark order.
    pub landmark: usize,
    pub points: Vec<Point3<f64>>,
    /// A unit direction the landmark is free along (zero: none): the
    /// target keeps the landmark's own offset from the curve along it. A
    /// rim seen from the front says where the lips part across the face,
    /// not how deep their inner edge lies.
    pub free: nalgebra::Vector3<f64>,
    /// A landmark this close to the curve (after the free direction) is
    /// left where it is, and one farther is pulled to this distance only:
    /// the curve is a bound on where the landmark may be, not its place.
    pub tolerance: f64,
}

impl LandmarkCurve {
    /// The target for a landmark at `p`: the curve's closest point, moved
    /// by `p`'s offset along the free direction, then back towards `p` by
    /// the tolerance; `None` within the tolerance, where the curve does not
    /// pull (the fit then leaves the landmark out of that iteration).
    pub fn target(&self, p: &Point3<f64>) -> Option<Point3<f64>> {
        let c = self.closest(p);
        let c = c + self.free * self.free.dot(&(p - c));
        let off = p - c;
        let d = off.norm();
        (d > self.tolerance).then(|| c + off * (self.tolerance / d))
    }

    /// The curve's point closest to `p` (`p` itself for an empty curve).
    pub fn closest(&self, p: &Point3<f64>) -> Point3<f64> {
        let mut best = (f64::INFINITY, *p);
        for (i, a) in self.points.iter().enumerate() {
            let b = self.points.get(i + 1).unwrap_or(a);
            let ab = b - a;
            let t = if ab.norm_squared() > 0.0 {
                ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + ab * t;
            let d = (q - p).norm_squared();
            if d < best.0 {
                best = (d, q);
            }
        }
        best.1
    }
}

/// Fits `prior` to a scan (model-space ICP). `triangles` are the prior's
/// (the template's) triangles, `landmarks[l]` the template vertex of
/// landmark `l`; `initial` takes the prior's frame onto the scan (from the
/// landmarks).
pub fn fit_prior(
    prior: &ShapePrior,
    triangles: &[[u32; 3]],
    landmarks: &[u32],
    target: &FitTarget,
    initial: &Similarity,
    options: &PriorFitOptions,
) -> PriorFit {
    PriorFitBasis::new(prior, triangles, landmarks, target.landmarks, options).fit(target, initial)
}

/// The part of a prior fit that does not depend on the scan: the detail
/// basis, the modes at the solve's two vertex samples and their Gram
/// matrices (tens of milliseconds). A registration builds it while the scan
/// is still being cleaned.
pub(crate) struct PriorFitBasis<'a> {
    prior: &'a ShapePrior,
    triangles: &'a [[u32; 3]],
    options: PriorFitOptions,
    /// `(landmark index, template vertex)` of the landmarks in the fit:
    /// those with a template vertex and a finite scan position.
    landmarks: Vec<(usize, usize)>,
    detail: DetailBasis,
    coarse: Level,
    fine: Level,
    iod_template: f64,
    columns: Columns,
}

impl<'a> PriorFitBasis<'a> {
    /// The basis of a fit with these landmarks; only which of
    /// `scan_landmarks` are finite matters here. [`fit`](Self::fit) needs a
    /// target whose landmarks are finite at the same places.
    pub(crate) fn new(
        prior: &'a ShapePrior,
        triangles: &'a [[u32; 3]],
        landmarks: &[u32],
        scan_landmarks: &[Point3<f64>],
        options: &PriorFitOptions,
    ) -> PriorFitBasis<'a> {
        let n = prior.mean.len();
        let (kid, kex) = (prior.identity.len(), prior.expressions.len());
        // One more unknown after the modes: a relative size change δ of the mean
        // about its centroid. The landmark similarity's scale carries the
        // annotation noise and the identity's own size; as a linear mode, fitted
        // with the others, δ takes what the size modes cannot (a scale update by
        // Umeyama on closest points would be biased by their sliding).
        let with_size = options.size_sigma > 0.0;
        let size_col = kid + kex;
        let iod_template = crate::face::inter_ocular_distance(
            &landmarks
                .iter()
                .map(|&v| {
                    if v == u32::MAX {
                        Point3::origin()
                    } else {
                        prior.mean[v as usize]
                    }
                })
                .collect::<Vec<_>>(),
        );
        let iod_template = if iod_template.is_finite() && iod_template > 0.0 {
            iod_template
        } else {
            1.0
        };
        // Personal detail outside the prior's span (every real face has some):
        // smooth bumps along the mean face's normals, Gaussian radial basis
        // functions at `detail_modes` centres spread over the mean face. Fitted
        // with the modes, they take the part of the surface the modes cannot
        // explain, which the modes would otherwise absorb by sliding the face
        // tangentially (the largest error of a prior fit to off-model faces).
        let detail = DetailBasis::new(prior, triangles, options, iod_template);
        let det0 = size_col + usize::from(with_size);
        let k = det0 + detail.count();
        let centroid =
            Point3::from(prior.mean.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / n.max(1) as f64);
        let landmarks = fitted_landmarks(landmarks, scan_landmarks);
        let columns = Columns {
            kid,
            kex,
            with_size,
            size_col,
            det0,
            k,
            centroid,
        };
        let lm_vertices: Vec<usize> = landmarks.iter().map(|&(_, v)| v).collect();
        // Early iterations, far from the answer, on a sparser sample.
        let (coarse, fine) = crate::parallel::install(|| {
            rayon::join(
                || Level::new(prior, &detail, &columns, options.stride * 3, &lm_vertices),
                || Level::new(prior, &detail, &columns, options.stride, &lm_vertices),
            )
        });
        PriorFitBasis {
            prior,
            triangles,
            options: options.clone(),
            landmarks,
            detail,
            coarse,
            fine,
            iod_template,
            columns,
        }
    }

    /// The instance of the unknowns `x` in the prior's frame.
    fn instance(&self, x: &DVector<f64>) -> Vec<Point3<f64>> {
        let Columns {
            kid,
            kex,
            with_size,
            size_col,
            det0,
            centroid,
            ..
        } = self.columns;
        let mut inst = self.prior.instance(&x.as_slice()[..kid], &x.as_slice()[kid..kid + kex]);
        if with_size {
            let d = x[size_col];
            for (p, m) in inst.iter_mut().zip(&self.prior.mean) {
                *p += (m - centroid) * d;
            }
        }
        self.detail.add_to(&x.as_slice()[det0..], &mut inst);
        inst
    }

    /// Fits the prior to `target` from `initial` (the prior's frame onto the scan's).
    pub(crate) fn fit(&self, target: &FitTarget, initial: &Similarity) -> PriorFit {
        let n = self.options.pose_iterations;
        let start = if n == 0 {
            *initial
        } else {
            // Only its pose is kept: the shape starts again from the mean.
            let stiff = PriorFitOptions {
                iterations: n,
                coarse_iterations: n,
                noise_iod: [self.options.noise_iod[0]; 2],
                expression_noise_iod: self.options.expression_noise_iod.map(|e| [e[0]; 2]),
                ..self.options.clone()
            };
            self.fit_scheduled(target, initial, &stiff).pose
        };
        let Solved {
            x,
            pose,
            landmark_trust,
        } = self.fit_scheduled(target, &start, &self.options);
        let Columns {
            kid,
            kex,
            with_size,
            size_col,
            ..
        } = self.columns;
        let inst = self.instance(&x);
        PriorFit {
            identity: x.as_slice()[..kid].to_vec(),
            expression: x.as_slice()[kid..kid + kex].to_vec(),
            size_change: if with_size { x[size_col] } else { 0.0 },
            similarity: pose,
            positions: inst.iter().map(|p| pose.apply(p)).collect(),
            landmark_trust,
        }
    }

    /// The fit with `options`' schedule (iterations and weights); the
    /// basis (samples, detail) is the one built from `self.options`.
    fn fit_scheduled(&self, target: &FitTarget, initial: &Similarity, options: &PriorFitOptions) -> Solved {
        let (scan, edge) = (target.scan, target.edge);
        let PriorFitBasis {
            prior,
            triangles,
            ref coarse,
            ref fine,
            iod_template,
            columns: Columns { kid, kex, det0, k, .. },
            ..
        } = *self;
        debug_assert!(
            self.landmarks
                .iter()
                .all(|&(l, _)| target.landmarks[l].iter().all(|x| x.is_finite())),
            "the target's landmarks are finite where the basis's are"
        );
        let mut lm_pairs: Vec<(usize, Point3<f64>)> =
            self.landmarks.iter().map(|&(l, v)| (v, target.landmarks[l])).collect();
        let lm_curves: Vec<Option<&LandmarkCurve>> = self
            .landmarks
            .iter()
            .map(|&(l, _)| target.curves.iter().find(|c| c.landmark == l))
            .collect();
        let coarse_iterations = options.coarse_iterations.min(options.iterations);
        let mut x = DVector::<f64>::zeros(k);
        let mut t = *initial;
        let mut mesh = TriMesh::new(prior.mean.clone(), triangles.to_vec());
        let mut normals = Vec::new();
        const NORMAL_REFRESH: usize = 8;
        let rules = CorrespondenceRules::default();
        let mut previous: Option<Vec<correspondence::Correspondence>> = None;
        // B x after the last iteration's solve: the next one starts from it
        // unless the sample changes.
        let mut solved_displacement: Option<Vec<nalgebra::Vector3<f64>>> = None;
        let trust_iteration = coarse_iterations / 2;
        let mut landmark_trust = 1.0;
        for iter in 0..options.iterations {
            let level = if iter < coarse_iterations { coarse } else { fine };
            let (sample, slot) = (&level.sample, &level.slot);
            if iter == coarse_iterations {
                previous = None;
            }
            let s = progress(iter, options.iterations);
            let limit = linear(options.distance_limit, s);
            let sigma = geometric(options.noise_iod, s) * iod_template;
            let expression_noise = options
                .expression_noise_iod
                .map_or(sigma, |n| geometric(n, s) * iod_template);
            let lm_weight_scheduled = geometric(options.landmark_weight, s);
            let robust_scale = geometric(options.robust_scale, s) * edge;
            // The instance's displacement at the sample (B x); its normals from
            // the whole instance every few iterations only (they turn slowly,
            // and only the 60° compatibility rule reads them), in between turned
            // with the similarity.
            let displacement = match solved_displacement.take() {
                Some(d) if iter != coarse_iterations => d,
                _ => level.displacement(&x),
            };
            if iter % NORMAL_REFRESH == 0 || iter == coarse_iterations {
                mesh.positions = self.instance(&x);
                normals = vertex_normals(&mesh, NormalWeighting::Angle);
            }
            let q: Vec<Point3<f64>> = sample
                .iter()
                .zip(&displacement)
                .map(|(&v, d)| t.apply(&(prior.mean[v] + d)))
                .collect();
            // A curve's landmark pulls only from beyond its tolerance.
            let mut lm_active = vec![true; lm_pairs.len()];
            for (((v, target), curve), active) in lm_pairs.iter_mut().zip(&lm_curves).zip(&mut lm_active) {
                if let Some(curve) = curve {
                    match curve.target(&q[slot[v]]) {
                        Some(p) => *target = p,
                        None => *active = false,
                    }
                }
            }
            let annotated = lm_pairs
                .iter()
                .zip(&lm_curves)
                .filter(|(_, c)| c.is_none())
                .map(|(p, _)| p);
            if iter == trust_iteration && annotated.clone().next().is_some() && options.landmark_noise_iod > 0.0 {
                // Far enough for the shape to be the person's, not yet fitted to the last millimetre.
                let mut residuals: Vec<f64> = annotated.map(|(v, ql)| (q[slot[v]] - ql).norm()).collect();
                residuals.sort_by(f64::total_cmp);
                let median = residuals[residuals.len() / 2];
                let expected = options.landmark_noise_iod * iod_template * t.scale;
                if median > expected {
                    landmark_trust = (expected / median).powi(4);
                }
            }
            let lm_weight = lm_weight_scheduled * landmark_trust;
            let qn: Vec<_> = sample
                .iter()
                .map(|&v| (t.rotation * normals[v]).try_normalize(0.0).unwrap_or_default())
                .collect();
            let mut r = rules.clone();
            r.max_distance = Some(DistanceLimit::EdgeMultiple(limit));
            // Occluders and hair sit millimetres off the skin: robust weights keep them from dragging the fit.
            r.robust = Some(RobustWeight::GemanMcClure { scale: robust_scale });
            let (mut corr, _) =
                correspondence::find_hinted(&q, &qn, &Target::Surface(scan), &r, edge, None, previous.as_deref());
            if options.front_robust_factor != 1.0 {
                let front = RobustWeight::GemanMcClure {
                    scale: robust_scale * options.front_robust_factor,
                };
                for ((c, p), n) in corr.iter_mut().zip(&q).zip(&qn) {
                    if c.status == Status::Accepted && (c.target - p).dot(n) > 0.0 {
                        c.weight = front.weight(c.distance);
                    }
                }
            }
            // Each accepted closest point contributes its residual along the scan
            // normal (tangential sliding costs nothing, which removes the bias of
            // point-to-point closest points); every sample vertex a weak
            // point-to-point pull (weight `point_weight`) towards its closest point,
            // shortened by the robust weight, or towards where it is when it has
            // none (a proximal term: no force at a fixed point); each landmark a
            // point-to-point term. The normal equations are PᵀP + point_weight BᵀB
            // + γ Σ B_lᵀ B_l, with P the rows √w nᵀ B_r of the accepted
            // points: only PᵀP changes from one iteration to the next.
            let point_weight = options.point_weight;
            let inv = t.inverse();
            let accepted_rows: Vec<usize> = (0..corr.len())
                .filter(|&row| corr[row].status == Status::Accepted)
                .collect();
            let accepted = accepted_rows.len();
            let mut w_res = vec![nalgebra::Vector3::<f64>::zeros(); sample.len()];
            for (row, c) in corr.iter().enumerate() {
                let v = sample[row];
                let here = displacement[row];
                if c.status != Status::Accepted {
                    w_res[row] += here * point_weight;
                    continue;
                }
                let n = inv.apply_vector(&c.normal);
                let to_target = inv.apply(&c.target) - prior.mean[v];
                w_res[row] +=
                    n * (c.weight * n.dot(&to_target)) + (here + (to_target - here) * c.weight) * point_weight;
            }
            // P's rows in parallel: serial, they were a tenth of the fit.
            let mut p = vec![0f32; accepted * k];
            crate::parallel::install(|| {
                use rayon::prelude::*;
                p.par_chunks_mut(k.max(1))
                    .zip(&accepted_rows)
                    .with_min_len(64)
                    .for_each(|(out, &row)| {
                        let c = &corr[row];
                        let n = inv.apply_vector(&c.normal) * c.weight.sqrt();
                        let (bx, by, bz) = level.block(row, k);
                        for (o, ((x, y), z)) in out.iter_mut().zip(bx.iter().zip(by).zip(bz)) {
                            *o = (n.x * f64::from(*x) + n.y * f64::from(*y) + n.z * f64::from(*z)) as f32;
                        }
                    })
            });
            for ((v, q), _) in lm_pairs.iter().zip(&lm_active).filter(|(_, a)| **a) {
                w_res[slot[v]] += (inv.apply(q) - prior.mean[*v]) * lm_weight;
            }
            // In f32: the fit's largest product in about two thirds of the time
            // (0.10-0.15 -> 0.07-0.08 s a registration); the prior's ridge
            // dwarfs the rounding (dev suite: the same error to the micrometre).
            let p = faer::MatRef::from_row_major_slice(&p, accepted, k);
            let gram = crate::linalg::self_gram(p);
            let mut normal = DMatrix::<f64>::from_fn(k, k, |i, j| {
                gram[(i, j)] + point_weight * level.btb[(i, j)] + lm_weight * level.lm_gram[(i, j)]
            });
            for ((v, _), _) in lm_pairs.iter().zip(&lm_active).filter(|(_, a)| !**a) {
                let (bx, by, bz) = level.block(slot[v], k);
                for i in 0..k {
                    for j in 0..k {
                        let dot = f64::from(bx[i]) * f64::from(bx[j])
                            + f64::from(by[i]) * f64::from(by[j])
                            + f64::from(bz[i]) * f64::from(bz[j]);
                        normal[(i, j)] -= lm_weight * dot;
                    }
                }
            }
            // Bᵀ w as one product.
            let w_flat: Vec<f32> = w_res
                .iter()
                .flat_map(|g| [g.x as f32, g.y as f32, g.z as f32])
                .collect();
            let bt_w = crate::linalg::gram_product(
                level.modes(k),
                faer::MatRef::from_column_major_slice(&w_flat, w_flat.len(), 1),
            );
            let rhs = DVector::<f64>::from_fn(k, |j, _| f64::from(bt_w[(j, 0)]));
            for j in 0..k {
                let prior_sd = if j < kid {
                    1.0
                } else if j < kid + kex {
                    match prior.expression_kind {
                        ExpressionKind::Blendshapes => options.expression_sigma,
                        ExpressionKind::Gaussian => 1.0,
                    }
                } else if j < det0 {
                    options.size_sigma
                } else {
                    self.detail.sd
                };
                let noise = if (kid..kid + kex).contains(&j) {
                    expression_noise
                } else {
                    sigma
                };
                normal[(j, j)] += noise * noise / (prior_sd * prior_sd);
            }
            let blendshapes = prior.expression_kind == ExpressionKind::Blendshapes;
            let bounded: Vec<bool> = (0..k).map(|j| blendshapes && j >= kid && j < kid + kex).collect();
            if let Some(sol) = box_constrained_solve(&normal, &rhs, &bounded) {
                x = sol;
            }
            // Similarity update from the accepted pairs and the landmarks, with
            // the new instance at the sample vertices only (mean + B x).
            let moved = level.displacement(&x);
            let at_sample = |row: usize| prior.mean[sample[row]] + moved[row];
            let mut src = Vec::new();
            let mut dst = Vec::new();
            let mut ww = Vec::new();
            // The closest points' scan normals, for the point-to-plane step.
            let mut scan_normals = Vec::new();
            for (row, c) in corr.iter().enumerate() {
                if c.status == Status::Accepted {
                    src.push(at_sample(row));
                    dst.push(c.target);
                    ww.push(c.weight);
                    scan_normals.push(c.normal);
                }
            }
            for ((v, q), _) in lm_pairs.iter().zip(&lm_active).filter(|(_, a)| **a) {
                src.push(at_sample(slot[v]));
                dst.push(*q);
                ww.push(lm_weight);
            }
            // Rotation and translation only: size is the identity modes' business
            // (the first ICT mode is mostly scale), so the landmark scale stays.
            if options.point_to_plane_pose {
                t = point_to_plane_pose_step(&t, &src, &dst, &ww, &scan_normals, point_weight);
            } else {
                let scaled: Vec<Point3<f64>> = src.iter().map(|p| Point3::from(p.coords * t.scale)).collect();
                if let Ok(u) = umeyama(&scaled, &dst, Some(&ww), false) {
                    t = Similarity {
                        scale: t.scale * u.scale,
                        rotation: u.rotation,
                        translation: u.translation,
                    };
                }
            }
            previous = Some(corr);
            solved_displacement = Some(moved);
        }
        Solved {
            x,
            pose: t,
            landmark_trust,
        }
    }
}

/// What [`PriorFitBasis::fit_scheduled`] ends with: the unknowns (B's
/// columns), the pose and [`PriorFit::landmark_trust`].
struct Solved {
    x: DVector<f64>,
    pose: Similarity,
    landmark_trust: f64,
}

/// One Gauss-Newton step of the rigid part of `t` (prior frame to scan):
/// the first `normals.len()` pairs `src → dst` are closest points, each a
/// point-to-plane residual along its scan normal plus a weak
/// point-to-point one (`point_weight`); the rest are landmarks, point to
/// point. Point-to-plane pairs let the pose slide along the surface in one
/// step, where point-to-point closest points hold it back.
fn point_to_plane_pose_step(
    t: &Similarity,
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    weights: &[f64],
    normals: &[nalgebra::Vector3<f64>],
    point_weight: f64,
) -> Similarity {
    use nalgebra::{Matrix6, Vector3, Vector6};
    let moved: Vec<Point3<f64>> = src.iter().map(|p| t.apply(p)).collect();
    let total: f64 = weights.iter().sum();
    if moved.len() < 6 || total <= 0.0 {
        return *t;
    }
    let centre = moved
        .iter()
        .zip(weights)
        .map(|(p, w)| p.coords * *w)
        .sum::<Vector3<f64>>()
        / total;
    let mut a = Matrix6::<f64>::zeros();
    let mut b = Vector6::<f64>::zeros();
    let mut add = |r: Vector3<f64>, dir: Vector3<f64>, residual: f64, w: f64| {
        let rn = r.cross(&dir);
        let j = Vector6::new(rn.x, rn.y, rn.z, dir.x, dir.y, dir.z);
        a += j * j.transpose() * w;
        b -= j * (residual * w);
    };
    for (i, (p, q)) in moved.iter().zip(dst).enumerate() {
        let r = p.coords - centre;
        let d = p - q;
        let w = weights[i];
        let planar = i < normals.len();
        if planar {
            add(r, normals[i], d.dot(&normals[i]), w);
        }
        let pw = if planar { point_weight * w } else { w };
        for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
            add(r, axis, d.dot(&axis), pw);
        }
    }
    let trace = a.trace() / 6.0;
    for k in 0..6 {
        a[(k, k)] += 1e-9 * trace;
    }
    let Some(x) = a.cholesky().map(|c| c.solve(&b)) else {
        return *t;
    };
    let rotation = nalgebra::Rotation3::new(Vector3::new(x[0], x[1], x[2]));
    let shift = Vector3::new(x[3], x[4], x[5]);
    // p ↦ centre + R (p − centre) + shift, after t.
    Similarity {
        scale: t.scale,
        rotation: rotation * t.rotation,
        translation: centre + rotation * (t.translation - centre) + shift,
    }
}

/// One sampling of the prior's vertices and the fixed parts of its normal equations.
struct Level {
    sample: Vec<usize>,
    slot: std::collections::HashMap<usize, usize>,
    /// The modes at the sample, `3|S| × k`, row-major: the three rows of a
    /// sample vertex are contiguous, as every per-vertex product wants them.
    /// In f32, as the prior's modes are stored: each iteration reads B three
    /// times (P's rows, Bᵀw, B x), 15 MB in f64 at the fine sample, and half
    /// of that is less time waiting on memory (facebench: the same dev error
    /// to 0.3 µm with and without landmarks).
    rows: Vec<f32>,
    btb: faer::Mat<f64>,
    lm_gram: faer::Mat<f64>,
}

/// Where each unknown of a prior fit sits among the columns of B: the
/// identity modes (`kid`), the expressions (`kex`), the size change δ about
/// `centroid` (column `size_col`, when fitted) and the detail coefficients
/// from `det0`; `k` unknowns in all.
#[derive(Clone, Copy)]
struct Columns {
    kid: usize,
    kex: usize,
    with_size: bool,
    size_col: usize,
    det0: usize,
    k: usize,
    centroid: Point3<f64>,
}

impl Level {
    /// Every `stride`-th vertex and the landmark vertices, with B at them.
    fn new(prior: &ShapePrior, detail: &DetailBasis, columns: &Columns, stride: usize, lm_vertices: &[usize]) -> Level {
        let Columns {
            with_size,
            size_col,
            det0,
            k,
            centroid,
            ..
        } = *columns;
        let n = prior.mean.len();
        let mut sample: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
        sample.extend(lm_vertices);
        sample.sort_unstable();
        sample.dedup();
        let slot: std::collections::HashMap<usize, usize> = sample.iter().enumerate().map(|(r, &v)| (v, r)).collect();
        let mut b = faer::Mat::<f64>::zeros(3 * sample.len(), k);
        for (j, mode) in prior.identity.iter().chain(&prior.expressions).enumerate() {
            let col = crate::linalg::column_mut(b.as_mut(), j);
            for (r, &v) in sample.iter().enumerate() {
                for c in 0..3 {
                    col[3 * r + c] = mode[3 * v + c] as f64;
                }
            }
        }
        if with_size {
            let col = crate::linalg::column_mut(b.as_mut(), size_col);
            for (r, &v) in sample.iter().enumerate() {
                for c in 0..3 {
                    col[3 * r + c] = prior.mean[v][c] - centroid[c];
                }
            }
        }
        for j in 0..detail.count() {
            let col = crate::linalg::column_mut(b.as_mut(), det0 + j);
            for (r, &v) in sample.iter().enumerate() {
                let (phi, n) = (detail.value(v, j), detail.normals[v]);
                for c in 0..3 {
                    col[3 * r + c] = phi * n[c];
                }
            }
        }
        let rows: Vec<f32> = (0..b.nrows())
            .flat_map(|r| (0..k).map(move |j| (r, j)))
            .map(|(r, j)| b[(r, j)] as f32)
            .collect();
        // Fixed parts of the normal equations, from the f32 rows the
        // iterations read (the fit subtracts an inactive landmark's rows
        // from lm_gram): BᵀB (the weak point-to-point pull acts on every
        // sample vertex) and Σ B_lᵀ B_l over the landmark rows.
        let btb = crate::linalg::self_gram(faer::MatRef::from_row_major_slice(&rows, b.nrows(), k));
        let lm_rows = faer::Mat::<f64>::from_fn(3 * lm_vertices.len(), k, |i, j| {
            f64::from(rows[(3 * slot[&lm_vertices[i / 3]] + i % 3) * k + j])
        });
        let lm_gram = crate::linalg::self_gram(lm_rows.as_ref());
        Level {
            sample,
            slot,
            rows,
            btb,
            lm_gram,
        }
    }

    /// The x, y and z rows of B (each of `k` modes) at sample vertex `row`.
    fn block(&self, row: usize, k: usize) -> (&[f32], &[f32], &[f32]) {
        let (bx, rest) = self.rows[3 * row * k..3 * (row + 1) * k].split_at(k);
        let (by, bz) = rest.split_at(k);
        (bx, by, bz)
    }

    /// B as a `3|S| × k` matrix (row-major).
    fn modes(&self, k: usize) -> faer::MatRef<'_, f32> {
        faer::MatRef::from_row_major_slice(&self.rows, self.rows.len() / k.max(1), k)
    }

    /// `B x`: the displacement from the mean at each sample vertex (one product).
    fn displacement(&self, x: &DVector<f64>) -> Vec<nalgebra::Vector3<f64>> {
        let k = x.len();
        let x: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let bx = crate::linalg::product(self.modes(k), faer::MatRef::from_column_major_slice(&x, k, 1));
        let at = |i: usize| f64::from(bx[(i, 0)]);
        (0..self.sample.len())
            .map(|r| nalgebra::Vector3::new(at(3 * r), at(3 * r + 1), at(3 * r + 2)))
            .collect()
    }
}

/// Smooth normal displacements of the prior's mean face: `value(v, j)` is
/// the Gaussian of radius `width` around centre `j` at vertex `v`, moving
/// it along `normals[v]`; each coefficient has the prior standard deviation `sd`.
struct DetailBasis {
    /// Row-major `n × count` values (zero columns when there are no centres).
    values: Vec<f64>,
    count: usize,
    normals: Vec<nalgebra::Vector3<f64>>,
    sd: f64,
}

impl DetailBasis {
    fn new(prior: &ShapePrior, triangles: &[[u32; 3]], options: &PriorFitOptions, iod: f64) -> DetailBasis {
        let n = prior.mean.len();
        let count = if options.detail_sd_iod > 0.0 {
            options.detail_modes.min(n)
        } else {
            0
        };
        // Along smoothed normals: where the surface creases (eyelids,
        // nostrils, lips) neighbouring normals differ, and bumps along them
        // would fold small triangles over.
        let mesh = TriMesh::new(prior.mean.clone(), triangles.to_vec());
        let mut normals = vertex_normals(&mesh, NormalWeighting::Angle);
        let edges = crate::mesh::topology::Edges::new(&mesh);
        for _ in 0..options.detail_normal_smoothing {
            let mut sum = normals.clone();
            for &[a, b] in &edges.edges {
                let (a, b) = (a as usize, b as usize);
                sum[a] += normals[b];
                sum[b] += normals[a];
            }
            for (n, s) in normals.iter_mut().zip(&sum) {
                *n = s.try_normalize(0.0).unwrap_or(*n);
            }
        }
        // Centres by farthest-point sampling from vertex 0: even cover, deterministic.
        let mut centres = Vec::with_capacity(count);
        let mut nearest = vec![f64::INFINITY; n];
        let mut next = 0;
        for _ in 0..count {
            centres.push(prior.mean[next]);
            let c = prior.mean[next];
            for (d, p) in nearest.iter_mut().zip(&prior.mean) {
                *d = d.min((p - c).norm_squared());
            }
            next = (0..n).max_by(|&a, &b| nearest[a].total_cmp(&nearest[b])).unwrap_or(0);
        }
        let two_w2 = 2.0 * (options.detail_width_iod * iod).powi(2);
        let mut values = vec![0.0; n * count];
        for (v, p) in prior.mean.iter().enumerate() {
            for (j, c) in centres.iter().enumerate() {
                values[v * count + j] = (-(p - c).norm_squared() / two_w2).exp();
            }
        }
        DetailBasis {
            values,
            count,
            normals,
            sd: options.detail_sd_iod * iod,
        }
    }

    fn count(&self) -> usize {
        self.count
    }

    fn value(&self, v: usize, j: usize) -> f64 {
        self.values[v * self.count + j]
    }

    /// Adds the displacement of coefficients `d` to `points`.
    fn add_to(&self, d: &[f64], points: &mut [Point3<f64>]) {
        if self.count == 0 {
            return;
        }
        use rayon::prelude::*;
        crate::parallel::install(|| {
            points.par_iter_mut().enumerate().for_each(|(v, p)| {
                let row = &self.values[v * self.count..(v + 1) * self.count];
                let a: f64 = row.iter().zip(d).map(|(phi, x)| phi * x).sum();
                *p += self.normals[v] * a;
            })
        });
    }
}

/// Minimises `½ xᵀ N x − gᵀ x` (N symmetric positive definite) with the
/// `bounded` unknowns in [0, 1]: blendshape weights outside that range are
/// not faces. Clamping an unconstrained solution is not enough, since the
/// other weights were chosen to compensate the clamped ones (it turned one
/// expression into a mix of opposite shapes on the simulated suite).
/// The free unknowns are eliminated first (one Cholesky factorisation):
/// what remains is the same problem on the bounded unknowns alone, with the
/// Schur complement as its matrix, a fraction of the size; the free
/// unknowns follow from the bounded ones by back-substitution.
fn box_constrained_solve(n: &DMatrix<f64>, g: &DVector<f64>, bounded: &[bool]) -> Option<DVector<f64>> {
    let k = g.len();
    let (free, boxed): (Vec<usize>, Vec<usize>) = (0..k).partition(|&j| !bounded[j]);
    let pick =
        |rows: &[usize], cols: &[usize]| DMatrix::<f64>::from_fn(rows.len(), cols.len(), |r, c| n[(rows[r], cols[c])]);
    let n_fb = pick(&free, &boxed);
    let g_b = DVector::<f64>::from_iterator(boxed.len(), boxed.iter().map(|&j| g[j]));
    // faer's blocked Cholesky (several times nalgebra's at this size), one
    // solve for [N_fb | g_f]: x_f = N_ff⁻¹ (g_f − N_fb x_b), so the reduced
    // problem in x_b has the matrix N_bb − N_bf N_ff⁻¹ N_fb and the vector
    // g_b − N_bf N_ff⁻¹ g_f.
    // Sequential: at this size (about 200 unknowns) threads cost more than they save.
    let mut factor = faer::Mat::<f64>::from_fn(free.len(), free.len(), |r, c| n[(free[r], free[c])]);
    let par = faer::Par::Seq;
    let mut scratch = dyn_stack::MemBuffer::new(faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
        free.len(),
        par,
        Default::default(),
    ));
    faer::linalg::cholesky::llt::factor::cholesky_in_place(
        factor.as_mut(),
        Default::default(),
        par,
        dyn_stack::MemStack::new(&mut scratch),
        Default::default(),
    )
    .ok()?;
    let mut solved = faer::Mat::<f64>::from_fn(free.len(), boxed.len() + 1, |r, c| {
        if c < boxed.len() { n_fb[(r, c)] } else { g[free[r]] }
    });
    faer::linalg::cholesky::llt::solve::solve_in_place_with_conj(
        factor.as_ref(),
        faer::Conj::No,
        solved.as_mut(),
        par,
        dyn_stack::MemStack::new(&mut []),
    );
    let ff_fb = DMatrix::<f64>::from_fn(free.len(), boxed.len(), |r, c| solved[(r, c)]);
    let ff_g = DVector::<f64>::from_fn(free.len(), |r, _| solved[(r, boxed.len())]);
    let schur = pick(&boxed, &boxed) - n_fb.transpose() * &ff_fb;
    let reduced_g = g_b - n_fb.transpose() * &ff_g;
    let x_b = unit_box_solve(&schur, &reduced_g)?;
    let x_f = ff_g - ff_fb * &x_b;
    let mut x = DVector::<f64>::zeros(k);
    for (r, &j) in free.iter().enumerate() {
        x[j] = x_f[r];
    }
    for (r, &j) in boxed.iter().enumerate() {
        x[j] = x_b[r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Minimises `½ xᵀ N x − gᵀ x` (N symmetric positive definite) over the
/// unit box. Active set first (unknowns that leave the box are fixed at the
/// bound they crossed and the rest re-solved), then projected coordinate
/// descent, which also releases bounds the active set fixed too eagerly.
fn unit_box_solve(n: &DMatrix<f64>, g: &DVector<f64>) -> Option<DVector<f64>> {
    let k = g.len();
    if k == 0 {
        return Some(DVector::zeros(0));
    }
    let mut fixed: Vec<Option<f64>> = vec![None; k];
    let mut x = DVector::<f64>::zeros(k);
    for _ in 0..k + 1 {
        let free: Vec<usize> = (0..k).filter(|&j| fixed[j].is_none()).collect();
        let mut rhs = DVector::<f64>::from_iterator(free.len(), free.iter().map(|&j| g[j]));
        for (r, &i) in free.iter().enumerate() {
            for (j, f) in fixed.iter().enumerate() {
                if let Some(b) = f {
                    rhs[r] -= n[(i, j)] * b;
                }
            }
        }
        let sub = DMatrix::<f64>::from_fn(free.len(), free.len(), |r, c| n[(free[r], free[c])]);
        let sol = sub.cholesky()?.solve(&rhs);
        let mut violated = false;
        for (r, &j) in free.iter().enumerate() {
            x[j] = sol[r];
            if !(0.0..=1.0).contains(&sol[r]) {
                fixed[j] = Some(sol[r].clamp(0.0, 1.0));
                violated = true;
            }
        }
        for (j, f) in fixed.iter().enumerate() {
            if let Some(b) = f {
                x[j] = *b;
            }
        }
        if !violated {
            break;
        }
    }
    // Projected coordinate descent, warm from the active-set point.
    let mut residual = g - n * &x;
    for _ in 0..200 {
        let mut largest: f64 = 0.0;
        for j in 0..k {
            let d = n[(j, j)];
            if d <= 0.0 {
                continue;
            }
            let new = (x[j] + residual[j] / d).clamp(0.0, 1.0);
            let delta = new - x[j];
            if delta != 0.0 {
                x[j] = new;
                residual.axpy(-delta, &n.column(j), 1.0);
                largest = largest.max(delta.abs());
            }
        }
        if largest < 1e-7 {
            break;
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_landmark_curve_pulls_only_from_beyond_its_tolerance() {
        let curve = LandmarkCurve {
            landmark: 62,
            points: vec![Point3::new(-1.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)],
            free: nalgebra::Vector3::z(),
            tolerance: 0.1,
        };
        assert_eq!(curve.closest(&Point3::new(0.5, 2.0, 3.0)), Point3::new(0.5, 0.0, 0.0));
        assert_eq!(curve.closest(&Point3::new(3.0, 1.0, 0.0)), Point3::new(1.0, 0.0, 0.0));
        // Within the tolerance across the curve, or off it only along the free direction: no pull.
        assert_eq!(curve.target(&Point3::new(0.2, 0.05, 0.0)), None);
        assert_eq!(curve.target(&Point3::new(0.2, 0.0, 5.0)), None);
        // Beyond it: back to the tolerance, keeping the offset along the free direction.
        let t = curve.target(&Point3::new(0.2, 1.0, 5.0)).unwrap();
        assert!((t - Point3::new(0.2, 0.1, 5.0)).norm() < 1e-12, "{t:?}");
    }

    #[test]
    fn fit_options_out_of_range_are_named() {
        assert_eq!(PriorFitOptions::default().validate(), Ok(()));
        let bad = |o: PriorFitOptions, name: &str| {
            let e = o.validate().unwrap_err();
            assert!(e.contains(name), "{e}");
        };
        bad(
            PriorFitOptions {
                iterations: 0,
                ..Default::default()
            },
            "iterations",
        );
        bad(
            PriorFitOptions {
                point_weight: -0.1,
                ..Default::default()
            },
            "point_weight",
        );
        bad(
            PriorFitOptions {
                noise_iod: [0.04, f64::NAN],
                ..Default::default()
            },
            "noise_iod[1]",
        );
        bad(
            PriorFitOptions {
                expression_noise_iod: Some([0.0, 0.03]),
                ..Default::default()
            },
            "expression_noise_iod[0]",
        );
        bad(
            PriorFitOptions {
                robust_scale: [1.0, -0.5],
                ..Default::default()
            },
            "robust_scale[1]",
        );
        bad(
            PriorFitOptions {
                front_robust_factor: 0.0,
                ..Default::default()
            },
            "front_robust_factor",
        );
        bad(
            PriorFitOptions {
                distance_limit: [10.0, 0.0],
                ..Default::default()
            },
            "distance_limit[1]",
        );
        bad(
            PriorFitOptions {
                size_sigma: f64::INFINITY,
                ..Default::default()
            },
            "size_sigma",
        );
    }

    /// The box-constrained minimiser satisfies the KKT conditions: zero
    /// gradient on free unknowns, a gradient pointing out of the box on
    /// unknowns held at a bound.
    #[test]
    fn box_constrained_solve_meets_kkt_conditions() {
        let k = 12;
        // A correlated SPD matrix and a right-hand side that pushes several
        // weights out of [0, 1].
        let a = DMatrix::<f64>::from_fn(20, k, |i, j| {
            ((i * 7 + j * 3) as f64 * 0.37).sin() + if i == j { 2.0 } else { 0.0 }
        });
        let n = a.transpose() * &a + DMatrix::<f64>::identity(k, k) * 0.01;
        let g = DVector::<f64>::from_fn(k, |i, _| 8.0 * ((i as f64) * 1.3).cos());
        let bounded: Vec<bool> = (0..k).map(|j| j >= 3).collect();
        let x = box_constrained_solve(&n, &g, &bounded).unwrap();
        let grad = &n * &x - &g;
        let mut at_bound = 0;
        for j in 0..k {
            if bounded[j] {
                assert!((-1e-12..=1.0 + 1e-12).contains(&x[j]), "x[{j}] = {}", x[j]);
            }
            let scale = 1e-6 * g.norm();
            if bounded[j] && x[j] <= 1e-12 {
                assert!(
                    grad[j] >= -scale,
                    "unknown {j} at 0 wants to decrease further: {}",
                    grad[j]
                );
                at_bound += 1;
            } else if bounded[j] && x[j] >= 1.0 - 1e-12 {
                assert!(
                    grad[j] <= scale,
                    "unknown {j} at 1 wants to increase further: {}",
                    grad[j]
                );
                at_bound += 1;
            } else {
                assert!(grad[j].abs() <= scale, "free unknown {j} has gradient {}", grad[j]);
            }
        }
        assert!(at_bound > 0, "the test should exercise the bounds");
        // Inside the box, the unconstrained solution comes back unchanged.
        let inner = &n * DVector::<f64>::from_element(k, 0.5);
        let y = box_constrained_solve(&n, &inner, &bounded).unwrap();
        assert!((y - DVector::<f64>::from_element(k, 0.5)).norm() < 1e-9);
    }
}
