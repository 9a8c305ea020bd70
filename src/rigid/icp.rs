//! Iterative closest point: rigid (or similarity) alignment of points onto a
//! surface, point-to-point (Besl and McKay 1992, with Umeyama's solve) or
//! point-to-plane (Chen and Medioni 1992, linearised as in Low 2004), with
//! trimming of the worst pairs.

use super::{RigidError, Similarity, umeyama};
use crate::spatial::SurfaceIndex;
use nalgebra::{Matrix6, Point3, Rotation3, Vector3, Vector6};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum IcpMetric {
    PointToPoint,
    PointToPlane,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IcpOptions {
    pub metric: IcpMetric,
    /// Estimate a scale too (point-to-point only).
    pub with_scale: bool,
    pub max_iterations: usize,
    /// Keep this fraction of the pairs, the closest ones (1 keeps all).
    pub trim_fraction: f64,
    /// Ignore pairs farther apart than this (target units).
    pub max_distance: f64,
    /// Converged when an update moves no source point by more than this
    /// fraction of the source's bounding-box diagonal.
    pub tolerance: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions {
            metric: IcpMetric::PointToPlane,
            with_scale: false,
            max_iterations: 100,
            trim_fraction: 1.0,
            max_distance: f64::INFINITY,
            tolerance: 1e-12,
        }
    }
}

/// What an ICP run did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IcpReport {
    #[serde(skip)]
    pub transform: Similarity,
    pub iterations: usize,
    /// Root mean square distance of the kept pairs at the end.
    pub rms: f64,
    /// Fraction of the source points kept in the last iteration.
    pub inlier_fraction: f64,
    pub converged: bool,
}

/// Aligns `source` points onto the surface of `target`, starting from `initial`.
pub fn icp(
    source: &[Point3<f64>],
    target: &SurfaceIndex,
    initial: &Similarity,
    options: &IcpOptions,
) -> Result<IcpReport, RigidError> {
    if options.with_scale && options.metric == IcpMetric::PointToPlane {
        return Err(RigidError::Invalid(
            "scale estimation needs the point-to-point metric".into(),
        ));
    }
    if !(options.trim_fraction > 0.0 && options.trim_fraction <= 1.0) {
        return Err(RigidError::Invalid(format!(
            "trim_fraction {} is not in (0, 1]",
            options.trim_fraction
        )));
    }
    if options.max_distance.is_nan() || options.max_distance <= 0.0 || options.tolerance.is_nan() {
        return Err(RigidError::Invalid(
            "max_distance must be positive and tolerance a number".into(),
        ));
    }
    super::check_configuration(source)?;
    let finite: Vec<Point3<f64>> = source
        .iter()
        .filter(|p| p.iter().all(|x| x.is_finite()))
        .copied()
        .collect();
    let (lo, hi) = finite
        .iter()
        .fold((finite[0], finite[0]), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let diag = (hi - lo).norm() * initial.scale;
    let mut t = *initial;
    let mut report = IcpReport {
        transform: t,
        iterations: 0,
        rms: f64::NAN,
        inlier_fraction: 0.0,
        converged: false,
    };
    for iteration in 1..=options.max_iterations {
        let moved: Vec<Point3<f64>> = finite.iter().map(|p| t.apply(p)).collect();
        let hits = target.closest_points(&moved, options.max_distance);
        let mut pairs: Vec<(usize, f64)> = hits
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.map(|h| (i, h.distance)))
            .collect();
        if pairs.len() < 3 {
            return Err(RigidError::TooFewPoints {
                usable: pairs.len(),
                needed: 3,
            });
        }
        pairs.sort_by(|a, b| a.1.total_cmp(&b.1));
        pairs.truncate(((pairs.len() as f64 * options.trim_fraction).ceil() as usize).max(3));
        report.rms = (pairs.iter().map(|(_, d)| d * d).sum::<f64>() / pairs.len() as f64).sqrt();
        report.inlier_fraction = pairs.len() as f64 / finite.len() as f64;
        report.iterations = iteration;
        let update = match options.metric {
            IcpMetric::PointToPoint => {
                let s: Vec<Point3<f64>> = pairs.iter().map(|&(i, _)| moved[i]).collect();
                let d: Vec<Point3<f64>> = pairs.iter().map(|&(i, _)| hits[i].unwrap().point).collect();
                umeyama(&s, &d, None, options.with_scale)?
            }
            IcpMetric::PointToPlane => {
                let mut a = Matrix6::zeros();
                let mut b = Vector6::zeros();
                for &(i, _) in &pairs {
                    let h = hits[i].unwrap();
                    let n = target.normal_at(&h);
                    if n == Vector3::zeros() {
                        continue;
                    }
                    let p = moved[i].coords;
                    let j = Vector6::new(p.cross(&n).x, p.cross(&n).y, p.cross(&n).z, n.x, n.y, n.z);
                    let r = (p - h.point.coords).dot(&n);
                    a += j * j.transpose();
                    b -= j * r;
                }
                let x = a.cholesky().map(|c| c.solve(&b)).ok_or(RigidError::Degenerate(
                    "such that point-to-plane ICP is singular (a plane or a cylinder); use point-to-point",
                ))?;
                Similarity {
                    scale: 1.0,
                    rotation: Rotation3::new(Vector3::new(x[0], x[1], x[2])),
                    translation: Vector3::new(x[3], x[4], x[5]),
                }
            }
        };
        let step = moved.iter().map(|p| (update.apply(p) - p).norm()).fold(0.0, f64::max);
        t = update.then_after(&t);
        report.transform = t;
        if step <= options.tolerance * diag {
            report.converged = true;
            break;
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::grid;

    #[test]
    fn both_metrics_recover_a_known_motion_on_a_curved_surface() {
        let target = grid(12, |x, y| {
            0.08 * ((x - 6.0).powi(2) + 0.5 * (y - 6.0).powi(2)) + 0.3 * (x * 0.8).sin()
        });
        let index = SurfaceIndex::new(&target).unwrap();
        let truth = Similarity {
            scale: 1.0,
            rotation: Rotation3::from_euler_angles(0.04, -0.03, 0.05),
            translation: Vector3::new(0.2, -0.1, 0.15),
        };
        // Sources: the target's own vertices, moved away by the inverse motion.
        let inv = truth.inverse();
        let source: Vec<Point3<f64>> = target.positions.iter().map(|p| inv.apply(p)).collect();
        for metric in [IcpMetric::PointToPlane, IcpMetric::PointToPoint] {
            let options = IcpOptions {
                metric,
                max_iterations: 500,
                ..Default::default()
            };
            let r = icp(&source, &index, &Similarity::identity(), &options).unwrap();
            assert!(r.converged, "{metric:?} {r:?}");
            let angle = crate::rigid::rotation_angle_deg(&(r.transform.rotation * truth.rotation.inverse()));
            assert!(angle < 1e-6, "{metric:?}: {angle}");
            assert!(
                (r.transform.translation - truth.translation).norm() < 1e-6,
                "{metric:?}"
            );
            assert!(r.rms < 1e-7);
        }
    }

    #[test]
    fn bad_options_are_rejected() {
        let target = grid(3, |x, _| x * x * 0.1);
        let index = SurfaceIndex::new(&target).unwrap();
        let o = IcpOptions {
            with_scale: true,
            ..Default::default()
        };
        assert!(icp(&target.positions, &index, &Similarity::identity(), &o).is_err());
        let o = IcpOptions {
            trim_fraction: 0.0,
            ..Default::default()
        };
        assert!(icp(&target.positions, &index, &Similarity::identity(), &o).is_err());
    }
}
