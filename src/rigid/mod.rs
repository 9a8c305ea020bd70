//! Rigid and similarity alignment: Umeyama's closed form from point pairs
//! (with weights and optional scale, for scans in mm, cm or m), an
//! outlier-robust landmark alignment, degenerate landmark detection, and ICP.

pub mod icp;

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};
use serde::Serialize;

/// `x ↦ s R x + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    pub scale: f64,
    pub rotation: Rotation3<f64>,
    pub translation: Vector3<f64>,
}

impl Similarity {
    pub fn identity() -> Self {
        Similarity {
            scale: 1.0,
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    #[inline]
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords * self.scale + self.translation)
    }

    /// Directions and normals rotate only.
    #[inline]
    pub fn apply_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    pub fn inverse(&self) -> Self {
        let r = self.rotation.inverse();
        Similarity {
            scale: 1.0 / self.scale,
            rotation: r,
            translation: -(r * self.translation) / self.scale,
        }
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn then_after(&self, other: &Similarity) -> Similarity {
        Similarity {
            scale: self.scale * other.scale,
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation * self.scale + self.translation,
        }
    }

    /// The homogeneous 4 × 4 matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.rotation.matrix() * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
}

/// Why an alignment cannot be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RigidError {
    #[error("{source_len} source points but {target_len} target points")]
    LengthMismatch { source_len: usize, target_len: usize },
    #[error("{weights} weights for {points} point pairs")]
    WeightCount { weights: usize, points: usize },
    #[error("{usable} usable point pairs (finite, positive weight); at least {needed} are needed")]
    TooFewPoints { usable: usize, needed: usize },
    #[error("the points are {0}: the rotation is not determined")]
    Degenerate(&'static str),
    #[error("{0}")]
    Invalid(String),
}

/// The pairs usable for alignment: both points finite, weight positive.
fn usable_pairs(src: &[Point3<f64>], dst: &[Point3<f64>], weights: Option<&[f64]>) -> Result<Vec<usize>, RigidError> {
    if src.len() != dst.len() {
        return Err(RigidError::LengthMismatch {
            source_len: src.len(),
            target_len: dst.len(),
        });
    }
    if let Some(w) = weights {
        if w.len() != src.len() {
            return Err(RigidError::WeightCount {
                weights: w.len(),
                points: src.len(),
            });
        }
    }
    let finite = |p: &Point3<f64>| p.iter().all(|x| x.is_finite());
    Ok((0..src.len())
        .filter(|&i| finite(&src[i]) && finite(&dst[i]) && weights.is_none_or(|w| w[i] > 0.0 && w[i].is_finite()))
        .collect())
}

/// A power of two near the largest absolute value in `values` (1 when all
/// are 0): dividing by it is exact and brings coordinates near 1, so that
/// sums of squares neither overflow nor underflow whatever the units.
fn power_of_two_near_max(values: impl Iterator<Item = f64>) -> f64 {
    let m = values.map(f64::abs).fold(0.0, f64::max);
    if m > 0.0 && m.is_finite() {
        2f64.powi((m.log2().round() as i32).clamp(-1022, 1023))
    } else {
        1.0
    }
}

/// Checks that points determine a rotation: at least 3, not coincident and
/// not collinear (relative to their spread).
pub fn check_configuration(points: &[Point3<f64>]) -> Result<(), RigidError> {
    let finite: Vec<&Point3<f64>> = points.iter().filter(|p| p.iter().all(|x| x.is_finite())).collect();
    if finite.len() < 3 {
        return Err(RigidError::TooFewPoints {
            usable: finite.len(),
            needed: 3,
        });
    }
    let k = power_of_two_near_max(finite.iter().flat_map(|p| p.iter().copied()));
    let scaled: Vec<Point3<f64>> = finite.iter().map(|p| Point3::from(p.coords / k)).collect();
    let pts: Vec<&Point3<f64>> = scaled.iter().collect();
    let c: Vector3<f64> = pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / pts.len() as f64;
    let cov: Matrix3<f64> = pts.iter().map(|p| (p.coords - c) * (p.coords - c).transpose()).sum();
    let mut s = nalgebra::SymmetricEigen::new(cov).eigenvalues;
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    if s[0] <= 0.0 {
        return Err(RigidError::Degenerate("coincident"));
    }
    if s[1] <= 1e-12 * s[0] {
        return Err(RigidError::Degenerate("collinear"));
    }
    Ok(())
}

/// The weighted least-squares similarity (or rigid motion, without scale)
/// taking `src` onto `dst` (Umeyama 1991): minimises Σ wᵢ |s R srcᵢ + t − dstᵢ|².
/// Pairs with a non-finite point or a zero weight are ignored. Never returns
/// a reflection.
pub fn umeyama(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    weights: Option<&[f64]>,
    with_scale: bool,
) -> Result<Similarity, RigidError> {
    let idx = usable_pairs(src, dst, weights)?;
    let sp: Vec<Point3<f64>> = idx.iter().map(|&i| src[i]).collect();
    check_configuration(&sp)?;
    // Solved on exactly rescaled copies (coordinates and weights near 1), so
    // that any units, from nanometres to light years, give the same answer.
    let ks = power_of_two_near_max(idx.iter().flat_map(|&i| src[i].iter().copied()));
    let kd = power_of_two_near_max(idx.iter().flat_map(|&i| dst[i].iter().copied()));
    let kw = power_of_two_near_max(idx.iter().map(|&i| weights.map_or(1.0, |w| w[i])));
    let w = |i: usize| weights.map_or(1.0, |w| w[i]) / kw;
    let (s, d) = (|i: usize| src[i].coords / ks, |i: usize| dst[i].coords / kd);
    let total: f64 = idx.iter().map(|&i| w(i)).sum();
    let ms: Vector3<f64> = idx.iter().map(|&i| s(i) * w(i)).sum::<Vector3<f64>>() / total;
    let md: Vector3<f64> = idx.iter().map(|&i| d(i) * w(i)).sum::<Vector3<f64>>() / total;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for &i in &idx {
        let a = s(i) - ms;
        let b = d(i) - md;
        cov += b * a.transpose() * w(i);
        var_s += a.norm_squared() * w(i);
    }
    cov /= total;
    var_s /= total;
    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u.expect("U"), svd.v_t.expect("Vᵀ"));
    let sv = svd.singular_values;
    let mut sign = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        sign[(2, 2)] = -1.0;
    }
    // The SVD sorts singular values in decreasing order: the reflection fix flips the smallest.
    let r = u * sign * v_t;
    // In the rescaled frames: d = s' R s + t'; back in the callers' units
    // the scale is s' kd / ks and the translation t' kd.
    let scale = if with_scale {
        let trace = sv[0] * sign[(0, 0)] + sv[1] * sign[(1, 1)] + sv[2] * sign[(2, 2)];
        trace / var_s
    } else {
        ks / kd
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(RigidError::Degenerate("such that no positive scale fits"));
    }
    let rotation = Rotation3::from_matrix_unchecked(r);
    let t = (md - rotation * ms * scale) * kd;
    let result = Similarity {
        scale: scale * kd / ks,
        rotation,
        translation: t,
    };
    if !(result.scale.is_finite()
        && result.scale > 0.0
        && result
            .translation
            .iter()
            .chain(result.rotation.matrix().iter())
            .all(|x| x.is_finite()))
    {
        return Err(RigidError::Invalid(format!(
            "the similarity between these point sets is not representable in double precision (scale {:e})",
            result.scale
        )));
    }
    Ok(result)
}

