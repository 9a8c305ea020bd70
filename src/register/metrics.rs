//! Stage 6: the result measured as the paper's table does (section 5.2):
//! which vertices correspond, distances to the scan, feature-point and
//! point-to-surface errors, and fold-overs against the rest shape.

use super::Metrics;
use super::options::RegistrationOptions;
use super::template::Template;
use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, face_normals, vertex_normals};
use crate::spatial::SurfaceIndex;
use crate::spatial::correspondence::{self, Correspondence, DistanceLimit, Status, Target};
use nalgebra::{Point3, Vector3};

/// The measured result.
pub struct Measured {
    pub corresponded: Vec<bool>,
    /// Per vertex, its closest point on the scan.
    pub closest: Vec<Option<crate::spatial::SurfaceHit>>,
    pub distances: Vec<f64>,
    pub metrics: Metrics,
}

/// What to measure the fitted `result` against.
pub struct MeasureInput<'a> {
    pub template: &'a Template,
    pub scan: &'a SurfaceIndex,
    pub scan_landmarks: &'a [Point3<f64>],
    /// The landmark-aligned template.
    pub rest: &'a [Point3<f64>],
    /// The last iteration's correspondences (hints for the final search).
    pub previous: Option<&'a [Correspondence]>,
    pub edge: f64,
    pub iod: f64,
    pub options: &'a RegistrationOptions,
}

/// Measures `result` (the template's topology, scan frame).
pub fn measure(input: &MeasureInput, result: &TriMesh) -> Measured {
    let v = &result.positions;
    // Final correspondences, with the last stage's distance limit.
    let normals = vertex_normals(result, NormalWeighting::Angle);
    let mut rules = input.options.rules.clone();
    rules.max_distance = Some(DistanceLimit::EdgeMultiple(input.options.distance_limit[1]));
    let (corr, _) = correspondence::find_hinted(
        v,
        &normals,
        &Target::Surface(input.scan),
        &rules,
        input.edge,
        None,
        input.previous,
    );
    let corresponded: Vec<bool> = corr.iter().map(|c| c.status == Status::Accepted).collect();
    // Unbounded, each seeded with its correspondence's triangle: the same
    // answers at a fraction of a full search's cost.
    let hints: Vec<u32> = corr.iter().map(|c| c.triangle).collect();
    let closest = input.scan.closest_points_hinted(v, f64::INFINITY, &hints);
    let distances: Vec<f64> = closest
        .iter()
        .map(|h| h.map_or(f64::INFINITY, |h| h.distance))
        .collect();
    let lm_result = input.template.landmark_points(v);
    let fp: Vec<f64> = lm_result
        .iter()
        .zip(input.scan_landmarks)
        .filter(|(p, q)| p.iter().chain(q.iter()).all(|x| x.is_finite()))
        .map(|(p, q)| (p - q).norm())
        .collect();
    let mut ps: Vec<f64> = distances
        .iter()
        .zip(&corresponded)
        .filter(|(_, c)| **c)
        .map(|(d, _)| *d)
        .collect();
    ps.sort_by(|x, y| x.total_cmp(y));
    let mean = |x: &[f64]| {
        if x.is_empty() {
            f64::NAN
        } else {
            x.iter().sum::<f64>() / x.len() as f64
        }
    };
    let rest = TriMesh::new(input.rest.to_vec(), result.triangles.clone());
    let flipped = face_normals(result)
        .iter()
        .zip(&face_normals(&rest))
        .filter(|(a, b)| *b != &Vector3::zeros() && a.dot(b) <= 0.0)
        .count();
    let iod = input.iod;
    Measured {
        corresponded,
        closest,
        distances,
        metrics: Metrics {
            iod,
            feature_point_error: mean(&fp),
            feature_point_error_percent_iod: 100.0 * mean(&fp) / iod,
            point_to_surface_mean: mean(&ps),
            point_to_surface_median: ps.get(ps.len() / 2).copied().unwrap_or(f64::NAN),
            point_to_surface_percent_iod: 100.0 * mean(&ps) / iod,
            corresponded: ps.len(),
            flipped_triangles: flipped,
        },
    }
}
