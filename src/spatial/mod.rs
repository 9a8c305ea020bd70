//! Spatial queries: exact closest points on triangle meshes (through parry's
//! bounding-volume hierarchy, in f64), nearest points of point sets (through
//! a kiddo kd-tree), and the correspondence rules built on them.

pub mod correspondence;
pub mod points;

pub use points::PointIndex;

use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::mesh::topology::Edges;
use crate::mesh::{MeshError, TriMesh};
use nalgebra::{Point3, Vector3};
use parry3d_f64::math::Vector as PVec;
use parry3d_f64::query::{PointQuery, PointQueryWithLocation};
use parry3d_f64::shape::{TriMesh as ParryMesh, TrianglePointLocation};
use rayon::prelude::*;

/// Which feature of its triangle a closest point lies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    /// Inside the triangle.
    Face,
    /// On the edge between two mesh vertices (global indices).
    Edge(u32, u32),
    /// On a mesh vertex (global index).
    Vertex(u32),
}

/// The closest point of a surface to a query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    pub point: Point3<f64>,
    /// Euclidean distance from the query, in mesh units.
    pub distance: f64,
    /// Index of the triangle in the mesh as given.
    pub triangle: u32,
    /// Barycentric coordinates of `point` in `triangle` (they sum to 1).
    pub barycentric: [f64; 3],
    pub feature: Feature,
}

/// An exact closest-point index over a triangle mesh. Immutable once built;
/// queries may run from any number of threads.
pub struct SurfaceIndex {
    shape: ParryMesh,
    mesh: TriMesh,
    boundary_vertex: Vec<bool>,
    boundary_edge: std::collections::HashSet<(u32, u32)>,
    normals: Vec<Vector3<f64>>,
}

#[inline]
fn to_parry(p: &Point3<f64>) -> PVec {
    PVec::new(p.x, p.y, p.z)
}

impl SurfaceIndex {
    /// Builds the hierarchy. The mesh must be valid (finite, indices in range,
    /// at least one triangle); degenerate triangles are allowed.
    pub fn new(mesh: &TriMesh) -> Result<SurfaceIndex, MeshError> {
        mesh.validate()?;
        // The hierarchy (sequential inside parry) and the boundary and normal
        // tables are independent: build them side by side.
        let (shape, ((boundary_vertex, boundary_edge), normals)) = crate::parallel::install(|| {
            rayon::join(
                || {
                    let vertices: Vec<PVec> = mesh.positions.iter().map(to_parry).collect();
                    ParryMesh::new(vertices, mesh.triangles.clone())
                },
                || {
                    rayon::join(
                        || {
                            let edges = Edges::new(mesh);
                            let mut boundary_vertex = vec![false; mesh.vertex_count()];
                            let mut boundary_edge = std::collections::HashSet::new();
                            for e in edges.boundary_edges() {
                                let [a, b] = edges.edges[e as usize];
                                boundary_vertex[a as usize] = true;
                                boundary_vertex[b as usize] = true;
                                boundary_edge.insert((a, b));
                            }
                            (boundary_vertex, boundary_edge)
                        },
                        || vertex_normals(mesh, NormalWeighting::Angle),
                    )
                },
            )
        });
        let shape = shape.map_err(|e| MeshError::Invalid(format!("cannot index the mesh: {e:?}")))?;
        let plain = TriMesh::new(mesh.positions.clone(), mesh.triangles.clone());
        Ok(SurfaceIndex {
            shape,
            mesh: plain,
            boundary_vertex,
            boundary_edge,
            normals,
        })
    }

