//! Point clouds as scans: a depth camera's organised grid, or an unorganised
//! set of points (a fused multi-view cloud, a mesh file without faces), turned
//! into a triangle mesh that the registration reads like any other scan.
//!
//! - **Organised** (`width x height`, row-major, non-finite points for pixels
//!   without depth, as in PCL's organised `PointCloud`): each grid cell gives
//!   two triangles split along its shorter diagonal, one where a corner is
//!   missing. An edge longer than [`CloudOptions::max_edge_ratio`] times the
//!   cloud's typical grid spacing at that depth is a depth discontinuity (the
//!   "veil" between a face and the wall behind it), and its triangles are
//!   dropped.
//! - **Unorganised**: the points are projected about a centre with an
//!   azimuthal equidistant projection whose one singular direction is the
//!   emptiest one seen from the centroid (the neck opening of a head, the
//!   back of a face scan), triangulated there by a 2D Delaunay triangulation
//!   (spade, exact predicates), and triangles are kept only where the surface
//!   is locally a graph over the projection: no edge longer than
//!   `max_edge_ratio` times the spacing at both of its ends (a point's
//!   distance to its 4th nearest neighbour, at least the cloud's median), and
//!   the normal on the outer side. The centre is the centroid or a point behind
//!   it on the empty side (0.5 to 4 RMS radii): whichever leaves the most
//!   points in triangles. About the centroid of a one-view face scan the rays
//!   to the cheeks graze the surface; from farther back the projection tends
//!   to the sensor's own, and a whole head keeps the centroid. On facebench's
//!   dev suite with the faces dropped, 99.7 % of a one-view scan's points end
//!   up in triangles and registration is within 2 % of the meshes' error.
//!
//! Vertices keep the cloud's order and count (so indices, landmarks and
//! colours carry over); points that fall in no triangle remain as unreferenced
//! vertices, which [`super::repair::repair`] drops with the non-finite ones.
//! Triangles face the viewpoint (organised: the sensor, at the origin unless
//! given) or away from the centroid (unorganised).

use super::{MeshError, Rgba, TriMesh, check_attribute_length};
use crate::spatial::PointIndex;
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

/// A scan without triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions; non-finite entries are missing samples.
    pub positions: Vec<Point3<f64>>,
    /// Per-point normals, if the source has them (used for orientation only).
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Per-point colours.
    pub colors: Option<Vec<Rgba>>,
    /// `(width, height)` of an organised cloud: point `r * width + c` is row
    /// `r`, column `c`; `width * height` must equal the point count.
    pub grid: Option<(usize, usize)>,
    /// Where the sensor was (PCD's `VIEWPOINT`), in the cloud's frame.
    pub viewpoint: Option<Point3<f64>>,
}

/// How a cloud is triangulated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloudOptions {
    /// An edge longer than this many typical spacings (organised: the grid
    /// spacing scaled to the edge's depth; unorganised: each end's distance to
    /// its 4th nearest neighbour, at least the cloud's median) bridges a gap,
    /// and its triangles are dropped.
    pub max_edge_ratio: f64,
}

impl Default for CloudOptions {
    fn default() -> Self {
        CloudOptions { max_edge_ratio: 4.0 }
    }
}

/// What the triangulation did, for reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct CloudReport {
    pub points: usize,
    /// Finite points that ended up in at least one triangle.
    pub points_used: usize,
    pub triangles: usize,
    /// Candidate triangles dropped as gaps (long edges) or folds.
    pub triangles_rejected: usize,
    pub organised: bool,
    /// The cloud's median spacing (unorganised: distance to the 4th nearest
    /// neighbour, cloud units; organised: grid spacing per unit of depth).
    pub spacing: f64,
}

impl PointCloud {
    /// A cloud from positions alone.
    pub fn new(positions: Vec<Point3<f64>>) -> PointCloud {
        PointCloud {
            positions,
            ..Default::default()
        }
    }

