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
    grid: Option<NearestGrid>,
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
            grid: None,
        })
    }

    /// Adds a grid of cells of side `cell` over the points' bounding box
    /// grown by `reach` (in the points' units), unless it would take more
    /// than `max_cells` cells. A [`nearest_within`](Self::nearest_within)
    /// query whose limit is within the reach then skips the tree when the
    /// grid shows nothing within the limit, and otherwise searches a ball no
    /// wider than the distance to a point near its cell: the far queries of
    /// a global pose search cost almost nothing. The answers stay the same
    /// (up to equidistant points).
    pub fn with_grid(mut self, cell: f64, reach: f64, max_cells: usize) -> PointIndex {
        self.grid = NearestGrid::new(&self.points, cell, reach, max_cells);
        self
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
        let mut radius = max_distance;
        if let Some(grid) = self.grid.as_ref().filter(|g| max_distance <= g.reach) {
            let (lower, near) = grid.bound(q)?;
            if lower > max_distance {
                return None;
            }
            // A hair above that point's own distance, so that rounding cannot prune it.
            radius = radius.min((q - self.points[near as usize]).norm() * (1.0 + 1e-9));
        }
        let one = std::num::NonZeroUsize::MIN;
        self.tree
            .nearest_n_within::<SquaredEuclidean>(&[q.x, q.y, q.z], radius * radius, one, false)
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

/// A grid over a [`PointIndex`]'s points, their bounding box grown by a
/// reach: each cell holds a lower bound on its centre's distance to the
/// points and a point near it, so that a query within the reach farther
/// than its limit is turned down without a search (most of a global pose
/// search's queries, from poses far off), and the others search a small
/// ball.
///
/// Built without a query: the exact Euclidean distance transform of the
/// cells holding a point (Felzenszwalb and Huttenlocher's lower envelope of
/// parabolas, one axis at a time), which bounds the points' distance to
/// within a cell's diagonal.
struct NearestGrid {
    origin: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    reach: f64,
    /// Per cell: a point in the nearest cell that holds one, and the
    /// distance between the two cells' centres.
    nearest: Vec<(u32, f64)>,
}

impl NearestGrid {
    /// Cells of side `cell` covering `pts` (at least one, all finite)
    /// grown by `reach` (both positive, in the points' units); `None` if
    /// that would take more than `max_cells` cells.
    fn new(pts: &[Point3<f64>], cell: f64, reach: f64, max_cells: usize) -> Option<NearestGrid> {
        if !(cell > 0.0 && reach > 0.0 && cell.is_finite() && reach.is_finite()) {
            return None;
        }
        let (lo, hi) = crate::mesh::geometry::points_bounding_box(pts)?;
        // A cell beyond the reach, so that a query outside the grid is
        // farther than the reach from every point even after rounding.
        let margin = reach + cell;
        let origin = lo - Vector3::repeat(margin);
        let extent = hi - lo + Vector3::repeat(2.0 * margin);
        let dims = [0, 1, 2].map(|a| ((extent[a] / cell).ceil() as usize).max(1));
        let count = dims[0].checked_mul(dims[1])?.checked_mul(dims[2])?;
        if count > max_cells {
            return None;
        }
        let mut grid = NearestGrid {
            origin,
            cell,
            dims,
            reach,
            nearest: Vec::new(),
        };
        // Squared distance in cells to the nearest occupied cell, and that cell.
        let mut squared = vec![f64::INFINITY; count];
        let mut owner = vec![u32::MAX; count];
        for (i, p) in pts.iter().enumerate() {
            // Every point must own a cell, or the bounds would not hold.
            let k = grid.flat(grid.cell_of(p)?);
            if owner[k] == u32::MAX {
                squared[k] = 0.0;
                owner[k] = i as u32;
            }
        }
        let strides = [1, dims[0], dims[0] * dims[1]];
        for axis in 0..3 {
            let (n, stride) = (dims[axis], strides[axis]);
            // The lines along `axis`: the cells whose coordinate on it is 0.
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let starts: Vec<usize> = (0..dims[b])
                .flat_map(|j| (0..dims[a]).map(move |i| i * strides[a] + j * strides[b]))
                .collect();
            let lines: Vec<(Vec<f64>, Vec<u32>)> = crate::parallel::install(|| {
                starts
                    .par_iter()
                    .with_min_len(64)
                    .map(|&k0| {
                        let f: Vec<f64> = (0..n).map(|i| squared[k0 + i * stride]).collect();
                        let o: Vec<u32> = (0..n).map(|i| owner[k0 + i * stride]).collect();
                        lower_envelope(&f, &o)
                    })
                    .collect()
            });
            for (&k0, (f, o)) in starts.iter().zip(lines) {
                for i in 0..n {
                    squared[k0 + i * stride] = f[i];
                    owner[k0 + i * stride] = o[i];
                }
            }
        }
        grid.nearest = squared
            .iter()
            .zip(&owner)
            .map(|(&d2, &o)| (o, d2.sqrt() * cell))
            .collect();
        Some(grid)
    }

    /// The coordinates of the cell holding `q`, if any.
    fn cell_of(&self, q: &Point3<f64>) -> Option<[usize; 3]> {
        let mut k = [0usize; 3];
        for a in 0..3 {
            let t = (q[a] - self.origin[a]) / self.cell;
            if !(t >= 0.0 && t < self.dims[a] as f64) {
                return None;
            }
            k[a] = t as usize;
        }
        Some(k)
    }

    /// The index in `nearest` of the cell at `k`.
    fn flat(&self, k: [usize; 3]) -> usize {
        k[0] + self.dims[0] * (k[1] + self.dims[1] * k[2])
    }

    /// For `q` within the grid: a lower bound on its distance to the
    /// points, and a point (maybe not the nearest). `None` outside the
    /// grid, where every point lies farther than the reach.
    fn bound(&self, q: &Point3<f64>) -> Option<(f64, u32)> {
        let k = self.cell_of(q)?;
        let (o, centres) = self.nearest[self.flat(k)];
        let centre = self.origin + Vector3::new(k[0] as f64 + 0.5, k[1] as f64 + 0.5, k[2] as f64 + 0.5) * self.cell;
        // A point lies within half a diagonal of its cell's centre, and q of its own.
        let lower = centres - 0.5 * self.cell * 3f64.sqrt() - (q - centre).norm();
        Some((lower, o))
    }
}

/// One line of the squared distance transform: for each cell `i` the least
/// `f[j] + (i − j)²` and the `owner` of that `j` (infinite `f`: no owner yet).
fn lower_envelope(f: &[f64], owner: &[u32]) -> (Vec<f64>, Vec<u32>) {
    let n = f.len();
    let mut out = (vec![f64::INFINITY; n], vec![u32::MAX; n]);
    // Parabola apexes `v` and where each starts to be the lowest, `z`.
    let mut v: Vec<usize> = Vec::with_capacity(n);
    let mut z: Vec<f64> = Vec::with_capacity(n + 1);
    for q in (0..n).filter(|&q| f[q].is_finite()) {
        loop {
            let Some(&p) = v.last() else {
                v.push(q);
                z.push(f64::NEG_INFINITY);
                break;
            };
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= *z.last().unwrap() {
                v.pop();
                z.pop();
            } else {
                v.push(q);
                z.push(s);
                break;
            }
        }
    }
    if v.is_empty() {
        return out;
    }
    let mut j = 0;
    for i in 0..n {
        while j + 1 < v.len() && z[j + 1] < i as f64 {
            j += 1;
        }
        let p = v[j];
        out.0[i] = f[p] + ((i as f64) - (p as f64)).powi(2);
        out.1[i] = owner[p];
    }
    out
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
    fn a_grid_changes_no_answer() {
        let pts = scattered_points();
        let plain = PointIndex::new(&pts).unwrap();
        for (cell, reach) in [(0.1, 0.5), (0.3, 2.0), (1.0, 0.5), (5.0, 3.0)] {
            let gridded = PointIndex::new(&pts).unwrap().with_grid(cell, reach, 1 << 20);
            assert!(gridded.grid.is_some());
            // The queries' region and well beyond it (outside the grid).
            for j in 0..400 {
                let q = query(j) * if j % 4 == 0 { 3.0 } else { 1.0 };
                for limit in [0.01, 0.2, 0.5, 2.0, 10.0] {
                    let want = plain.nearest_within(&q, limit);
                    let got = gridded.nearest_within(&q, limit);
                    assert_eq!(got, want, "cell {cell}, reach {reach}, query {j}, limit {limit}");
                    let hint = (j * 13) % 500;
                    assert_eq!(gridded.nearest_within_hinted(&q, limit, hint), want);
                }
            }
        }
        // Too many cells: no grid, the same answers.
        let none = PointIndex::new(&pts).unwrap().with_grid(0.001, 1.0, 1000);
        assert!(none.grid.is_none());
        assert_eq!(
            none.nearest_within(&query(3), 1.0),
            plain.nearest_within(&query(3), 1.0)
        );
    }

    #[test]
    fn the_grids_distance_transform_is_exact() {
        // Every cell's distance to the nearest occupied cell, against all pairs.
        let pts: Vec<Point3<f64>> = scattered_points().into_iter().step_by(25).collect();
        let grid = NearestGrid::new(&pts, 0.4, 1.0, 1 << 20).unwrap();
        let [nx, ny, _] = grid.dims;
        let coords = |k: usize| Vector3::new((k % nx) as f64, ((k / nx) % ny) as f64, (k / (nx * ny)) as f64);
        let cell = |p: &Point3<f64>| grid.flat(grid.cell_of(p).unwrap());
        let occupied: Vec<usize> = pts.iter().map(cell).collect();
        for (k, &(owner, distance)) in grid.nearest.iter().enumerate() {
            let best = occupied
                .iter()
                .map(|&o| (coords(o) - coords(k)).norm() * grid.cell)
                .fold(f64::INFINITY, f64::min);
            assert!((distance - best).abs() < 1e-9, "cell {k}: {distance} against {best}");
            let from_owner = (coords(cell(&pts[owner as usize])) - coords(k)).norm() * grid.cell;
            assert!(
                (from_owner - best).abs() < 1e-9,
                "cell {k}: its point is not in a nearest cell"
            );
        }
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