    /// The indexed mesh (positions and triangles only).
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// The closest surface point to `query`, or `None` when the query is not
    /// finite or nothing lies within `max_distance` (pass `f64::INFINITY` for
    /// no limit).
    pub fn closest_point_within(&self, query: &Point3<f64>, max_distance: f64) -> Option<SurfaceHit> {
        if !query.iter().all(|x| x.is_finite()) {
            return None;
        }
        let limit = if max_distance.is_finite() {
            max_distance
        } else {
            f64::MAX
        };
        let (proj, (triangle, location)) =
            self.shape
                .project_local_point_and_get_location_with_max_dist(to_parry(query), false, limit)?;
        let tri = self.mesh.triangles[triangle as usize];
        let (barycentric, feature) = match location {
            TrianglePointLocation::OnVertex(i) => {
                let mut b = [0.0; 3];
                b[i as usize] = 1.0;
                (b, Feature::Vertex(tri[i as usize]))
            }
            TrianglePointLocation::OnEdge(e, [wa, wb]) => {
                // parry numbers the edges AB, BC, AC.
                let (i, j) = [(0, 1), (1, 2), (0, 2)][e as usize];
                let mut b = [0.0; 3];
                b[i] = wa;
                b[j] = wb;
                (b, Feature::Edge(tri[i], tri[j]))
            }
            TrianglePointLocation::OnFace(_, b) => (b, Feature::Face),
            TrianglePointLocation::OnSolid => ([1.0 / 3.0; 3], Feature::Face),
        };
        let point = Point3::new(proj.point.x, proj.point.y, proj.point.z);
        Some(SurfaceHit {
            point,
            distance: (point - query).norm(),
            triangle,
            barycentric,
            feature,
        })
    }

    /// Like [`closest_point_within`](Self::closest_point_within), seeded
    /// with a triangle that is probably close (the previous iteration's
    /// answer): its distance bounds the search, which prunes most of the
    /// hierarchy. The answer is the same as without the hint.
    pub fn closest_point_hinted(&self, query: &Point3<f64>, max_distance: f64, hint: u32) -> Option<SurfaceHit> {
        let Some(&[a, b, c]) = self.mesh.triangles.get(hint as usize) else {
            return self.closest_point_within(query, max_distance);
        };
        if !query.iter().all(|x| x.is_finite()) {
            return None;
        }
        let [a, b, c] = [a, b, c].map(|i| to_parry(&self.mesh.positions[i as usize]));
        let bound = parry3d_f64::shape::Triangle::new(a, b, c).distance_to_local_point(to_parry(query), true);
        if bound >= max_distance {
            return self.closest_point_within(query, max_distance);
        }
        // A hair above the hint's own distance, so rounding cannot prune the hint itself.
        let slack = 1e-9 * (bound + self.mesh.positions[0].coords.abs().max());
        self.closest_point_within(query, bound + slack)
            .or_else(|| self.closest_point_within(query, max_distance))
    }

    /// The closest surface point to `query` (`None` only for a non-finite query).
    pub fn closest_point(&self, query: &Point3<f64>) -> Option<SurfaceHit> {
        self.closest_point_within(query, f64::INFINITY)
    }

    /// Closest points of many queries, in parallel on the library's thread
    /// pool; result `i` belongs to query `i`.
    pub fn closest_points(&self, queries: &[Point3<f64>], max_distance: f64) -> Vec<Option<SurfaceHit>> {
        crate::parallel::install(|| {
            queries
                .par_iter()
                .with_min_len(256)
                .map(|q| self.closest_point_within(q, max_distance))
                .collect()
        })
    }

    /// [`closest_point_hinted`](Self::closest_point_hinted) for many
    /// queries, in parallel on the library's thread pool: query `i` seeded
    /// with triangle `hints[i]` (`u32::MAX`: no hint); result `i` belongs to
    /// query `i`.
    pub fn closest_points_hinted(
        &self,
        queries: &[Point3<f64>],
        max_distance: f64,
        hints: &[u32],
    ) -> Vec<Option<SurfaceHit>> {
        assert_eq!(queries.len(), hints.len(), "one hint per query");
        crate::parallel::install(|| {
            queries
                .par_iter()
                .zip(hints)
                .with_min_len(256)
                .map(|(q, &hint)| self.closest_point_hinted(q, max_distance, hint))
                .collect()
        })
    }

