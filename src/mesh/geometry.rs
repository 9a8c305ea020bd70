//! Per-face and per-vertex geometric quantities.
//!
//! All functions take a mesh with valid indices (see [`TriMesh::validate`])
//! and never panic on degenerate triangles: a zero-area triangle has a zero
//! normal and contributes nothing to vertex normals or areas.

use super::TriMesh;
use super::topology::Edges;
use nalgebra::{Point3, Vector3};
use serde::Serialize;

/// The (unnormalised) cross product `(b - a) × (c - a)`: twice the area times the unit normal.
#[inline]
pub fn triangle_cross(p: &[Point3<f64>; 3]) -> Vector3<f64> {
    (p[1] - p[0]).cross(&(p[2] - p[0]))
}

/// Unit normal of every triangle (right-hand rule); zero for degenerate triangles.
pub fn face_normals(mesh: &TriMesh) -> Vec<Vector3<f64>> {
    (0..mesh.triangle_count())
        .map(|t| {
            let c = triangle_cross(&mesh.triangle_points(t));
            let len = c.norm();
            if len > 0.0 { c / len } else { Vector3::zeros() }
        })
        .collect()
}

/// Area of every triangle, in squared mesh units.
pub fn face_areas(mesh: &TriMesh) -> Vec<f64> {
    (0..mesh.triangle_count())
        .map(|t| 0.5 * triangle_cross(&mesh.triangle_points(t)).norm())
        .collect()
}

/// How the normals of the triangles around a vertex are combined.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum NormalWeighting {
    /// Each unit face normal weighted by the triangle's interior angle at the
    /// vertex (Thürmer and Wüthrich 1998): independent of how the
    /// neighbourhood is triangulated. The default.
    #[default]
    Angle,
    /// Each unit face normal weighted by the triangle's area (the plain sum of
    /// cross products).
    Area,
    /// The plain sum of unit face normals (OpenMesh's and many viewers' choice).
    Uniform,
}

/// The interior angle at each corner of triangle `p`, in radians, computed
/// with `atan2` so that it is accurate for angles near 0 and π.
#[inline]
pub fn corner_angles(p: &[Point3<f64>; 3]) -> [f64; 3] {
    let angle = |o: usize| {
        let u = p[(o + 1) % 3] - p[o];
        let v = p[(o + 2) % 3] - p[o];
        u.cross(&v).norm().atan2(u.dot(&v))
    };
    [angle(0), angle(1), angle(2)]
}

/// Unit vertex normals with the given weighting. Vertices without a
/// non-degenerate incident triangle get a zero normal.
pub fn vertex_normals(mesh: &TriMesh, weighting: NormalWeighting) -> Vec<Vector3<f64>> {
    // Each triangle's weighted unit normal in parallel (the corner angles'
    // atan2 are most of the cost: the registration asks for these normals
    // every iteration), summed per vertex in triangle order as before, so
    // the result does not depend on the thread count.
    use rayon::prelude::*;
    let weighted: Vec<Option<(Vector3<f64>, [f64; 3])>> = crate::parallel::install(|| {
        (0..mesh.triangle_count())
            .into_par_iter()
            .with_min_len(4096)
            .map(|t| {
                let p = mesh.triangle_points(t);
                let cross = triangle_cross(&p);
                let len = cross.norm();
                if len == 0.0 {
                    return None;
                }
                let weights = match weighting {
                    NormalWeighting::Angle => corner_angles(&p),
                    NormalWeighting::Area => [0.5 * len; 3],
                    NormalWeighting::Uniform => [1.0; 3],
                };
                Some((cross / len, weights))
            })
            .collect()
    });
    let mut acc = vec![Vector3::zeros(); mesh.vertex_count()];
    for (tri, w) in mesh.triangles.iter().zip(&weighted) {
        let Some((unit, weights)) = w else { continue };
        for k in 0..3 {
            acc[tri[k] as usize] += unit * weights[k];
        }
    }
    for n in &mut acc {
        let len = n.norm();
        *n = if len > 0.0 { *n / len } else { Vector3::zeros() };
    }
    acc
}

/// The mixed Voronoi area of every vertex (Meyer, Desbrun, Schröder and Barr
/// 2003, "Discrete differential-geometry operators", Fig. 4): in a
/// non-obtuse triangle each corner gets its Voronoi region,
/// ⅛ Σ |e|² cot(opposite angle); in an obtuse triangle the obtuse corner
/// gets half the area and the other two a quarter each. The areas sum to the
/// surface area.
pub fn mixed_voronoi_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut area = vec![0.0; mesh.vertex_count()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let p = mesh.triangle_points(t);
        let double_area = triangle_cross(&p).norm();
        if double_area == 0.0 {
            continue;
        }
        let a = 0.5 * double_area;
        // Edge opposite corner k and the cotangent of the angle at corner k.
        let edge_sq = |k: usize| (p[(k + 2) % 3] - p[(k + 1) % 3]).norm_squared();
        let cot = |k: usize| {
            let u = p[(k + 1) % 3] - p[k];
            let v = p[(k + 2) % 3] - p[k];
            u.dot(&v) / double_area
        };
        let obtuse = (0..3).find(|&k| {
            let u = p[(k + 1) % 3] - p[k];
            let v = p[(k + 2) % 3] - p[k];
            u.dot(&v) < 0.0
        });
        match obtuse {
            Some(k) => {
                for j in 0..3 {
                    area[tri[j] as usize] += if j == k { a / 2.0 } else { a / 4.0 };
                }
            }
            None => {
                for j in 0..3 {
                    // Corner j touches the edges opposite corners j+1 and j+2.
                    let (k1, k2) = ((j + 1) % 3, (j + 2) % 3);
                    area[tri[j] as usize] += (edge_sq(k1) * cot(k1) + edge_sq(k2) * cot(k2)) / 8.0;
                }
            }
        }
    }
    area
}

