//! Synthetic skin colour for simulated scans: a per-vertex albedo on the
//! ICT topology, different for every seed, so that colour registration and
//! the colour model can be tested against a known truth. It is a procedural
//! stand-in, not a measured albedo model: a skin tone between light and
//! dark, redder lips and cheeks, darker brows, hair colour on the scalp,
//! and a few broad blotches, each with a strength drawn per person.
//!
//! Regions are placed from the ICT neutral face's landmarks (centimetres,
//! y up, the nose towards +z), so they sit on the same vertices for every
//! identity and expression.

use crate::model::ict::IctModel;
use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// RGB in [0, 1] for every vertex of `model`'s topology, for person `seed`.
pub fn synthetic_albedo(model: &IctModel, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = StdRng::seed_from_u64(seed ^ 0xA1BE_D0C0_10A5_5EED);
    let p = &model.neutral.positions;
    let lm: Vec<Point3<f64>> = model.landmarks.iter().map(|&v| p[v as usize]).collect();
    let lerp = |a: [f64; 3], b: [f64; 3], t: f64| -> [f64; 3] { [0, 1, 2].map(|i| a[i] + t * (b[i] - a[i])) };
    // Person: skin tone along a light-dark axis, with a little hue of its own.
    let tone = rng.random_range(0.0..1.0);
    let mut skin = lerp([0.86, 0.68, 0.58], [0.38, 0.25, 0.19], tone);
    for c in &mut skin {
        *c *= rng.random_range(0.95..1.05);
    }
    let lips = lerp(skin, [0.62, 0.26, 0.28], rng.random_range(0.35..0.8));
    let hair = lerp(
        [0.12, 0.08, 0.06],
        [0.70, 0.55, 0.33],
        rng.random_range(0.0f64..1.0).powi(2),
    );
    // Brows: the hair's colour, darker, over a darkened skin.
    let brows = lerp(skin.map(|c| c * 0.4), hair.map(|c| c * 0.6), rng.random_range(0.3..0.8));
    let cheek_red = rng.random_range(0.0..0.35);
    // Broad blotches (3-6 cm) of brighter or darker skin.
    let blotches: Vec<(Point3<f64>, f64, f64)> = (0..4)
        .map(|_| {
            let centre = p[rng.random_range(0..p.len())];
            (centre, rng.random_range(3.0..6.0), rng.random_range(-0.08..0.08))
        })
        .collect();
    let lip_outline: Vec<Point3<f64>> = (48..60).map(|i| lm[i]).collect();
    let brow_lines = [
        (17..22).map(|i| lm[i]).collect::<Vec<_>>(),
        (22..27).map(|i| lm[i]).collect(),
    ];
    let cheeks = [
        Point3::from((lm[2].coords + lm[31].coords) / 2.0),
        Point3::from((lm[14].coords + lm[35].coords) / 2.0),
    ];
    let brow_top = lm[19].y.max(lm[24].y);
    let brow_depth = (lm[19].z + lm[24].z) / 2.0;
    p.iter()
        .map(|q| {
            let mut c = skin;
            // Cheeks: a soft red flush.
            let flush: f64 = cheeks
                .iter()
                .map(|k| (-(q - k).norm_squared() / (2.0 * 1.6f64.powi(2))).exp())
                .sum();
            c = lerp(c, [0.80, 0.35, 0.35], cheek_red * flush.min(1.0));
            // Lips: inside the outer lip contour (seen from the front), soft edge.
            let lip = region_weight(q, &lip_outline, 0.12);
            c = lerp(c, lips, lip);
            // Brows: a band about the brow landmarks' polylines.
            let brow = brow_lines
                .iter()
                .map(|line| {
                    let d = polyline_distance(q, line);
                    smooth_step(0.45, 0.25, d)
                })
                .fold(0.0, f64::max);
            c = lerp(c, brows, brow);
            // Scalp: high above the brows, or far behind them (the back of the head).
            let scalp = smooth_step(2.5, 4.5, (q.y - brow_top) + 0.6 * (brow_depth - q.z));
            c = lerp(c, hair, scalp);
            let shade: f64 = blotches
                .iter()
                .map(|(k, w, a)| a * (-(q - k).norm_squared() / (2.0 * w * w)).exp())
                .sum();
            c.map(|x| (x * (1.0 + shade)).clamp(0.0, 1.0))
        })
        .collect()
}