    /// Whether a hit lies on the mesh boundary (a boundary edge or vertex).
    pub fn is_on_boundary(&self, hit: &SurfaceHit) -> bool {
        match hit.feature {
            Feature::Face => false,
            Feature::Vertex(v) => self.boundary_vertex[v as usize],
            Feature::Edge(a, b) => self.boundary_edge.contains(&(a.min(b), a.max(b))),
        }
    }

    /// The surface normal at a hit: the barycentric blend of the
    /// angle-weighted vertex normals, normalised (zero where undefined).
    pub fn normal_at(&self, hit: &SurfaceHit) -> Vector3<f64> {
        let tri = self.mesh.triangles[hit.triangle as usize];
        let n: Vector3<f64> = (0..3).map(|k| self.normals[tri[k] as usize] * hit.barycentric[k]).sum();
        n.try_normalize(0.0).unwrap_or_else(Vector3::zeros)
    }

    /// Whether the open segment from `a` to `b` crosses the surface anywhere
    /// except on triangles that use vertex `exclude_vertex` (the segment's own
    /// start when it is a vertex of this mesh).
    pub fn segment_crosses(&self, a: &Point3<f64>, b: &Point3<f64>, exclude_vertex: Option<u32>) -> bool {
        use parry3d_f64::query::{Ray, RayCast};
        let d = b - a;
        let len = d.norm();
        if len == 0.0 || !len.is_finite() {
            return false;
        }
        let dir = d / len;
        let ray = Ray::new(to_parry(a), PVec::new(dir.x, dir.y, dir.z));
        // Walk the hits along the segment, skipping the excluded fan.
        let mut start = 1e-9 * len;
        while start < len * (1.0 - 1e-9) {
            let shifted = Ray::new(ray.origin + ray.dir * start, ray.dir);
            let Some(hit) = self
                .shape
                .cast_local_ray_and_get_normal(&shifted, len * (1.0 - 1e-9) - start, false)
            else {
                return false;
            };
            let t = hit.subshape;
            let tri = self.mesh.triangles[t as usize];
            if exclude_vertex.is_none_or(|v| !tri.contains(&v)) {
                return true;
            }
            start += hit.time_of_impact + 1e-9 * len;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::test_meshes::{grid, octahedron};

    /// Distance from a point to a triangle by brute force over a fine
    /// barycentric sampling plus the exact edge projections.
    fn brute_distance(m: &TriMesh, q: &Point3<f64>) -> f64 {
        let mut best = f64::INFINITY;
        for t in 0..m.triangle_count() {
            let p = m.triangle_points(t);
            for k in 0..3 {
                let (a, b) = (p[k], p[(k + 1) % 3]);
                let s = ((q - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                best = best.min((a + (b - a) * s - q).norm());
            }
            let n = crate::mesh::geometry::triangle_cross(&p).normalize();
            let proj = q - n * (q - p[0]).dot(&n);
            // Inside test by same-side signs.
            let inside = (0..3).all(|k| (p[(k + 1) % 3] - p[k]).cross(&(proj - p[k])).dot(&n) >= 0.0);
            if inside {
                best = best.min((q - proj).norm());
            }
        }
        best
    }

    #[test]
    fn hits_are_exact_and_consistent() {
        let m = grid(6, |x, y| 0.3 * (x * 0.9).sin() * (y * 0.7).cos());
        let index = SurfaceIndex::new(&m).unwrap();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 1_000_000) as f64 / 1_000_000.0
        };
        for _ in 0..500 {
            let q = Point3::new(rnd() * 8.0 - 1.0, rnd() * 8.0 - 1.0, rnd() * 4.0 - 2.0);
            let hit = index.closest_point(&q).unwrap();
            assert!((hit.distance - brute_distance(&m, &q)).abs() < 1e-9, "{q}");
            // The barycentric coordinates reproduce the point.
            let p = m.triangle_points(hit.triangle as usize);
            let r =
                p[0].coords * hit.barycentric[0] + p[1].coords * hit.barycentric[1] + p[2].coords * hit.barycentric[2];
            assert!((r - hit.point.coords).norm() < 1e-9, "{hit:?}");
            assert!((hit.barycentric.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        // Hinted in a batch (good, bad and missing hints): the same distances.
        let queries: Vec<Point3<f64>> = (0..300)
            .map(|_| Point3::new(rnd() * 8.0 - 1.0, rnd() * 8.0 - 1.0, rnd() * 4.0 - 2.0))
            .collect();
        let hints: Vec<u32> = (0..queries.len() as u32)
            .map(|i| {
                if i % 7 == 0 {
                    u32::MAX
                } else {
                    (i * 13) % m.triangle_count() as u32
                }
            })
            .collect();
        let hinted = index.closest_points_hinted(&queries, f64::INFINITY, &hints);
        for (q, hit) in queries.iter().zip(&hinted) {
            assert!((hit.unwrap().distance - brute_distance(&m, q)).abs() < 1e-9, "{q}");
        }
    }

    #[test]
    fn features_and_boundary() {
        let m = grid(2, |_, _| 0.0);
        let index = SurfaceIndex::new(&m).unwrap();
        // Beyond the corner (0, 0): the hit is vertex 0, on the boundary.
        let hit = index.closest_point(&Point3::new(-1.0, -1.0, 0.5)).unwrap();
        assert_eq!(hit.feature, Feature::Vertex(0));
        assert!(index.is_on_boundary(&hit));
        // Beyond the edge y = 0 at x = 0.5.
        let hit = index.closest_point(&Point3::new(0.5, -1.0, 0.0)).unwrap();
        assert!(
            matches!(hit.feature, Feature::Edge(0, 1) | Feature::Edge(1, 0)),
            "{hit:?}"
        );
        assert!(index.is_on_boundary(&hit));
        // Above the interior.
        let hit = index.closest_point(&Point3::new(0.8, 1.3, 2.0)).unwrap();
        assert_eq!(hit.feature, Feature::Face);
        assert!(!index.is_on_boundary(&hit));
        assert!((hit.distance - 2.0).abs() < 1e-12);
        assert!((index.normal_at(&hit) - Vector3::z()).norm() < 1e-12);
        // Pruning by distance: found within the limit, not beyond it.
        assert!(index.closest_point_within(&Point3::new(0.8, 1.3, 2.0), 1.5).is_none());
        for (q, limit) in [
            (Point3::new(0.8, 1.3, 0.3), 1.0),
            (Point3::new(1.1, 0.2, -0.2), 0.25),
            (Point3::new(0.5, -0.2, 0.0), 0.5),
        ] {
            let exact = index.closest_point(&q).unwrap();
            let within = index.closest_point_within(&q, limit);
            assert_eq!(within, Some(exact), "{q} limit {limit}");
        }
        assert!(index.closest_point(&Point3::new(f64::NAN, 0.0, 0.0)).is_none());
    }

    #[test]
    fn segments_crossing_a_closed_surface() {
        let m = octahedron();
        let index = SurfaceIndex::new(&m).unwrap();
        let inside = Point3::origin();
        assert!(index.segment_crosses(&inside, &Point3::new(3.0, 0.2, 0.1), None));
        assert!(!index.segment_crosses(&Point3::new(2.0, 2.0, 2.0), &Point3::new(3.0, 2.0, 2.0), None));
        // From a vertex outwards: its own fan does not count.
        assert!(!index.segment_crosses(&m.positions[0], &Point3::new(2.0, 0.0, 0.0), Some(0)));
        // From vertex 0 through the solid to the far side crosses the opposite faces.
        assert!(index.segment_crosses(&m.positions[0], &Point3::new(-2.0, 0.0, 0.0), Some(0)));
    }
}
