//! Stage 1: the similarity that takes the template onto the scan's
//! landmarks (any pose and unit), robust to wrong landmarks.

use super::RegisterError;
use super::template::Template;
use crate::face::inter_ocular_distance;
use crate::mesh::TriMesh;
use crate::mesh::geometry::mean_edge_length;
use crate::mesh::topology::Edges;
use crate::rigid::{Similarity, align_landmarks_robust, check_configuration};
use nalgebra::Point3;

/// The template placed on the scan by its landmarks.
pub struct Aligned {
    /// Template to scan.
    pub transform: Similarity,
    /// Per landmark, whether the robust alignment kept it.
    pub inliers: Vec<bool>,
    /// The template mesh under `transform`: the rest shape fold-overs are
    /// counted against.
    pub mesh: TriMesh,
    /// Mean edge length of `mesh`, in scan units: every distance of the
    /// registration is a multiple of it.
    pub edge: f64,
    /// Inter-ocular distance in scan units: the scan landmarks', else the
    /// aligned template's.
    pub iod: f64,
}

/// Aligns `template` to `scan_landmarks` (the template's landmark order,
/// NaN for missing ones; at least 3 present, not collinear).
pub fn align(template: &Template, scan_landmarks: &[Point3<f64>]) -> Result<Aligned, RegisterError> {
    if scan_landmarks.len() != template.landmarks.len() {
        return Err(RegisterError::LandmarkCount {
            template: template.landmarks.len(),
            scan: scan_landmarks.len(),
        });
    }
    check_configuration(scan_landmarks).map_err(RegisterError::ScanLandmarks)?;
    let src = template.landmark_points(&template.mesh.positions);
    let a = align_landmarks_robust(&src, scan_landmarks, true)?;
    let mut mesh = template.mesh.clone();
    mesh.positions.iter_mut().for_each(|p| *p = a.transform.apply(p));
    let edge = mean_edge_length(&mesh, &Edges::new(&mesh));
    let scan_iod = inter_ocular_distance(scan_landmarks);
    let iod = if scan_iod.is_finite() {
        scan_iod
    } else {
        inter_ocular_distance(&template.landmark_points(&mesh.positions))
    };
    Ok(Aligned {
        transform: a.transform,
        inliers: a.inliers,
        mesh,
        edge,
        iod,
    })
}