/// 0 below `a`, 1 above `b` (or the reverse when `a > b`), smooth in between.
fn smooth_step(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Distance from `q` to the polyline through `line`.
fn polyline_distance(q: &Point3<f64>, line: &[Point3<f64>]) -> f64 {
    line.windows(2)
        .map(|s| {
            let (a, b) = (s[0], s[1]);
            let ab = b - a;
            let t = ((q - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            (q - (a + ab * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// 1 inside the closed contour `outline` seen along z (and within 1.5 cm of
/// its depth, so the back of the head is not "inside"), falling to 0 over
/// `edge` outside it.
fn region_weight(q: &Point3<f64>, outline: &[Point3<f64>], edge: f64) -> f64 {
    let depth = outline.iter().map(|p| p.z).sum::<f64>() / outline.len() as f64;
    if (q.z - depth).abs() > 1.5 {
        return 0.0;
    }
    let n = outline.len();
    let mut inside = false;
    let mut d = f64::INFINITY;
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) * (b.x - a.x) / (b.y - a.y) {
            inside = !inside;
        }
        let (ax, ay, bx, by) = (a.x, a.y, b.x, b.y);
        let (ex, ey) = (bx - ax, by - ay);
        let t = (((q.x - ax) * ex + (q.y - ay) * ey) / (ex * ex + ey * ey).max(1e-12)).clamp(0.0, 1.0);
        d = d.min(((q.x - ax - t * ex).powi(2) + (q.y - ay - t * ey).powi(2)).sqrt());
    }
    if inside { 1.0 } else { smooth_step(edge, 0.0, d) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lips_are_redder_and_brows_darker_than_the_cheek_skin_and_people_differ() {
        let Ok(model) = IctModel::built_in() else {
            return;
        };
        let a = synthetic_albedo(&model, 1);
        let b = synthetic_albedo(&model, 2);
        assert_eq!(a.len(), model.neutral.vertex_count());
        assert!(a.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
        // The upper-lip centre (landmark 51's vertex is on the contour; the
        // midpoint of 51 and 62 is inside) and a brow landmark.
        let lm = |i: usize| model.landmarks[i] as usize;
        let p = &model.neutral.positions;
        let lip_mid = Point3::from((p[lm(51)].coords + p[lm(62)].coords) / 2.0);
        let nearest = |q: Point3<f64>| {
            (0..p.len())
                .min_by(|&i, &j| (p[i] - q).norm().total_cmp(&(p[j] - q).norm()))
                .unwrap()
        };
        let (lip, brow, forehead) = (
            nearest(lip_mid),
            lm(19),
            nearest(Point3::from(
                (p[lm(19)].coords + p[lm(24)].coords) / 2.0 + nalgebra::Vector3::new(0.0, 1.5, 0.0),
            )),
        );
        let redness = |c: [f64; 3]| c[0] - c[1];
        let brightness = |c: [f64; 3]| c.iter().sum::<f64>();
        for albedo in [&a, &b] {
            assert!(
                redness(albedo[lip]) > redness(albedo[forehead]) + 0.05,
                "lip {:?} forehead {:?}",
                albedo[lip],
                albedo[forehead]
            );
            assert!(
                brightness(albedo[brow]) < brightness(albedo[forehead]) - 0.2,
                "brow {:?} forehead {:?}",
                albedo[brow],
                albedo[forehead]
            );
        }
        let differ = a.iter().zip(&b).filter(|(x, y)| (x[0] - y[0]).abs() > 0.02).count();
        assert!(differ > a.len() / 2, "two people's skin differs ({differ} vertices)");
    }
}
