//! The registration template: a mesh, its landmark vertices (iBUG 68 by
//! default) and the named regions the paper's constraints act on.

use crate::face;
use crate::io::IoError;
use crate::mesh::topology::boundary_loops;
use crate::mesh::{MeshError, TriMesh};
use nalgebra::{Point3, Vector3};
use serde::Serialize;
use std::path::Path;

/// Vertex regions of a face template.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Regions {
    /// Boundary vertices at the bottom of the neck (held on a plane).
    pub neck_boundary: Vec<u32>,
    /// Vertices at the back of the head (held to the aligned shell where the scan has nothing).
    pub back: Vec<u32>,
    /// The inner-lip boundary loop, ordered (matched to the scan's mouth curve).
    pub mouth_loop: Vec<u32>,
    /// The two eye-hole boundary loops.
    pub eye_loops: Vec<Vec<u32>>,
}

/// A template: mesh, landmark vertices, regions.
#[derive(Clone, Debug)]
pub struct Template {
    pub mesh: TriMesh,
    /// Vertex of each landmark, in iBUG-68 order (`u32::MAX` where the template has none).
    pub landmarks: Vec<u32>,
    pub regions: Regions,
}

/// Why a template is unusable.
#[derive(Debug, thiserror::Error)]
pub enum TemplateError {
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("landmark {index} refers to vertex {vertex}, but the template has {count} vertices")]
    LandmarkOutOfRange { index: usize, vertex: u32, count: usize },
    #[error("{0}")]
    Invalid(String),
}

fn centroid(p: &[Point3<f64>], ids: impl Iterator<Item = u32>) -> Option<Point3<f64>> {
    let v: Vec<Vector3<f64>> = ids.map(|i| p[i as usize].coords).collect();
    (!v.is_empty()).then(|| Point3::from(v.iter().sum::<Vector3<f64>>() / v.len() as f64))
}

impl Template {
    /// A template from a mesh and its 68 landmark vertices; regions are found
    /// automatically (see [`Template::detect_regions`]).
    pub fn new(mesh: TriMesh, landmarks: Vec<u32>) -> Result<Template, TemplateError> {
        mesh.validate()?;
        for (index, &vertex) in landmarks.iter().enumerate() {
            if vertex != u32::MAX && vertex as usize >= mesh.vertex_count() {
                return Err(TemplateError::LandmarkOutOfRange {
                    index,
                    vertex,
                    count: mesh.vertex_count(),
                });
            }
        }
        let mut t = Template {
            mesh,
            landmarks,
            regions: Regions::default(),
        };
        t.regions = t.detect_regions();
        Ok(t)
    }