    /// The vertices of a mesh as a cloud (its triangles ignored), with their
    /// normals and colours.
    pub fn from_mesh_vertices(mesh: &TriMesh) -> PointCloud {
        PointCloud {
            positions: mesh.positions.clone(),
            normals: mesh.normals.clone(),
            colors: mesh.colors.clone(),
            grid: None,
            viewpoint: None,
        }
    }

    /// Checks the attribute lengths and the grid size.
    pub fn validate(&self) -> Result<(), MeshError> {
        let n = self.positions.len();
        if n > u32::MAX as usize {
            return Err(MeshError::TooManyVertices { count: n });
        }
        check_attribute_length("normal", self.normals.as_ref().map(Vec::len), n)?;
        check_attribute_length("colour", self.colors.as_ref().map(Vec::len), n)?;
        if let Some((w, h)) = self.grid
            && w.checked_mul(h) != Some(n)
        {
            return Err(MeshError::Invalid(format!(
                "an organised cloud of {w} x {h} needs {} points, but it has {n}",
                w.saturating_mul(h)
            )));
        }
        if let Some(v) = self.viewpoint
            && !v.iter().all(|x| x.is_finite())
        {
            return Err(MeshError::Invalid(format!("the viewpoint {v:?} is not finite")));
        }
        Ok(())
    }
}

/// Triangulates `cloud` (see the module documentation). Fails on a cloud with
/// fewer than three finite points or nothing triangulable.
pub fn triangulate(cloud: &PointCloud, options: &CloudOptions) -> Result<(TriMesh, CloudReport), MeshError> {
    cloud.validate()?;
    if !(options.max_edge_ratio.is_finite() && options.max_edge_ratio > 1.0) {
        return Err(MeshError::Invalid(format!(
            "max_edge_ratio must be a finite number above 1, got {}",
            options.max_edge_ratio
        )));
    }
    let finite: Vec<bool> = cloud
        .positions
        .iter()
        .map(|p| p.iter().all(|x| x.is_finite()))
        .collect();
    let finite_count = finite.iter().filter(|f| **f).count();
    if finite_count < 3 {
        return Err(MeshError::Empty {
            vertices: finite_count,
            triangles: 0,
        });
    }
    let (triangles, rejected, spacing, organised) = match cloud.grid {
        Some((w, h)) if h > 1 && w > 1 => {
            let (t, r, s) = organised_triangles(cloud, &finite, w, h, options);
            (t, r, s, true)
        }
        _ => {
            let (t, r, s) = unorganised_triangles(cloud, &finite, options)?;
            (t, r, s, false)
        }
    };
    if triangles.is_empty() {
        return Err(MeshError::Invalid(format!(
            "no triangle of the {finite_count} points passed the gap test ({} candidates longer than {} spacings)",
            rejected, options.max_edge_ratio
        )));
    }
    let mut used = vec![false; cloud.positions.len()];
    for t in &triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let report = CloudReport {
        points: cloud.positions.len(),
        points_used: used.iter().filter(|u| **u).count(),
        triangles: triangles.len(),
        triangles_rejected: rejected,
        organised,
        spacing,
    };
    let mesh = TriMesh {
        positions: cloud.positions.clone(),
        triangles,
        normals: cloud.normals.clone(),
        colors: cloud.colors.clone(),
        uvs: None,
    };
    Ok((mesh, report))
}

fn triangle_normal(p: &[Point3<f64>], t: [u32; 3]) -> Vector3<f64> {
    let [a, b, c] = t.map(|v| p[v as usize]);
    (b - a).cross(&(c - a))
}