/// A robust landmark alignment and which landmarks it trusted.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RobustAlignment {
    #[serde(skip)]
    pub transform: Similarity,
    /// Per pair: used in the final fit (false also for missing pairs).
    pub inliers: Vec<bool>,
    /// Per pair: distance after alignment (NaN for missing pairs).
    pub residuals: Vec<f64>,
    /// Root mean square residual over the inliers, in target units.
    pub inlier_rms: f64,
    /// Robust estimate of the landmark noise σ, in target units.
    pub noise_sigma: f64,
}

/// A deterministic xorshift generator for subset sampling.
struct XorShift(u64);

impl XorShift {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n as u64) as usize
    }
}

/// Aligns landmarks `src` onto `dst` while ignoring wrong ones: least median
/// of squares over 3-point subsets (all of them up to 20 pairs, else 1,500
/// drawn deterministically), then a weighted refit on the pairs within
/// 2.5 σ of the robust noise estimate, repeated until the inlier set is
/// stable. Missing landmarks (NaN) are skipped. With 68 landmarks it
/// tolerates up to about 40% wrong ones.
pub fn align_landmarks_robust(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    with_scale: bool,
) -> Result<RobustAlignment, RigidError> {
    let idx = usable_pairs(src, dst, None)?;
    let sp: Vec<Point3<f64>> = idx.iter().map(|&i| src[i]).collect();
    check_configuration(&sp)?;
    let n = idx.len();
    let residuals_of =
        |t: &Similarity| -> Vec<f64> { idx.iter().map(|&i| (t.apply(&src[i]) - dst[i]).norm()).collect() };
    let median_sq = |r: &[f64]| {
        let mut sq: Vec<f64> = r.iter().map(|x| x * x).collect();
        sq.sort_by(|a, b| a.total_cmp(b));
        sq[sq.len() / 2]
    };
    let mut best: Option<(f64, Similarity)> = None;
    let mut consider = |a: usize, b: usize, c: usize| {
        let s3 = [src[idx[a]], src[idx[b]], src[idx[c]]];
        let d3 = [dst[idx[a]], dst[idx[b]], dst[idx[c]]];
        if let Ok(t) = umeyama(&s3, &d3, None, with_scale) {
            let m = median_sq(&residuals_of(&t));
            if best.as_ref().is_none_or(|(bm, _)| m < *bm) {
                best = Some((m, t));
            }
        }
    };
    if n <= 20 {
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    consider(a, b, c);
                }
            }
        }
    } else {
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
        for _ in 0..1500 {
            let (a, b, c) = (rng.below(n), rng.below(n), rng.below(n));
            if a != b && b != c && a != c {
                consider(a, b, c);
            }
        }
    }
    let (lmeds, mut transform) = best.ok_or(RigidError::Degenerate("in no non-degenerate triple"))?;
    // Rousseeuw's robust σ from the least median, with a small-sample correction.
    let mut sigma = 1.4826 * (1.0 + 5.0 / (n.saturating_sub(3).max(1)) as f64) * lmeds.sqrt();
    let spread = sp.iter().map(|p| (p - sp[0]).norm()).fold(0.0, f64::max) * transform.scale;
    sigma = sigma.max(1e-9 * spread);
    let mut inliers: Vec<bool> = vec![];
    for _ in 0..10 {
        let r = residuals_of(&transform);
        let now: Vec<bool> = r.iter().map(|&x| x <= 2.5 * sigma).collect();
        if now == inliers {
            break;
        }
        inliers = now;
        let w: Vec<f64> = {
            let mut w = vec![0.0; src.len()];
            for (k, &i) in idx.iter().enumerate() {
                w[i] = if inliers[k] { 1.0 } else { 0.0 };
            }
            w
        };
        transform = umeyama(src, dst, Some(&w), with_scale)?;
        let r = residuals_of(&transform);
        let kept: Vec<f64> = r.iter().zip(&inliers).filter(|(_, k)| **k).map(|(x, _)| *x).collect();
        let rms = (kept.iter().map(|x| x * x).sum::<f64>() / kept.len() as f64).sqrt();
        sigma = rms.max(1e-9 * spread);
    }
    let r = residuals_of(&transform);
    let mut all_inliers = vec![false; src.len()];
    let mut residuals = vec![f64::NAN; src.len()];
    for (k, &i) in idx.iter().enumerate() {
        all_inliers[i] = inliers[k];
        residuals[i] = r[k];
    }
    let kept: Vec<f64> = r.iter().zip(&inliers).filter(|(_, k)| **k).map(|(x, _)| *x).collect();
    let inlier_rms = (kept.iter().map(|x| x * x).sum::<f64>() / kept.len().max(1) as f64).sqrt();
    Ok(RobustAlignment {
        transform,
        inliers: all_inliers,
        residuals,
        inlier_rms,
        noise_sigma: sigma,
    })
}

