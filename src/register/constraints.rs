//! Stage 4: the paper's extra constraints (section 3.3), fixed for the
//! whole fit: the neck boundary held on a plane, the back of the head held
//! to the start shape where the scan has no data, and the inner-lip
//! boundary matched to the scan's mouth curve; and the per-vertex targets
//! they add to at every iteration.

use super::options::{RegistrationOptions, Schedule};
use super::template::Template;
use crate::face;
use crate::spatial::points::fit_plane;
use nalgebra::{Point3, Vector3};

/// Per vertex, the weighted sum of its targets and their total weight:
/// the data, landmark and constraint terms of one Gauss-Newton iteration.
pub struct Targets {
    pub weight: Vec<f64>,
    pub weighted_sum: Vec<Vector3<f64>>,
}

impl Targets {
    pub fn new(vertices: usize) -> Targets {
        Targets {
            weight: vec![0.0; vertices],
            weighted_sum: vec![Vector3::zeros(); vertices],
        }
    }

    /// Pulls vertex `i` towards `p` with `weight`.
    pub fn add(&mut self, i: usize, weight: f64, p: &Point3<f64>) {
        self.weight[i] += weight;
        self.weighted_sum[i] += p.coords * weight;
    }
}

/// The constraints of one registration.
pub struct Constraints {
    /// A point on the neck plane and its normal.
    pub neck_plane: Option<(Point3<f64>, Vector3<f64>)>,
    /// The scan's inner-lip curve (open mouths only).
    pub mouth_curve: Option<Vec<Point3<f64>>>,
    /// Per vertex, whether it is on the back-of-head shell.
    pub back: Vec<bool>,
    pub weight: f64,
}

impl Constraints {
    /// The constraints `options` and `schedule` ask for, from the start shape
    /// (`start`, the template's topology) and the scan's landmarks.
    pub fn new(
        template: &Template,
        start: &[Point3<f64>],
        scan_landmarks: &[Point3<f64>],
        iod: f64,
        options: &RegistrationOptions,
        schedule: &Schedule,
    ) -> Constraints {
        let neck_plane = if schedule.neck_plane && template.regions.neck_boundary.len() >= 3 {
            Some(fit_plane(
                template.regions.neck_boundary.iter().map(|&v| start[v as usize]),
            ))
        } else {
            None
        };
        // The mouth-boundary constraint acts on open mouths: with the lips
        // closed, the template's mouth hole lies behind the lips' contact line
        // and pulling it onto that line folds the lips.
        let mouth_open = scan_landmarks.len() > face::INNER_LOWER_LIP
            && (scan_landmarks[face::INNER_UPPER_LIP] - scan_landmarks[face::INNER_LOWER_LIP]).norm() > 0.15 * iod;
        let mouth_curve = if options.mouth_curve && mouth_open {
            mouth_curve_from_landmarks(scan_landmarks)
        } else {
            None
        };
        let mut back = vec![false; start.len()];
        if options.back_shell {
            for &v in &template.regions.back {
                back[v as usize] = true;
            }
        }
        Constraints {
            neck_plane,
            mouth_curve,
            back,
            weight: options.constraint_weight,
        }
    }

    /// Adds the neck-plane and mouth-curve targets of the current vertices
    /// `v`; a mouth vertex farther than `reach` from the curve is left free.
    pub fn add_boundary_targets(&self, template: &Template, v: &[Point3<f64>], reach: f64, targets: &mut Targets) {
        if let Some((c, nrm)) = &self.neck_plane {
            for &i in &template.regions.neck_boundary {
                let p = v[i as usize];
                let q = p - nrm * (p - c).dot(nrm);
                targets.add(i as usize, self.weight, &q);
            }
        }
        if let Some(curve) = &self.mouth_curve {
            let ml = &template.regions.mouth_loop;
            for (k, &i) in ml.iter().enumerate() {
                let (prev, next) = (
                    v[ml[(k + ml.len() - 1) % ml.len()] as usize],
                    v[ml[(k + 1) % ml.len()] as usize],
                );
                let tangent = (next - prev).try_normalize(0.0).unwrap_or_else(Vector3::x);
                if let Some(q) = curve_plane_point(curve, &v[i as usize], &tangent) {
                    if (q - v[i as usize]).norm() < reach {
                        targets.add(i as usize, self.weight, &q);
                    }
                }
            }
        }
    }
}

/// The inner-lip curve of a scan from landmarks 60-67 (closed polyline,
/// Catmull-Rom refined): `None` when any of them is missing.
pub fn mouth_curve_from_landmarks(landmarks: &[Point3<f64>]) -> Option<Vec<Point3<f64>>> {
    let ring: Vec<Point3<f64>> = face::INNER_LIPS
        .map(|i| landmarks.get(i).copied())
        .collect::<Option<_>>()?;
    if !ring.iter().all(|p| p.iter().all(|x| x.is_finite())) {
        return None;
    }
    let n = ring.len();
    let mut out = Vec::new();
    for i in 0..n {
        let (p0, p1, p2, p3) = (ring[(i + n - 1) % n], ring[i], ring[(i + 1) % n], ring[(i + 2) % n]);
        for k in 0..8 {
            let t = k as f64 / 8.0;
            let (t2, t3) = (t * t, t * t * t);
            let c = p1.coords * 2.0
                + (p2 - p0) * t
                + (p0.coords * 2.0 - p1.coords * 5.0 + p2.coords * 4.0 - p3.coords) * t2
                + (p1.coords * 3.0 - p0.coords - p2.coords * 3.0 + p3.coords) * t3;
            out.push(Point3::from(c * 0.5));
        }
    }
    Some(out)
}

/// The point of a closed polyline on the plane through `p` with normal
/// `n`, nearest `p` (`None` when the plane misses the curve).
fn curve_plane_point(curve: &[Point3<f64>], p: &Point3<f64>, n: &Vector3<f64>) -> Option<Point3<f64>> {
    let mut best: Option<(f64, Point3<f64>)> = None;
    for i in 0..curve.len() {
        let (a, b) = (curve[i], curve[(i + 1) % curve.len()]);
        let (da, db) = ((a - p).dot(n), (b - p).dot(n));
        if da * db <= 0.0 && da != db {
            let q = a + (b - a) * (da / (da - db));
            let d = (q - p).norm();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, q));
            }
        }
    }
    best.map(|(_, q)| q)
}