/// The grid's triangles, the number rejected, and the spacing per unit depth.
fn organised_triangles(
    cloud: &PointCloud,
    finite: &[bool],
    w: usize,
    h: usize,
    options: &CloudOptions,
) -> (Vec<[u32; 3]>, usize, f64) {
    let p = &cloud.positions;
    let eye = cloud.viewpoint.unwrap_or_else(Point3::origin);
    let depth = |i: usize| (p[i] - eye).norm().max(f64::MIN_POSITIVE);
    // Grid spacing per unit of depth: the median over neighbouring pixels, so
    // that near and far parts of the image get the same relative limit.
    let mut ratios: Vec<f64> = (0..h)
        .into_par_iter()
        .flat_map_iter(|r| {
            let mut out = Vec::new();
            for c in 0..w {
                let i = r * w + c;
                if !finite[i] {
                    continue;
                }
                for j in [(c + 1 < w).then_some(i + 1), (r + 1 < h).then_some(i + w)]
                    .into_iter()
                    .flatten()
                {
                    if finite[j] {
                        out.push((p[i] - p[j]).norm() / (0.5 * (depth(i) + depth(j))));
                    }
                }
            }
            out
        })
        .collect();
    let spacing = median(&mut ratios);
    let limit = options.max_edge_ratio * spacing;
    let short = |a: usize, b: usize| (p[a] - p[b]).norm() <= limit * 0.5 * (depth(a) + depth(b));
    // Repeated pixels make zero-area triangles, which no scan wants.
    let ok = |t: [usize; 3]| {
        short(t[0], t[1])
            && short(t[1], t[2])
            && short(t[2], t[0])
            && triangle_normal(p, t.map(|v| v as u32)).norm_squared() > 0.0
    };
    let per_row: Vec<(Vec<[u32; 3]>, usize)> = (0..h - 1)
        .into_par_iter()
        .map(|r| {
            let (mut kept, mut rejected) = (Vec::new(), 0);
            for c in 0..w - 1 {
                // a b
                // d e   (row r, row r + 1)
                let (a, b, d, e) = (r * w + c, r * w + c + 1, (r + 1) * w + c, (r + 1) * w + c + 1);
                let present = [finite[a], finite[b], finite[d], finite[e]];
                let candidates: Vec<[usize; 3]> = match present {
                    [true, true, true, true] => {
                        if (p[a] - p[e]).norm() <= (p[b] - p[d]).norm() {
                            vec![[a, d, e], [a, e, b]]
                        } else {
                            vec![[a, d, b], [b, d, e]]
                        }
                    }
                    [false, true, true, true] => vec![[b, d, e]],
                    [true, false, true, true] => vec![[a, d, e]],
                    [true, true, false, true] => vec![[a, e, b]],
                    [true, true, true, false] => vec![[a, d, b]],
                    _ => Vec::new(),
                };
                for t in candidates {
                    if ok(t) {
                        kept.push(t.map(|v| v as u32));
                    } else {
                        rejected += 1;
                    }
                }
            }
            (kept, rejected)
        })
        .collect();
    let rejected = per_row.iter().map(|(_, r)| r).sum();
    let mut triangles: Vec<[u32; 3]> = per_row.into_iter().flat_map(|(t, _)| t).collect();
    // The grid order fixes one orientation for all; turn them to the sensor.
    let facing: f64 = triangles
        .iter()
        .map(|&t| {
            let n = triangle_normal(p, t);
            let to_eye = eye - p[t[0] as usize];
            n.dot(&to_eye).signum()
        })
        .sum();
    if facing < 0.0 {
        for t in &mut triangles {
            t.swap(1, 2);
        }
    }
    (triangles, rejected, spacing)
}

/// A point of the projection plane with the index of its cloud point.
struct Projected {
    at: spade::Point2<f64>,
    index: u32,
}

impl spade::HasPosition for Projected {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        self.at
    }
}