    /// The default template, compiled into the library: the ICT neutral face
    /// (centimetres; `data/template/`) and its iBUG-68 landmark vertices.
    pub fn default_ict() -> Result<Template, TemplateError> {
        const MESH: &[u8] = include_bytes!("../../data/template/ict_neutral.ply");
        const LANDMARKS: &str = include_str!("../../data/template/ict_neutral_landmarks.txt");
        let mesh = crate::io::read_mesh_from(MESH, crate::io::Format::Ply)?;
        let landmarks = LANDMARKS
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                l.trim()
                    .parse::<u32>()
                    .map_err(|_| TemplateError::Invalid(format!("bad landmark line '{l}'")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Template::new(mesh, landmarks)
    }

    pub fn from_files(mesh: impl AsRef<Path>, landmarks: impl AsRef<Path>) -> Result<Template, TemplateError> {
        let m = crate::io::read_mesh(mesh)?;
        let l = crate::io::landmarks::read_vertex_indices(landmarks)?;
        Template::new(m, l)
    }

    /// Landmark positions (NaN where the template has no vertex for one).
    pub fn landmark_points(&self, positions: &[Point3<f64>]) -> Vec<Point3<f64>> {
        self.landmarks
            .iter()
            .map(|&v| {
                if v == u32::MAX {
                    Point3::new(f64::NAN, f64::NAN, f64::NAN)
                } else {
                    positions[v as usize]
                }
            })
            .collect()
    }

    /// Finds the regions from the boundary loops and the landmarks: the loop
    /// nearest the inner-lip landmarks (60-67) is the mouth, the loops nearest
    /// each eye's landmarks are the eye holes, and the longest remaining loop
    /// is the outer rim, whose part below the chin is the neck boundary. The
    /// back region is what lies behind the ears (the jaw-line ends 0 and 16)
    /// and above the ears (the scalp), relative to the face's forward direction. Regions stay empty where the
    /// template lacks the landmarks to decide.
    pub fn detect_regions(&self) -> Regions {
        let p = &self.mesh.positions;
        let lm = |i: usize| self.landmarks.get(i).copied().filter(|&v| v != u32::MAX);
        let group = |r: std::ops::Range<usize>| centroid(p, r.filter_map(lm));
        let (Some(mouth), Some(eye_r), Some(eye_l), Some(chin)) = (
            group(face::INNER_LIPS),
            group(face::RIGHT_EYE),
            group(face::LEFT_EYE),
            group(face::CHIN..face::CHIN + 1),
        ) else {
            return Regions::default();
        };
        let mut loops = boundary_loops(&self.mesh);
        let dist =
            |l: &[u32], c: &Point3<f64>| centroid(p, l.iter().copied()).map_or(f64::INFINITY, |q| (q - c).norm());
        let take_nearest = |c: &Point3<f64>, loops: &mut Vec<Vec<u32>>| -> Option<Vec<u32>> {
            let (i, _) = loops
                .iter()
                .enumerate()
                .min_by(|a, b| dist(a.1, c).total_cmp(&dist(b.1, c)))?;
            Some(loops.remove(i))
        };
        let iod = (eye_l - eye_r).norm();
        let mut regions = Regions::default();
        if let Some(m) = take_nearest(&mouth, &mut loops).filter(|l| dist(l, &mouth) < 0.5 * iod) {
            regions.mouth_loop = m;
        }
        for eye in [eye_r, eye_l] {
            if let Some(e) = take_nearest(&eye, &mut loops).filter(|l| dist(l, &eye) < 0.5 * iod) {
                regions.eye_loops.push(e);
            }
        }
        // A head frame: right from the eyes; forward from the ears (jaw-line
        // ends) to the nose tip, made orthogonal to right; vertical from the
        // chin to the eyes.
        let right = (eye_l - eye_r).normalize();
        let ears = match (group(0..1), group(16..17), group(30..31)) {
            (Some(a), Some(b), Some(nose)) => Some((a + (b - a) * 0.5, nose)),
            _ => None,
        };
        let forward = match ears {
            Some((mid, nose)) => {
                let f = nose - mid;
                (f - right * f.dot(&right)).normalize()
            }
            None => right.cross(&((eye_l + (eye_r - eye_l) * 0.5) - mouth)).normalize(),
        };
        let vertical = ((eye_l + (eye_r - eye_l) * 0.5) - chin).normalize();
        if let Some(outer) = loops.iter().max_by_key(|l| l.len()) {
            // Below the chin along the face's vertical (eyes to chin), which the
            // back cut of the rim, high behind the head, never is.
            regions.neck_boundary = outer
                .iter()
                .copied()
                .filter(|&v| (p[v as usize] - chin).dot(&vertical) < -0.3 * iod)
                .collect();
        }
        if let Some((ears, _)) = ears {
            // The scalp behind and above the ears: not the auricles (the scanner sees them
            // and they need their correspondences), not the neck.
            regions.back = (0..p.len() as u32)
                .filter(|&v| {
                    let q = p[v as usize];
                    (q - ears).dot(&forward) < -0.25 * iod && (q - ears).dot(&vertical) > 0.8 * iod
                })
                .collect();
        }
        regions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ict_regions_are_found() {
        let t = Template::default_ict().unwrap();
        assert_eq!(t.landmarks.len(), 68);
        let r = &t.regions;
        assert_eq!(r.mouth_loop.len(), 74);
        assert_eq!(r.eye_loops.iter().map(Vec::len).collect::<Vec<_>>(), vec![42, 42]);
        assert!(r.neck_boundary.len() > 20, "{}", r.neck_boundary.len());
        assert!(r.back.len() > 30, "{}", r.back.len());
        // The neck is below the chin, the back behind the ears.
        let p = &t.mesh.positions;
        let chin = p[t.landmarks[8] as usize];
        assert!(r.neck_boundary.iter().all(|&v| p[v as usize].y < chin.y));
        // Behind the ears on the whole (z is the template's forward axis; the
        // detection's frame follows the landmarks and tilts), nowhere near the face.
        let ear_z = 0.5 * (p[t.landmarks[0] as usize].z + p[t.landmarks[16] as usize].z);
        let iod = crate::face::inter_ocular_distance(&t.landmark_points(p));
        let mean_z = r.back.iter().map(|&v| p[v as usize].z).sum::<f64>() / r.back.len() as f64;
        let nose_z = p[t.landmarks[30] as usize].z;
        assert!(r.back.iter().all(|&v| p[v as usize].z < nose_z - iod));
        assert!(t.landmarks.iter().all(|l| !r.back.contains(l)));
        assert!(mean_z < ear_z, "{mean_z} vs ears {ear_z}");
    }
}
