//! Correspondences between a (deformed) template and a scan, with the
//! rejection rules of Amberg, Romdhani and Vetter (2007) and optional robust
//! weights. Each rule is switchable and every rejection is counted.

use super::{PointIndex, SurfaceIndex};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::Serialize;

/// What a scan is to the correspondence search: a surface (exact closest
/// points) or a point cloud (nearest point, PCA normal, no boundary).
pub enum Target<'a> {
    Surface(&'a SurfaceIndex),
    Cloud {
        index: &'a PointIndex,
        normals: &'a [Vector3<f64>],
        oriented: bool,
    },
}

/// A distance threshold.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum DistanceLimit {
    /// In scan units.
    Absolute(f64),
    /// A multiple of the template's mean edge length (given with the query).
    EdgeMultiple(f64),
}

/// Robust weighting of accepted correspondences by their distance `r`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum RobustWeight {
    /// `exp(-r² / (2 s²))`.
    Welsch { scale: f64 },
    /// `1 / (1 + r² / s²)²`.
    GemanMcClure { scale: f64 },
}

impl RobustWeight {
    pub fn weight(self, r: f64) -> f64 {
        match self {
            RobustWeight::Welsch { scale } => (-(r * r) / (2.0 * scale * scale)).exp(),
            RobustWeight::GemanMcClure { scale } => {
                let u = r * r / (scale * scale);
                1.0 / ((1.0 + u) * (1.0 + u))
            }
        }
    }
}

/// The rules; `Default` enables boundary, normal (60°) and distance (10 mean
/// edges) rejection, no crossing test, no robust weights.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CorrespondenceRules {
    /// Reject closest points on a scan boundary edge or vertex (the template
    /// would be pulled onto the rim of a hole).
    pub reject_boundary: bool,
    /// Reject when template and scan normals differ by more than this (degrees).
    pub max_normal_angle_deg: Option<f64>,
    /// Reject when the distance exceeds this.
    pub max_distance: Option<DistanceLimit>,
    /// Reject when the segment from the template vertex to its target
    /// crosses the template surface (the target lies behind another part of
    /// the face, e.g. inside the mouth or across the nose).
    pub reject_crossing: bool,
    /// Weights for the accepted ones (1 when `None`).
    pub robust: Option<RobustWeight>,
}

impl Default for CorrespondenceRules {
    fn default() -> Self {
        CorrespondenceRules {
            reject_boundary: true,
            max_normal_angle_deg: Some(60.0),
            max_distance: Some(DistanceLimit::EdgeMultiple(10.0)),
            reject_crossing: false,
            robust: None,
        }
    }
}

/// Why a correspondence is not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Status {
    Accepted,
    /// No target at all: a non-finite source point.
    NoTarget,
    Boundary,
    Normal,
    Distance,
    Crossing,
}

/// One template vertex's correspondence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    pub target: Point3<f64>,
    /// The scan's unit normal at the target (zero when unknown).
    pub normal: Vector3<f64>,
    pub distance: f64,
    /// The scan triangle of `target` (`u32::MAX` for point clouds and when
    /// there is no target): a hint for the next iteration's search.
    pub triangle: u32,
    /// 1 (or the robust weight) when accepted, 0 otherwise.
    pub weight: f64,
    pub status: Status,
}

/// Counts per outcome.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CorrespondenceReport {
    pub accepted: usize,
    pub no_target: usize,
    pub boundary: usize,
    pub normal: usize,
    pub distance: usize,
    pub crossing: usize,
    /// Mean distance of the accepted correspondences (scan units).
    pub mean_accepted_distance: f64,
}

/// Finds the correspondence of every source point (template vertex) with
/// normal `source_normals[i]`. `mean_edge` scales `DistanceLimit::EdgeMultiple`;
/// `template` (the current template surface, its vertices being `source`) is
/// needed for the crossing rule.
pub fn find(
    source: &[Point3<f64>],
    source_normals: &[Vector3<f64>],
    target: &Target,
    rules: &CorrespondenceRules,
    mean_edge: f64,
    template: Option<&SurfaceIndex>,
) -> (Vec<Correspondence>, CorrespondenceReport) {
    find_hinted(source, source_normals, target, rules, mean_edge, template, None)
}