/// The Delaunay triangles of the projected cloud that pass the gap and fold
/// tests, the number rejected, and the median nearest-neighbour spacing.
fn unorganised_triangles(
    cloud: &PointCloud,
    finite: &[bool],
    options: &CloudOptions,
) -> Result<(Vec<[u32; 3]>, usize, f64), MeshError> {
    let p = &cloud.positions;
    let ids: Vec<u32> = (0..p.len() as u32).filter(|&i| finite[i as usize]).collect();
    let points: Vec<Point3<f64>> = ids.iter().map(|&i| p[i as usize]).collect();
    let index = PointIndex::new(&points)?;
    // Each point's spacing: the distance to its 4th nearest neighbour, at
    // least the cloud's median, so that a sparser part (a scalp scanned
    // coarser than the face) keeps its triangles and a dense spot does not
    // lose them. An edge passes if it is short for both of its ends, which
    // keeps isolated outliers out.
    let mut local: Vec<f64> = points
        .par_iter()
        .map(|q| index.k_nearest(q, 5).last().map_or(0.0, |&(_, d)| d))
        .collect();
    let spacing = median(&mut local.clone());
    if spacing <= 0.0 || !spacing.is_finite() {
        return Err(MeshError::Invalid(
            "the cloud's points coincide (median distance to the 4th neighbour 0)".into(),
        ));
    }
    let mut limit = vec![0.0; p.len()];
    for (&i, s) in ids.iter().zip(&mut local) {
        limit[i as usize] = options.max_edge_ratio * s.max(spacing);
    }
    let centroid = Point3::from(points.iter().map(|q| q.coords).sum::<Vector3<f64>>() / points.len() as f64);
    let directions: Vec<Vector3<f64>> = points
        .iter()
        .map(|q| (q - centroid).try_normalize(1e-300).unwrap_or_else(Vector3::z))
        .collect();
    let back = emptiest_direction(&directions);
    let radius = (points.iter().map(|q| (q - centroid).norm_squared()).sum::<f64>() / points.len() as f64).sqrt();
    // The centroid of a one-view face scan lies just behind the face, where
    // the rays to the cheeks graze the surface; farther back along the empty
    // side the projection tends to the sensor's own. Keep the centre that
    // leaves the most points in triangles.
    let best = [0.0, 0.5, 1.0, 2.0, 4.0]
        .par_iter()
        .map(|&t| project_and_triangulate(p, &ids, &points, centroid + back * (t * radius), -back, &limit))
        .collect::<Result<Vec<_>, MeshError>>()?
        .into_iter()
        .max_by_key(|(kept, _)| {
            let mut used = vec![false; p.len()];
            kept.iter().flatten().for_each(|&v| used[v as usize] = true);
            (used.iter().filter(|u| **u).count(), kept.len())
        })
        .expect("five candidates");
    let (kept, total) = best;
    let rejected = total - kept.len();
    Ok((kept, rejected, spacing))
}

/// The Delaunay triangles of the cloud's azimuthal equidistant projection
/// about `centre` (singular only opposite `axis`) that pass the gap and fold
/// tests, and the number of candidates.
fn project_and_triangulate(
    p: &[Point3<f64>],
    ids: &[u32],
    points: &[Point3<f64>],
    centre: Point3<f64>,
    axis: Vector3<f64>,
    limit: &[f64],
) -> Result<(Vec<[u32; 3]>, usize), MeshError> {
    // An orthonormal frame (e1, e2, axis).
    let helper = if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    let tiny = |x: f64| if x.abs() < 1e-200 { 0.0 } else { x };
    let projected: Vec<Projected> = points
        .iter()
        .zip(ids)
        .map(|(q, &i)| {
            let u = (q - centre).try_normalize(1e-300).unwrap_or(axis);
            let angle = u.dot(&axis).clamp(-1.0, 1.0).acos();
            let (x, y) = (u.dot(&e1), u.dot(&e2));
            let r = x.hypot(y);
            let (cx, cy) = if r > 0.0 { (x / r, y / r) } else { (1.0, 0.0) };
            Projected {
                at: spade::Point2::new(tiny(angle * cx), tiny(angle * cy)),
                index: i,
            }
        })
        .collect();
    use spade::Triangulation;
    let dt = spade::DelaunayTriangulation::<Projected>::bulk_load(projected)
        .map_err(|e| MeshError::Invalid(format!("the cloud's projection could not be triangulated: {e:?}")))?;
    let mut candidates: Vec<[u32; 3]> = dt.inner_faces().map(|f| f.vertices().map(|v| v.data().index)).collect();
    // The projection keeps or reverses orientation as a whole; outward wins.
    let outward = |t: [u32; 3]| triangle_normal(p, t).dot(&(p[t[0] as usize] - centre));
    let votes: f64 = candidates.par_iter().map(|&t| outward(t).signum()).sum();
    if votes < 0.0 {
        for t in &mut candidates {
            t.swap(1, 2);
        }
    }
    let total = candidates.len();
    let short = |a: u32, b: u32| {
        let (a, b) = (a as usize, b as usize);
        (p[a] - p[b]).norm() <= limit[a].min(limit[b])
    };
    let kept: Vec<[u32; 3]> = candidates
        .into_par_iter()
        // outward > 0 also drops zero-area triangles (points on one line).
        .filter(|&t| short(t[0], t[1]) && short(t[1], t[2]) && short(t[2], t[0]) && outward(t) > 0.0)
        .collect();
    Ok((kept, total))
}

