//! The inner lips of an open mouth, bounded by the opening the scan shows
//! between them.
//!
//! Without landmarks, nothing but the surface tells the detection's prior
//! fit where the lips are, and the surface says little there:
//! point-to-plane residuals let the lips slide along the skin, and over the
//! mouth's opening there is no scan to hold them. On a held-out facebench
//! scan (a fearful face, mouth open) the fit shut the mouth, 8-11 mm from
//! the true inner lips, and the registration was 2.3 mm off against 0.7
//! with annotated landmarks. The opening is the evidence: seen from the
//! front, an open mouth is a gap in the scan, and the gap's upper and
//! lower rims are where the lips part.
//!
//! The gap is found in a depth image of the scan along the face's forward
//! direction at the detected pose, not among the scan's boundary loops: in
//! a range scan the opening's rim often runs into the outer boundary (a
//! crack at a mouth corner seen at a grazing angle), and two views overlap.
//! Each rim then bounds its lip's three inner landmarks in the prior fit
//! ([`crate::model::prior::LandmarkCurve`]): one that strays farther than
//! a tolerance from it is pulled back, one within it is left to the surface.

use super::Template;
use crate::face;
use crate::mesh::TriMesh;
use crate::model::prior::LandmarkCurve;
use crate::rigid::Similarity;
use nalgebra::{Point3, Vector3};

/// The depth image spans this many inner-lip widths (corner 60 to corner
/// 64) either side of the inner lips' centre, in cells of `CELL` widths
/// (about 1 mm on an adult face).
const HALF_EXTENT: f64 = 0.75;
const CELL: f64 = 0.02;
/// An opening spans at least this share of the inner-lip width side to side ...
const MIN_SPAN: f64 = 0.5;
/// ... is open this much (height over width) ...
const HEIGHT: [f64; 2] = [0.08, 0.9];
/// ... and its middle lies within this many widths of the template's inner
/// lips at the pose (which the search finds to a few millimetres).
const MAX_OFFSET: f64 = 0.25;

/// The rims of an open mouth's opening, in the scan's frame, each from
/// one mouth corner to the other: the upper lip's inner edge (where iBUG
/// 61-63 lie) and the lower lip's (65-67).
pub(crate) struct LipRims {
    pub upper: Vec<Point3<f64>>,
    pub lower: Vec<Point3<f64>>,
}

/// How far (in IODs) an inner-lip landmark may stray from its rim, across
/// the face, before the rim pulls it back. The rim seen from the front is
/// not the template's inner-lip vertex: the lips curl into the mouth, and
/// facebench's open mouths have their true inner-lip landmarks 1-2 mm
/// inside the rims (the lower one below its rim), so a close pull moves
/// good fits. A mouth fitted shut lies 8-11 mm (0.12-0.17 IOD) off.
/// facebench without landmarks, per case, with the rims at 0.04 / 0.07 /
/// 0.1: the neutral h01 (its lips part a little) 0.53 / 0.45 / 0.45 mm
/// against 0.45 without the rims, the fearful h07 0.85 / 0.80 / 0.80
/// against 0.80, and the shut k13 0.80 / 0.80 / 0.81 against 2.27.
const RIM_TOLERANCE_IOD: f64 = 0.1;

impl LipRims {
    /// The prior fit's curves for the six inner-lip landmarks between the
    /// corners (the corners are where the rims meet, which a gap that
    /// narrows to a slit does not show): free along the face's forward
    /// direction (`forward`, template frame), since a rim seen from the front
    /// says where the lips part, not how deep their edge lies. `iod` in scan
    /// units.
    pub(crate) fn curves(
        &self,
        template: &Template,
        pose: &Similarity,
        forward: &Vector3<f64>,
        iod: f64,
    ) -> Vec<LandmarkCurve> {
        let free = pose.rotation * forward;
        [
            (61, &self.upper),
            (62, &self.upper),
            (63, &self.upper),
            (65, &self.lower),
            (66, &self.lower),
            (67, &self.lower),
        ]
        .into_iter()
        .filter(|&(l, _)| template.landmarks.get(l).is_some_and(|&v| v != u32::MAX))
        .map(|(landmark, rim)| LandmarkCurve {
            landmark,
            points: rim.clone(),
            free,
            tolerance: RIM_TOLERANCE_IOD * iod,
        })
        .collect()
    }
}

