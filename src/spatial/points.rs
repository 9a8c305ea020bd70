//! Nearest neighbours in point sets (kd-tree), and normals of point clouds.

use crate::mesh::MeshError;
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;

/// A static kd-tree over points (vertices of a mesh, or a point cloud).
pub struct PointIndex {
    tree: ImmutableKdTree<f64, u32, 3, 32>,
    points: Vec<Point3<f64>>,
}

impl PointIndex {
    /// Indexes `points`; all must be finite, and there must be at least one.
    pub fn new(points: &[Point3<f64>]) -> Result<PointIndex, MeshError> {
        if points.is_empty() {
            return Err(MeshError::Empty {
                vertices: 0,
                triangles: 0,
            });
        }
        if points.len() > u32::MAX as usize {
            return Err(MeshError::TooManyVertices { count: points.len() });
        }
        if let Some((vertex, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| !p.iter().all(|x| x.is_finite()))
        {
            let axis = (0..3).find(|&a| !p[a].is_finite()).unwrap();
            return Err(MeshError::NonFinite {
                vertex,
                axis,
                value: p[axis],
            });
        }
        let raw: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        Ok(PointIndex {
            tree: ImmutableKdTree::new_from_slice(&raw),
            points: points.to_vec(),
        })
    }

    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// The nearest indexed point: (index, distance). Among equidistant points
    /// any one may be returned.
    pub fn nearest(&self, q: &Point3<f64>) -> (u32, f64) {
        let n = self.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
        (n.item, n.distance.sqrt())
    }

    /// The nearest indexed point within `max_distance` (inclusive), if any:
    /// the same answer as [`PointIndex::nearest`] when that one is close
    /// enough, but a far query costs little (the search never leaves the
    /// ball), which is what a global pose search mostly asks.
    pub fn nearest_within(&self, q: &Point3<f64>, max_distance: f64) -> Option<(u32, f64)> {
        let one = std::num::NonZeroUsize::MIN;
        self.tree
            .nearest_n_within::<SquaredEuclidean>(&[q.x, q.y, q.z], max_distance * max_distance, one, false)
            .first()
            .map(|n| (n.item, n.distance.sqrt()))
    }

    /// Like [`nearest_within`](Self::nearest_within), seeded with an index
    /// that is probably close (the previous iteration's answer): its
    /// distance bounds the ball, which prunes most of the tree. The answer
    /// is the same as without the hint (up to equidistant points).
    pub fn nearest_within_hinted(&self, q: &Point3<f64>, max_distance: f64, hint: u32) -> Option<(u32, f64)> {
        let Some(h) = self.points.get(hint as usize) else {
            return self.nearest_within(q, max_distance);
        };
        // A hair above the hint's own distance, so rounding cannot prune the hint itself.
        let bound = (q - h).norm() * (1.0 + 1e-9);
        self.nearest_within(q, max_distance.min(bound))
    }

    /// The `k` nearest points, closest first: (index, distance).
    pub fn k_nearest(&self, q: &Point3<f64>, k: usize) -> Vec<(u32, f64)> {
        let Some(k) = std::num::NonZeroUsize::new(k.min(self.points.len())) else {
            return Vec::new();
        };
        self.tree
            .nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k)
            .into_iter()
            .map(|n| (n.item, n.distance.sqrt()))
            .collect()
    }

    /// Nearest points of many queries in parallel (non-finite queries get `None`).
    pub fn nearest_many(&self, queries: &[Point3<f64>]) -> Vec<Option<(u32, f64)>> {
        crate::parallel::install(|| {
            queries
                .par_iter()
                .with_min_len(512)
                .map(|q| q.iter().all(|x| x.is_finite()).then(|| self.nearest(q)))
                .collect()
        })
    }

    /// Unit normals of the indexed points as a point cloud: the direction of
    /// least variance of each point's `k` nearest neighbours (PCA). The sign
    /// is chosen to face `viewpoint` when given (a scanner position), else
    /// left as the eigen solver returns it; callers comparing normals of
    /// unknown orientation should compare `|cos|`.
    pub fn pca_normals(&self, k: usize, viewpoint: Option<Point3<f64>>) -> Vec<Vector3<f64>> {
        let k = k.clamp(3, self.points.len().max(3));
        crate::parallel::install(|| {
            self.points
                .par_iter()
                .map(|p| {
                    let nb = self.k_nearest(p, k);
                    let (_, mut n) = fit_plane(nb.iter().map(|&(i, _)| self.points[i as usize]));
                    if let Some(v) = viewpoint {
                        if n.dot(&(v - p)) < 0.0 {
                            n = -n;
                        }
                    }
                    n
                })
                .collect()
        })
    }
}