/// A third of the area of the incident triangles of every vertex.
pub fn barycentric_areas(mesh: &TriMesh) -> Vec<f64> {
    let mut area = vec![0.0; mesh.vertex_count()];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let a = 0.5 * triangle_cross(&mesh.triangle_points(t)).norm();
        for &v in tri {
            area[v as usize] += a / 3.0;
        }
    }
    area
}

/// Axis-aligned bounding box of the vertex positions: `(min, max)`, or
/// `None` for a mesh without vertices.
pub fn bounding_box(mesh: &TriMesh) -> Option<(Point3<f64>, Point3<f64>)> {
    points_bounding_box(&mesh.positions)
}

/// Axis-aligned bounding box of `points`: `(min, max)`, or `None` for none.
pub fn points_bounding_box(points: &[Point3<f64>]) -> Option<(Point3<f64>, Point3<f64>)> {
    let first = *points.first()?;
    Some(points.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

/// Mean length of the undirected edges (each edge counted once); 0 for a mesh without edges.
pub fn mean_edge_length(mesh: &TriMesh, edges: &Edges) -> f64 {
    if edges.is_empty() {
        return 0.0;
    }
    let sum: f64 = edges
        .edges
        .iter()
        .map(|&[a, b]| (mesh.positions[a as usize] - mesh.positions[b as usize]).norm())
        .sum();
    sum / edges.len() as f64
}

/// The length unit a face or head scan is most likely in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum UnitGuess {
    Metres,
    Centimetres,
    Millimetres,
    Unknown,
}

impl UnitGuess {
    /// Factor that converts these units to millimetres, if known.
    pub fn to_mm(self) -> Option<f64> {
        match self {
            UnitGuess::Metres => Some(1000.0),
            UnitGuess::Centimetres => Some(10.0),
            UnitGuess::Millimetres => Some(1.0),
            UnitGuess::Unknown => None,
        }
    }
}

/// Guesses the unit of a face or head scan from its bounding-box diagonal:
/// a human face or head spans roughly 15 to 45 cm, so a diagonal between
/// 0.08 and 0.8 reads as metres, 8 to 80 as centimetres and 80 to 800 as
/// millimetres. Anything else (or a partial scan far smaller than a face)
/// is [`UnitGuess::Unknown`]. It is a guess: landmarks or a known
/// inter-ocular distance decide better.
pub fn guess_units(mesh: &TriMesh) -> UnitGuess {
    let Some((lo, hi)) = bounding_box(mesh) else {
        return UnitGuess::Unknown;
    };
    let diag = (hi - lo).norm();
    if (0.08..0.8).contains(&diag) {
        UnitGuess::Metres
    } else if (8.0..80.0).contains(&diag) {
        UnitGuess::Centimetres
    } else if (80.0..800.0).contains(&diag) {
        UnitGuess::Millimetres
    } else {
        UnitGuess::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::{grid, octahedron};

    #[test]
    fn areas_sum_to_surface_area() {
        let m = grid(4, |x, y| 0.3 * (x * 0.7).sin() + 0.2 * (y * 1.3).cos());
        let total: f64 = face_areas(&m).iter().sum();
        let voronoi: f64 = mixed_voronoi_areas(&m).iter().sum();
        let bary: f64 = barycentric_areas(&m).iter().sum();
        assert!((total - voronoi).abs() < 1e-12 * total);
        assert!((total - bary).abs() < 1e-12 * total);
        let flat = grid(4, |_, _| 0.0);
        assert!((face_areas(&flat).iter().sum::<f64>() - 16.0).abs() < 1e-12);
    }

    #[test]
    fn regular_vertex_voronoi_area() {
        // Interior vertex of the flat grid: its Voronoi cell is the unit square.
        let m = grid(4, |_, _| 0.0);
        let a = mixed_voronoi_areas(&m);
        assert!((a[2 * 5 + 2] - 1.0).abs() < 1e-12, "{}", a[12]);
    }

    #[test]
    fn octahedron_normals_point_outwards() {
        let m = octahedron();
        for w in [NormalWeighting::Angle, NormalWeighting::Area, NormalWeighting::Uniform] {
            let n = vertex_normals(&m, w);
            for (p, n) in m.positions.iter().zip(&n) {
                assert!((n - p.coords).norm() < 1e-12, "{w:?}: {n} at {p}");
            }
        }
        for (t, n) in face_normals(&m).iter().enumerate() {
            let c = m.triangle_points(t).iter().fold(Vector3::zeros(), |s, p| s + p.coords) / 3.0;
            assert!((n - c.normalize()).norm() < 1e-12);
        }
    }

    #[test]
    fn weighting_matters_where_angles_differ() {
        // A vertex shared by two triangles at a crease, one with a small angle.
        let p = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.0, 0.0, 0.1),
        ];
        let m = TriMesh::new(p, vec![[0, 1, 2], [0, 4, 3]]);
        let a = vertex_normals(&m, NormalWeighting::Angle)[0];
        let u = vertex_normals(&m, NormalWeighting::Uniform)[0];
        assert!((a - u).norm() > 1e-3);
    }

    #[test]
    fn units_from_size() {
        let mut m = grid(2, |_, _| 0.0);
        for p in &mut m.positions {
            p.coords *= 100.0; // 283 mm diagonal
        }
        assert_eq!(guess_units(&m), UnitGuess::Millimetres);
        for p in &mut m.positions {
            p.coords *= 0.001;
        }
        assert_eq!(guess_units(&m), UnitGuess::Metres);
    }
}