/// The angle of a rotation, in degrees, accurate near 0 (atan2 of sin and
/// cos, where `Rotation3::angle`'s arccos of the trace loses half the digits
/// and can return NaN for a numerically perfect rotation).
pub fn rotation_angle_deg(r: &Rotation3<f64>) -> f64 {
    let m = r.matrix();
    let sin = 0.5 * Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]).norm();
    let cos = 0.5 * (m.trace() - 1.0);
    sin.atan2(cos).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                Point3::new(
                    (t * 0.7).sin() * 50.0,
                    (t * 1.3).cos() * 40.0,
                    (t * 0.37).sin() * 30.0 + t * 0.1,
                )
            })
            .collect()
    }

    fn known() -> Similarity {
        Similarity {
            scale: 0.01,
            rotation: Rotation3::from_euler_angles(0.3, -1.1, 2.0),
            translation: Vector3::new(0.1, -0.2, 0.35),
        }
    }

    #[test]
    fn umeyama_recovers_a_similarity_exactly() {
        let src = cloud(40);
        let t = known();
        let dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        let est = umeyama(&src, &dst, None, true).unwrap();
        assert!((est.scale - t.scale).abs() < 1e-14);
        assert!(rotation_angle_deg(&(est.rotation * t.rotation.inverse())) < 1e-9);
        assert!((est.translation - t.translation).norm() < 1e-12);
        let rigid = umeyama(&src, &dst, None, false).unwrap();
        assert_eq!(rigid.scale, 1.0);
        // Inverse and composition.
        let id = est.inverse().then_after(&est);
        assert!((id.apply(&src[3]) - src[3]).norm() < 1e-9);
        assert!(
            (est.to_matrix() * src[5].to_homogeneous())
                .xyz()
                .metric_distance(&dst[5].coords)
                < 1e-12
        );
    }

    #[test]
    fn umeyama_is_the_same_in_any_units() {
        // Coordinates whose squares overflow or underflow f64, and huge weights.
        let src = cloud(30);
        let t = known();
        let dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        let reference = umeyama(&src, &dst, None, true).unwrap();
        for (ks, kd) in [(1e200, 1.0), (1.0, 1e-200), (1e-150, 1e150), (1e300, 1e300)] {
            let s: Vec<_> = src.iter().map(|p| Point3::from(p.coords * ks)).collect();
            let d: Vec<_> = dst.iter().map(|p| Point3::from(p.coords * kd)).collect();
            let w = vec![1e300; s.len()];
            let est = umeyama(&s, &d, Some(&w), true).unwrap();
            assert!(
                (est.scale / (reference.scale * kd / ks) - 1.0).abs() < 1e-12,
                "{ks} {kd}"
            );
            assert!(rotation_angle_deg(&(est.rotation * reference.rotation.inverse())) < 1e-9);
            assert!((est.translation / kd - reference.translation).norm() < 1e-12);
            let rigid = umeyama(&s, &d, None, false).unwrap();
            assert_eq!(rigid.scale, 1.0);
        }
        // A scale beyond f64 is an error, not an infinite transform.
        let s: Vec<_> = src.iter().map(|p| Point3::from(p.coords * 1e-300)).collect();
        let d: Vec<_> = dst.iter().map(|p| Point3::from(p.coords * 1e300)).collect();
        assert!(matches!(umeyama(&s, &d, None, true), Err(RigidError::Invalid(_))));
    }

    #[test]
    fn degenerate_inputs_are_named() {
        let line: Vec<_> = (0..5).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0)).collect();
        assert_eq!(
            umeyama(&line, &line, None, true),
            Err(RigidError::Degenerate("collinear"))
        );
        let same = vec![Point3::new(1.0, 1.0, 1.0); 4];
        assert_eq!(check_configuration(&same), Err(RigidError::Degenerate("coincident")));
        let two = cloud(2);
        assert!(matches!(
            umeyama(&two, &two, None, false),
            Err(RigidError::TooFewPoints { usable: 2, needed: 3 })
        ));
        let mut nan = cloud(3);
        nan[1].x = f64::NAN;
        assert!(matches!(
            umeyama(&nan, &cloud(3), None, false),
            Err(RigidError::TooFewPoints { usable: 2, .. })
        ));
        assert!(matches!(
            umeyama(&cloud(3), &cloud(4), None, false),
            Err(RigidError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn wrong_landmarks_do_not_ruin_the_pose() {
        let src = cloud(68);
        let t = known();
        let mut dst: Vec<_> = src.iter().map(|p| t.apply(p)).collect();
        // Two landmarks 5 cm off (target units: metres), one missing.
        dst[10].x += 0.05;
        dst[40].z -= 0.05;
        dst[50] = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        let plain = umeyama(&src, &dst, None, true).unwrap();
        let robust = align_landmarks_robust(&src, &dst, true).unwrap();
        let err = |e: &Similarity| rotation_angle_deg(&(e.rotation * t.rotation.inverse()));
        assert!(err(&robust.transform) < 1e-6, "{}", err(&robust.transform));
        assert!(err(&plain) > err(&robust.transform));
        assert!(!robust.inliers[10] && !robust.inliers[40] && !robust.inliers[50]);
        assert_eq!(robust.inliers.iter().filter(|x| **x).count(), 65);
        assert!(robust.residuals[50].is_nan());
    }
}