/// The least-squares plane through `points` (at least one): their centroid
/// and the unit direction of least variance (PCA; its sign as the eigen
/// solver returns it). Iterates `points` twice, allocating nothing.
pub fn fit_plane<I>(points: I) -> (Point3<f64>, Vector3<f64>)
where
    I: Iterator<Item = Point3<f64>> + Clone,
{
    let (sum, n) = points
        .clone()
        .fold((Vector3::zeros(), 0usize), |(s, n), p| (s + p.coords, n + 1));
    let c: Vector3<f64> = sum / n as f64;
    let cov: Matrix3<f64> = points
        .map(|p| {
            let d = p.coords - c;
            d * d.transpose()
        })
        .sum();
    let eig = SymmetricEigen::new(cov);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .expect("3 eigenvalues");
    (Point3::from(c), eig.eigenvectors.column(imin).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 500 points along a winding curve.
    fn scattered_points() -> Vec<Point3<f64>> {
        (0..500)
            .map(|i| Point3::new((i as f64 * 0.37).sin() * 3.0, (i as f64 * 0.11).cos(), i as f64 * 0.01))
            .collect()
    }

    /// The `j`th query point, about the same region as [`scattered_points`].
    fn query(j: u32) -> Point3<f64> {
        Point3::new((j as f64 * 0.7).cos() * 3.0, (j as f64 * 0.3).sin(), j as f64 * 0.05)
    }

    #[test]
    fn a_hint_changes_no_answer() {
        let pts = scattered_points();
        let index = PointIndex::new(&pts).unwrap();
        for j in 0..200 {
            let q = query(j);
            for limit in [0.05, 0.5, 5.0] {
                let plain = index.nearest_within(&q, limit);
                // Hints near and far, on the answer itself, and out of range.
                for hint in [plain.map_or(0, |(i, _)| i), (j * 7) % 500, 499, u32::MAX] {
                    assert_eq!(
                        index.nearest_within_hinted(&q, limit, hint),
                        plain,
                        "query {j}, limit {limit}, hint {hint}"
                    );
                }
            }
        }
        // A query on an indexed point, hinted with it: distance 0 is kept.
        assert_eq!(index.nearest_within_hinted(&pts[17], 1.0, 17), Some((17, 0.0)));
    }

    #[test]
    fn nearest_matches_brute_force() {
        let pts = scattered_points();
        let index = PointIndex::new(&pts).unwrap();
        for j in 0..100 {
            let q = query(j);
            let (i, d) = index.nearest(&q);
            let best = pts.iter().map(|p| (p - q).norm()).fold(f64::INFINITY, f64::min);
            assert!((d - best).abs() < 1e-12);
            assert!(((pts[i as usize] - q).norm() - best).abs() < 1e-12);
            // Bounded: the same point inside the bound, nothing beyond it.
            let (iw, dw) = index.nearest_within(&q, best * 1.01 + 1e-9).expect("within the bound");
            assert!((dw - best).abs() < 1e-12 && ((pts[iw as usize] - q).norm() - best).abs() < 1e-12);
            assert_eq!(index.nearest_within(&q, best * 0.99), None);
            let knn = index.k_nearest(&q, 5);
            assert_eq!(knn.len(), 5);
            assert!(knn.windows(2).all(|w| w[0].1 <= w[1].1));
        }
        assert!(PointIndex::new(&[]).is_err());
        assert!(PointIndex::new(&[Point3::new(f64::NAN, 0.0, 0.0)]).is_err());
    }

    #[test]
    fn plane_normals() {
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64, (i / 20) as f64, 2.0))
            .collect();
        let index = PointIndex::new(&pts).unwrap();
        let n = index.pca_normals(8, Some(Point3::new(5.0, 5.0, 10.0)));
        assert!(n.iter().all(|n| (n - Vector3::z()).norm() < 1e-9));
    }
}
