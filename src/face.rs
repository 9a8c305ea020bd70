//! Face conventions shared by the library, the C ABI and the CLI: the
//! 68-point iBUG (300-W / Multi-PIE) landmark scheme, its 51-point variant
//! without the jaw line, and the inter-ocular distance the paper's error
//! figures are relative to. Indices are 0-based; "right" is the subject's.

use nalgebra::{Point3, Vector3};
use std::ops::Range;

/// Points of the full scheme.
pub const LANDMARKS: usize = 68;
/// Points of the scheme without the jaw line (iBUG 17-67), as many
/// annotation tools and datasets give it.
pub const LANDMARKS_WITHOUT_JAW: usize = 51;

/// The jaw line, from the right ear to the left; 8 is the chin.
pub const JAW: Range<usize> = 0..17;
pub const CHIN: usize = 8;
/// The eyebrows, right then left.
pub const BROWS: Range<usize> = 17..27;
/// The nose: bridge 27-30, tip 30, base 31-35.
pub const NOSE: Range<usize> = 27..36;
pub const NOSE_TIP: usize = 30;
/// The right eye (36 its outer corner) and the left eye (45 its outer corner).
pub const RIGHT_EYE: Range<usize> = 36..42;
pub const LEFT_EYE: Range<usize> = 42..48;
pub const RIGHT_EYE_OUTER: usize = 36;
pub const LEFT_EYE_OUTER: usize = 45;
/// The outer and the inner lip contours; 62 and 66 are the inner lips' midpoints.
pub const OUTER_LIPS: Range<usize> = 48..60;
pub const INNER_LIPS: Range<usize> = 60..68;
pub const INNER_UPPER_LIP: usize = 62;
pub const INNER_LOWER_LIP: usize = 66;

/// Inter-ocular distance of 68 iBUG landmarks: between the centroids of the
/// two eyes (points 36-41 and 42-47). NaN when any of them is missing.
pub fn inter_ocular_distance(landmarks: &[Point3<f64>]) -> f64 {
    if landmarks.len() < LEFT_EYE.end {
        return f64::NAN;
    }
    let centroid = |r: Range<usize>| {
        let n = r.len() as f64;
        landmarks[r].iter().map(|p| p.coords).sum::<Vector3<f64>>() / n
    };
    (centroid(RIGHT_EYE) - centroid(LEFT_EYE)).norm()
}

/// The landmarks in the 68-point order: 68 as given; 51 (iBUG 17-67) with
/// the jaw line missing (NaN). `None` for any other count.
pub fn to_68(points: &[Point3<f64>]) -> Option<Vec<Point3<f64>>> {
    match points.len() {
        LANDMARKS => Some(points.to_vec()),
        LANDMARKS_WITHOUT_JAW => {
            let mut full = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); JAW.len()];
            full.extend_from_slice(points);
            Some(full)
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scheme_covers_68_points_once() {
        let mut seen = [0; LANDMARKS];
        for r in [JAW, BROWS, NOSE, RIGHT_EYE, LEFT_EYE, OUTER_LIPS, INNER_LIPS] {
            r.for_each(|i| seen[i] += 1);
        }
        assert!(seen.iter().all(|&n| n == 1));
        assert_eq!(LANDMARKS - JAW.len(), LANDMARKS_WITHOUT_JAW);
        assert!(RIGHT_EYE.contains(&RIGHT_EYE_OUTER) && LEFT_EYE.contains(&LEFT_EYE_OUTER));
        assert!(INNER_LIPS.contains(&INNER_UPPER_LIP) && INNER_LIPS.contains(&INNER_LOWER_LIP));
    }

    #[test]
    fn fifty_one_points_become_68_without_the_jaw() {
        let pts: Vec<Point3<f64>> = (0..51).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let full = to_68(&pts).unwrap();
        assert_eq!(full.len(), 68);
        assert!(full[..17].iter().all(|p| p.x.is_nan()));
        assert_eq!(full[17].x, 0.0);
        assert_eq!(full[67].x, 50.0);
        assert!(to_68(&pts[..50]).is_none());
        // The eyes 2 apart: IOD 2; one missing eye corner: NaN.
        let mut lm = vec![Point3::origin(); 68];
        LEFT_EYE.for_each(|i| lm[i] = Point3::new(2.0, 0.0, 0.0));
        assert_eq!(inter_ocular_distance(&lm), 2.0);
        lm[40] = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(inter_ocular_distance(&lm).is_nan());
    }
}