/// Like [`find`], with the previous iteration's correspondences as search
/// hints (their `triangle`s; same order as `source`): the same answers,
/// found faster when the source moved little.
pub fn find_hinted(
    source: &[Point3<f64>],
    source_normals: &[Vector3<f64>],
    target: &Target,
    rules: &CorrespondenceRules,
    mean_edge: f64,
    template: Option<&SurfaceIndex>,
    previous: Option<&[Correspondence]>,
) -> (Vec<Correspondence>, CorrespondenceReport) {
    if let Some(p) = previous {
        assert_eq!(p.len(), source.len(), "one previous correspondence per source point");
    }
    assert_eq!(source.len(), source_normals.len(), "one normal per source point");
    let limit = match rules.max_distance {
        Some(DistanceLimit::Absolute(d)) => d,
        Some(DistanceLimit::EdgeMultiple(k)) => k * mean_edge,
        None => f64::INFINITY,
    };
    let cos_limit = rules.max_normal_angle_deg.map(|a| a.to_radians().cos());
    let none = Correspondence {
        target: Point3::origin(),
        normal: Vector3::zeros(),
        distance: f64::INFINITY,
        triangle: u32::MAX,
        weight: 0.0,
        status: Status::NoTarget,
    };
    let out: Vec<Correspondence> = crate::parallel::install(|| {
        source
            .par_iter()
            .with_min_len(128)
            .enumerate()
            .map(|(i, p)| {
                let (point, normal, distance, on_boundary, oriented, triangle) = match target {
                    Target::Surface(s) => match previous.map(|c| c[i].triangle).filter(|&t| t != u32::MAX).map_or_else(
                        || s.closest_point_within(p, limit),
                        |t| s.closest_point_hinted(p, limit, t),
                    ) {
                        Some(hit) => (
                            hit.point,
                            s.normal_at(&hit),
                            hit.distance,
                            s.is_on_boundary(&hit),
                            true,
                            hit.triangle,
                        ),
                        // The limit prunes the search: nothing within it is a distance rejection.
                        None if limit.is_finite() && p.iter().all(|x| x.is_finite()) => {
                            return Correspondence {
                                status: Status::Distance,
                                ..none
                            };
                        }
                        None => return none,
                    },
                    Target::Cloud {
                        index,
                        normals,
                        oriented,
                    } => {
                        if !p.iter().all(|x| x.is_finite()) {
                            return none;
                        }
                        let (j, d) = index.nearest(p);
                        if d > limit {
                            return none;
                        }
                        (
                            index.points()[j as usize],
                            normals[j as usize],
                            d,
                            false,
                            *oriented,
                            u32::MAX,
                        )
                    }
                };
                let mut c = Correspondence {
                    target: point,
                    normal,
                    distance,
                    triangle,
                    weight: 0.0,
                    status: Status::Accepted,
                };
                if rules.reject_boundary && on_boundary {
                    c.status = Status::Boundary;
                } else if distance > limit {
                    c.status = Status::Distance;
                } else if let Some(cos_min) = cos_limit {
                    let cos = source_normals[i].dot(&normal);
                    let cos = if oriented { cos } else { cos.abs() };
                    if normal != Vector3::zeros() && source_normals[i] != Vector3::zeros() && cos < cos_min {
                        c.status = Status::Normal;
                    }
                }
                if c.status == Status::Accepted && rules.reject_crossing {
                    if let Some(t) = template {
                        if t.segment_crosses(p, &point, Some(i as u32)) {
                            c.status = Status::Crossing;
                        }
                    }
                }
                if c.status == Status::Accepted {
                    c.weight = rules.robust.map_or(1.0, |r| r.weight(distance));
                }
                c
            })
            .collect()
    });
    let mut report = CorrespondenceReport::default();
    let mut sum = 0.0;
    for c in &out {
        match c.status {
            Status::Accepted => {
                report.accepted += 1;
                sum += c.distance;
            }
            Status::NoTarget => report.no_target += 1,
            Status::Boundary => report.boundary += 1,
            Status::Normal => report.normal += 1,
            Status::Distance => report.distance += 1,
            Status::Crossing => report.crossing += 1,
        }
    }
    report.mean_accepted_distance = if report.accepted > 0 {
        sum / report.accepted as f64
    } else {
        0.0
    };
    (out, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::geometry::{NormalWeighting, vertex_normals};
    use crate::mesh::test_meshes::grid;

    #[test]
    fn each_rule_rejects_what_it_should() {
        let scan = grid(4, |_, _| 0.0);
        let index = SurfaceIndex::new(&scan).unwrap();
        let up = Vector3::z();
        let source = vec![
            Point3::new(2.0, 2.0, 0.5),  // accepted
            Point3::new(-1.0, 2.0, 0.1), // nearest is on the boundary edge x = 0
            Point3::new(2.0, 2.0, 30.0), // too far
            Point3::new(f64::NAN, 0.0, 0.0),
            Point3::new(1.5, 1.5, 0.2), // normal flipped
        ];
        let normals = vec![up, up, up, up, -up];
        let rules = CorrespondenceRules {
            max_distance: Some(DistanceLimit::Absolute(5.0)),
            robust: Some(RobustWeight::Welsch { scale: 1.0 }),
            ..Default::default()
        };
        let (c, r) = find(&source, &normals, &Target::Surface(&index), &rules, 1.0, None);
        assert_eq!(
            c.iter().map(|c| c.status).collect::<Vec<_>>(),
            vec![
                Status::Accepted,
                Status::Boundary,
                Status::Distance,
                Status::NoTarget,
                Status::Normal
            ]
        );
        assert!((c[0].weight - (-0.125f64).exp()).abs() < 1e-12);
        assert_eq!(r.accepted, 1);
        assert_eq!((r.boundary, r.distance, r.no_target, r.normal), (1, 1, 1, 1));
        // Switched off, the same points are accepted.
        let lenient = CorrespondenceRules {
            reject_boundary: false,
            max_normal_angle_deg: None,
            max_distance: None,
            ..rules
        };
        let (_, r) = find(&source, &normals, &Target::Surface(&index), &lenient, 1.0, None);
        assert_eq!(r.accepted, 4, "all but the NaN point");
    }

    #[test]
    fn crossing_rule_and_point_clouds() {
        // A folded template: two parallel sheets; the lower sheet's vertices
        // look for a scan above the upper sheet.
        let lower = grid(3, |_, _| 0.0);
        let mut template = lower.clone();
        let n = template.vertex_count() as u32;
        template
            .positions
            .extend(lower.positions.iter().map(|p| Point3::new(p.x, p.y, 1.0)));
        template
            .triangles
            .extend(lower.triangles.iter().map(|t| t.map(|i| i + n)));
        let template_index = SurfaceIndex::new(&template).unwrap();
        let scan = grid(3, |_, _| 2.0);
        let scan_index = SurfaceIndex::new(&scan).unwrap();
        let normals = vertex_normals(&template, NormalWeighting::Angle);
        let rules = CorrespondenceRules {
            reject_crossing: true,
            reject_boundary: false,
            max_distance: None,
            ..Default::default()
        };
        let (c, r) = find(
            &template.positions,
            &normals,
            &Target::Surface(&scan_index),
            &rules,
            1.0,
            Some(&template_index),
        );
        assert_eq!(r.crossing, 16);
        assert!(c[..16].iter().all(|c| c.status == Status::Crossing));
        assert!(c[16..].iter().all(|c| c.status == Status::Accepted));
        // The same scan as a point cloud with unoriented PCA normals.
        let cloud = PointIndex::new(&scan.positions).unwrap();
        let cn = cloud.pca_normals(6, None);
        let t = Target::Cloud {
            index: &cloud,
            normals: &cn,
            oriented: false,
        };
        let (c, _) = find(
            &template.positions[16..],
            &normals[16..],
            &t,
            &CorrespondenceRules::default(),
            1.0,
            None,
        );
        assert!(
            c.iter()
                .all(|c| c.status == Status::Accepted && (c.distance - 1.0).abs() < 1e-12)
        );
    }
}