/// The rims of the scan's mouth opening, or `None` when the scan shows no
/// open mouth at `pose` (template frame to the scan's) or the template
/// lacks the inner-lip landmarks. `forward` is the template face's
/// outward direction.
pub(crate) fn mouth_opening_rims(
    template: &Template,
    pose: &Similarity,
    forward: &Vector3<f64>,
    scan: &TriMesh,
) -> Option<LipRims> {
    let landmark = |l: usize| {
        let v = *template.landmarks.get(l)?;
        template.mesh.positions.get(v as usize).copied()
    };
    let inner: Vec<Point3<f64>> = face::INNER_LIPS.map(landmark).collect::<Option<_>>()?;
    let (right, left) = (inner[0], inner[4]);
    let width = (left - right).norm();
    if !width.is_finite() || width <= 0.0 {
        return None;
    }
    // The mouth's frame in the template, in units of the width: across
    // from corner 60 to corner 64, out of the face, and up towards the nose.
    let centre = Point3::from(inner.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 8.0);
    let across = (left - right) / width;
    let out = (forward - across * forward.dot(&across)).try_normalize(1e-9)?;
    let mut up = out.cross(&across);
    if (landmark(face::NOSE_TIP)? - centre).dot(&up) < 0.0 {
        up = -up;
    }
    let to_template = pose.inverse();
    let local = |p: &Point3<f64>| {
        let d = to_template.apply(p) - centre;
        Vector3::new(d.dot(&across), d.dot(&up), d.dot(&out)) / width
    };
    let to_scan = |u: f64, v: f64, z: f64| pose.apply(&(centre + (across * u + up * v + out * z) * width));

    let depth = DepthImage::of(scan, local);
    let opening = depth.mouth_opening()?;

    // The rims: per column of the opening, the surface just above and just
    // below it, in the scan's frame.
    let mut upper = Vec::new();
    let mut lower = Vec::new();
    for (column, gap) in (opening.first_column..).zip(&opening.gap) {
        let Some((lo, hi)) = *gap else { continue };
        let on_surface = |row: usize| depth.at(column, row).map(|z| to_scan(depth.u(column), depth.v(row), z));
        upper.extend(on_surface(hi + 1));
        lower.extend(lo.checked_sub(1).and_then(on_surface));
    }
    (upper.len() >= 2 && lower.len() >= 2).then_some(LipRims { upper, lower })
}

/// The scan seen along the face's forward direction: per cell of a square
/// grid about the mouth, the front-most depth of the surface, in the
/// mouth's local frame (units of the inner-lip width).
struct DepthImage {
    side: usize,
    depth: Vec<Option<f64>>,
}

/// An opening: the first grid column it spans and, per column from there,
/// its lowest and highest row (`None` where a ragged opening skips a column).
struct Opening {
    first_column: usize,
    gap: Vec<Option<(usize, usize)>>,
}

impl DepthImage {
    fn of(scan: &TriMesh, local: impl Fn(&Point3<f64>) -> Vector3<f64>) -> DepthImage {
        let side = (2.0 * HALF_EXTENT / CELL).round() as usize;
        let mut depth: Vec<Option<f64>> = vec![None; side * side];
        // Cell coordinates: cell (i, j) spans [i, i + 1] × [j, j + 1].
        let cell_of = |p: &Vector3<f64>| [(p.x + HALF_EXTENT) / CELL, (p.y + HALF_EXTENT) / CELL];
        for t in &scan.triangles {
            let [a, b, c] = t.map(|i| local(&scan.positions[i as usize]));
            let near = |p: &Vector3<f64>| p.x.abs() <= HALF_EXTENT + CELL && p.y.abs() <= HALF_EXTENT + CELL;
            // Any surface closes the opening, teeth or a tongue too: a mouth
            // whose inside the scan shows is left to the surface fit.
            if !(near(&a) || near(&b) || near(&c)) {
                continue;
            }
            crate::render::covered_pixels([&a, &b, &c].map(cell_of), side, side, |i, j, [wa, wb, wc]| {
                let z = wa * a.z + wb * b.z + wc * c.z;
                let d = &mut depth[j * side + i];
                if d.is_none_or(|old| z > old) {
                    *d = Some(z);
                }
            });
        }
        DepthImage { side, depth }
    }