/// The unit direction farthest (in angle) from every direction in `dirs`,
/// among a few hundred spread over the sphere (Fibonacci lattice), then
/// refined around the best of them.
fn emptiest_direction(dirs: &[Vector3<f64>]) -> Vector3<f64> {
    // A subsample is enough to find a gap of more than a few degrees.
    let step = (dirs.len() / 4000).max(1);
    let sample: Vec<Vector3<f64>> = dirs.iter().step_by(step).copied().collect();
    let clearance = |c: &Vector3<f64>| sample.iter().map(|u| u.dot(c)).fold(f64::NEG_INFINITY, f64::max);
    let lattice = |n: usize| -> Vec<Vector3<f64>> {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|k| {
                let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * k as f64;
                Vector3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    };
    // The smaller the largest cosine to any data direction, the emptier.
    let best = |candidates: Vec<Vector3<f64>>| {
        candidates
            .into_par_iter()
            .map(|c| (clearance(&c), c))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, c)| c)
            .unwrap_or_else(Vector3::z)
    };
    let coarse = best(lattice(400));
    let fine: Vec<Vector3<f64>> = lattice(2000)
        .into_iter()
        .filter(|c| c.dot(&coarse) > 0.97)
        .chain(std::iter::once(coarse))
        .collect();
    best(fine)
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f64::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::topology::boundary_loops;

    /// A depth image of a hemisphere in front of a wall, seen from the origin.
    fn depth_image(w: usize, h: usize) -> PointCloud {
        let mut positions = Vec::with_capacity(w * h);
        for r in 0..h {
            for c in 0..w {
                let (x, y) = (
                    (c as f64 / (w - 1) as f64 - 0.5) * 2.0,
                    (r as f64 / (h - 1) as f64 - 0.5) * 2.0,
                );
                let rr = x * x + y * y;
                let z = if rr < 0.36 { 5.0 - (0.36 - rr).sqrt() } else { 8.0 };
                // Pixels outside the unit disc have no depth.
                let p = if rr > 1.0 {
                    Point3::new(f64::NAN, f64::NAN, f64::NAN)
                } else {
                    Point3::new(x * z / 4.0, y * z / 4.0, z)
                };
                positions.push(p);
            }
        }
        PointCloud {
            positions,
            grid: Some((w, h)),
            ..Default::default()
        }
    }

    #[test]
    fn organised_clouds_split_at_depth_discontinuities() {
        let cloud = depth_image(80, 60);
        let (mesh, report) = triangulate(&cloud, &CloudOptions::default()).unwrap();
        assert!(report.organised);
        assert_eq!(mesh.positions.len(), 80 * 60);
        // The sphere and the wall are separate pieces: no triangle spans the step.
        for t in &mesh.triangles {
            let z = t.map(|v| mesh.positions[v as usize].z);
            let on_wall = z.iter().filter(|z| **z == 8.0).count();
            assert!(on_wall == 0 || on_wall == 3, "a triangle bridges the depth step: {z:?}");
            // Facing the sensor at the origin.
            let n = triangle_normal(&mesh.positions, *t);
            assert!(n.dot(&(Point3::origin() - mesh.positions[t[0] as usize])) > 0.0);
        }
        assert!(report.triangles_rejected > 0);
        // The missing corners leave no triangle.
        assert!(
            mesh.triangles
                .iter()
                .flatten()
                .all(|&v| mesh.positions[v as usize].x.is_finite())
        );
    }

    #[test]
    fn an_unorganised_hemisphere_becomes_one_open_surface() {
        // Points on a unit hemisphere (z >= 0), a golden-angle spiral: no grid.
        let n = 3000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let positions: Vec<Point3<f64>> = (0..n)
            .map(|k| {
                let z = 1.0 - (k as f64 + 0.5) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * k as f64;
                Point3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect();
        let (mesh, report) = triangulate(&PointCloud::new(positions), &CloudOptions::default()).unwrap();
        assert!(!report.organised);
        assert!(report.points_used as f64 > 0.99 * n as f64, "{report:?}");
        // Outward: away from the centroid, which is inside.
        let centre = Point3::new(0.0, 0.0, 0.5);
        for t in &mesh.triangles {
            assert!(triangle_normal(&mesh.positions, *t).dot(&(mesh.positions[t[0] as usize] - centre)) > 0.0);
        }
        // A disc: one boundary loop (the rim), Euler characteristic 1.
        let loops = boundary_loops(&mesh);
        assert_eq!(loops.len(), 1, "{} boundary loops", loops.len());
        let edges = crate::mesh::topology::Edges::new(&mesh).len();
        let chi = report.points_used as i64 - edges as i64 + mesh.triangles.len() as i64;
        assert_eq!(chi, 1);
    }

    #[test]
    fn duplicate_points_are_triangulated_once() {
        // A merged scan repeats points: one copy of each ends up in triangles.
        let mut positions: Vec<Point3<f64>> = (0..400)
            .map(|k| {
                Point3::new(
                    (k % 20) as f64,
                    (k / 20) as f64,
                    0.01 * ((k % 20) as f64 - 10.0).powi(2),
                )
            })
            .collect();
        positions.extend(positions.clone());
        let (mesh, report) = triangulate(&PointCloud::new(positions), &CloudOptions::default()).unwrap();
        assert!(report.points_used >= 390 && report.points_used <= 400, "{report:?}");
        assert!(mesh.triangles.len() > 600);
        assert!(mesh.validate().is_ok());
    }

    #[test]
    fn bad_clouds_are_refused() {
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        let few = PointCloud::new(vec![Point3::origin(), nan, Point3::new(1.0, 0.0, 0.0)]);
        assert!(matches!(
            triangulate(&few, &CloudOptions::default()),
            Err(MeshError::Empty { vertices: 2, .. })
        ));
        let mut grid = depth_image(4, 4);
        grid.grid = Some((5, 4));
        assert!(triangulate(&grid, &CloudOptions::default()).is_err());
        let same = PointCloud::new(vec![Point3::origin(); 5]);
        assert!(triangulate(&same, &CloudOptions::default()).is_err());
        // An organised cloud of one repeated point: no zero-area triangles, an error.
        let flat = PointCloud {
            positions: vec![Point3::new(1.0, 2.0, 3.0); 16],
            grid: Some((4, 4)),
            ..Default::default()
        };
        let e = triangulate(&flat, &CloudOptions::default()).unwrap_err().to_string();
        assert!(e.contains("no triangle"), "{e}");
        let options = CloudOptions { max_edge_ratio: 0.5 };
        assert!(triangulate(&depth_image(4, 4), &options).is_err());
    }
}