    fn u(&self, column: usize) -> f64 {
        (column as f64 + 0.5) * CELL - HALF_EXTENT
    }

    fn v(&self, row: usize) -> f64 {
        self.u(row)
    }

    fn at(&self, column: usize, row: usize) -> Option<f64> {
        if column < self.side && row < self.side {
            self.depth[row * self.side + column]
        } else {
            None
        }
    }

    /// The widest gap in the image that the surface encloses (it touches
    /// no edge of the image) and that is shaped and placed like an open
    /// mouth at the template's lips.
    fn mouth_opening(&self) -> Option<Opening> {
        let side = self.side;
        let mut visited = vec![false; side * side];
        let mut best: Option<Opening> = None;
        for seed in 0..side * side {
            if self.depth[seed].is_some() || visited[seed] {
                continue;
            }
            // Flood fill of the empty cells, 4-connected.
            let mut cells = vec![seed];
            visited[seed] = true;
            let mut k = 0;
            let mut enclosed = true;
            while k < cells.len() {
                let c = cells[k];
                k += 1;
                let (i, j) = (c % side, c / side);
                if i == 0 || j == 0 || i == side - 1 || j == side - 1 {
                    enclosed = false;
                }
                let mut visit = |n: usize| {
                    if self.depth[n].is_none() && !visited[n] {
                        visited[n] = true;
                        cells.push(n);
                    }
                };
                if i > 0 {
                    visit(c - 1);
                }
                if i + 1 < side {
                    visit(c + 1);
                }
                if j > 0 {
                    visit(c - side);
                }
                if j + 1 < side {
                    visit(c + side);
                }
            }
            let (i0, i1) = cells
                .iter()
                .fold((side, 0), |(lo, hi), &c| (lo.min(c % side), hi.max(c % side)));
            let (j0, j1) = cells
                .iter()
                .fold((side, 0), |(lo, hi), &c| (lo.min(c / side), hi.max(c / side)));
            let span = (i1 - i0 + 1) as f64 * CELL;
            let height = (j1 - j0 + 1) as f64 * CELL;
            let mid = ((self.u(i0) + self.u(i1)) / 2.0, (self.v(j0) + self.v(j1)) / 2.0);
            let mouth_like = enclosed
                && span >= MIN_SPAN
                && (HEIGHT[0]..=HEIGHT[1]).contains(&height)
                && mid.0.abs() <= MAX_OFFSET
                && mid.1.abs() <= MAX_OFFSET;
            if mouth_like && i1 - i0 + 1 > best.as_ref().map_or(0, |b| b.gap.len()) {
                let mut gap: Vec<Option<(usize, usize)>> = vec![None; i1 - i0 + 1];
                for &c in &cells {
                    let (i, j) = (c % side, c / side);
                    let g = &mut gap[i - i0];
                    *g = Some(g.map_or((j, j), |(lo, hi)| (lo.min(j), hi.max(j))));
                }
                best = Some(Opening { first_column: i0, gap });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat face of unit-width lips with a hole between them, seen head on.
    fn sheet_with_hole(hole: Option<(f64, f64)>) -> (Template, TriMesh) {
        // Template: a square grid in the xy plane, landmarks 60-67 on an
        // ellipse of width 1 centred at the origin; the nose (30) above.
        let n = 41;
        let at = |i: usize, j: usize| Point3::new(i as f64 / 20.0 - 1.0, j as f64 / 20.0 - 1.0, 0.0);
        let mut positions = Vec::new();
        for j in 0..n {
            for i in 0..n {
                positions.push(at(i, j));
            }
        }
        let mut triangles = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = (j * n + i) as u32;
                let keep =
                    |x: f64, y: f64| hole.is_none_or(|(w, h)| (x / (w / 2.0)).powi(2) + (y / (h / 2.0)).powi(2) > 1.0);
                let c = at(i, j) + Vector3::new(0.025, 0.025, 0.0);
                if keep(c.x, c.y) {
                    triangles.push([v, v + 1, v + n as u32 + 1]);
                    triangles.push([v, v + n as u32 + 1, v + n as u32]);
                }
            }
        }
        let mesh = TriMesh::new(positions, triangles);
        let nearest = |p: Point3<f64>| {
            (0..mesh.positions.len())
                .min_by(|&a, &b| {
                    (mesh.positions[a] - p)
                        .norm()
                        .total_cmp(&(mesh.positions[b] - p).norm())
                })
                .unwrap() as u32
        };
        let mut landmarks = vec![u32::MAX; 68];
        landmarks[face::NOSE_TIP] = nearest(Point3::new(0.0, 0.6, 0.0));
        let lips = [
            (-0.5, 0.0),
            (-0.25, 0.0),
            (0.0, 0.0),
            (0.25, 0.0),
            (0.5, 0.0),
            (0.25, 0.0),
            (0.0, 0.0),
            (-0.25, 0.0),
        ];
        for (l, (x, y)) in face::INNER_LIPS.zip(lips) {
            landmarks[l] = nearest(Point3::new(x, y, 0.0));
        }
        let template = Template::new(mesh.clone(), landmarks).unwrap();
        (template, mesh)
    }

    #[test]
    fn an_open_mouth_has_rims_above_and_below_its_opening() {
        let (template, scan) = sheet_with_hole(Some((0.8, 0.3)));
        let rims = mouth_opening_rims(&template, &Similarity::identity(), &Vector3::z(), &scan)
            .expect("the hole is an open mouth");
        // The rims run from one end of the hole to the other, the upper one
        // on the hole's upper edge (y = 0.15 at x = 0), the lower on its lower.
        for (rim, sign) in [(&rims.upper, 1.0), (&rims.lower, -1.0)] {
            let (lo, hi) = rim.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.x), hi.max(p.x))
            });
            assert!(lo < -0.3 && hi > 0.3, "rim spans {lo:.2}..{hi:.2}");
            let mid = rim.iter().min_by(|a, b| a.x.abs().total_cmp(&b.x.abs())).unwrap();
            assert!((mid.y - sign * 0.15).abs() < 0.04, "rim at x = 0: {mid:?}");
            assert!(rim.iter().all(|p| p.z.abs() < 1e-9), "on the sheet");
        }
        // The curves for 61-63 and 65-67: each slides along its own rim.
        let curves = rims.curves(&template, &Similarity::identity(), &Vector3::z(), 1.0);
        assert_eq!(
            curves.iter().map(|c| c.landmark).collect::<Vec<_>>(),
            [61, 62, 63, 65, 66, 67]
        );
        let lip_top = curves[1].closest(&Point3::new(0.0, 0.0, 0.0));
        assert!((lip_top.y - 0.15).abs() < 0.04, "{lip_top:?}");
    }

    #[test]
    fn no_opening_no_rims() {
        let rims = |hole| {
            let (template, scan) = sheet_with_hole(hole);
            mouth_opening_rims(&template, &Similarity::identity(), &Vector3::z(), &scan)
        };
        assert!(rims(None).is_none());
        // A nostril-sized hole is no open mouth, nor a slit of a closed one.
        assert!(rims(Some((0.2, 0.1))).is_none());
        assert!(rims(Some((0.8, 0.05))).is_none());
    }
}
