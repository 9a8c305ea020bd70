//! Resampling of dense scans to the density a registration can use.
//!
//! A template with edges of 3 mm gains nothing from a scan sampled every
//! 0.25 mm: its closest points move by less than the scanner's noise, while
//! every stage after it (cleaning, the closest-point hierarchy, each query)
//! grows with the scan. Resampling keeps the cost flat past a useful density.

use super::TriMesh;
use nalgebra::Point3;

/// Mean edge length of a mesh, from at most `MEAN_EDGE_SAMPLE` evenly spread
/// triangles (a dense scan's triangles are alike; the estimate is for
/// choosing a density, not for geometry).
pub fn mean_edge_length_estimate(mesh: &TriMesh) -> f64 {
    const MEAN_EDGE_SAMPLE: usize = 65_536;
    let f = mesh.triangles.len();
    if f == 0 {
        return 0.0;
    }
    let stride = f.div_ceil(MEAN_EDGE_SAMPLE);
    let (mut sum, mut count) = (0.0, 0usize);
    for t in mesh.triangles.iter().step_by(stride) {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        sum += (b - a).norm() + (c - b).norm() + (a - c).norm();
        count += 3;
    }
    sum / count as f64
}

/// Resamples `mesh` so that its mean edge is about `target_edge` (mesh
/// units), when that removes at least half of its triangles; otherwise
/// returns `None` and the mesh is better used as it is.
///
/// The triangles come from meshoptimizer's clustering simplifier, and every
/// vertex kept is one of the input's, at its input position in f64, so no
/// point is moved off the scanned surface; boundary vertices are all kept.
/// Per-vertex attributes follow their vertices. The result may have small
/// non-manifold spots where clusters meet; the registration's cleaning and
/// orientation steps expect them.
pub fn resample_to_edge(mesh: &TriMesh, target_edge: f64) -> Option<TriMesh> {
    // meshoptimizer trusts its indices: an invalid mesh is left to the caller.
    if mesh.validate().is_err() {
        return None;
    }
    let f = mesh.triangles.len();
    let edge = mean_edge_length_estimate(mesh);
    if !(target_edge.is_finite() && target_edge > 0.0 && edge > 0.0) {
        return None;
    }
    // Triangle count scales with the inverse square of the edge length.
    let wanted = (f as f64 * (edge / target_edge).powi(2)).ceil() as usize;
    if wanted.saturating_mul(2) > f || wanted < 1 {
        return None;
    }
    // meshoptimizer reads f32 positions: centre them first so that a scan far
    // from its origin (metres with a 100 m offset, say) keeps its precision.
    let (lo, hi) = mesh.positions.iter().fold(
        (Point3::from([f64::INFINITY; 3]), Point3::from([f64::NEG_INFINITY; 3])),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let centre = nalgebra::center(&lo, &hi);
    let local: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| {
            let d = p - centre;
            [d.x as f32, d.y as f32, d.z as f32]
        })
        .collect();
    // SAFETY: `[f32; 3]` is 12 plain bytes without padding, and `local` outlives `bytes`.
    let bytes: &[u8] = unsafe { std::slice::from_raw_parts(local.as_ptr().cast(), local.len() * 12) };
    let adapter = meshopt::VertexDataAdapter::new(bytes, 12, 0).ok()?;
    // SAFETY: `[u32; 3]` is three `u32`s without padding; the indices are in range (validated).
    let indices: &[u32] = unsafe { std::slice::from_raw_parts(mesh.triangles.as_ptr().cast(), f * 3) };
    // Boundary vertices are locked, so that holes (nostrils, an open mouth,
    // what a view missed) keep their exact outline: the correspondence rules
    // reject targets on the scan's boundary (on the facebench dev suite, at
    // 0.6 template edges: 0.954 mm with the locks, 0.963 without).
    let lock = super::topology::boundary_vertex_flags(mesh);
    // The triangle count decides; an error bound of the whole extent never binds.
    let kept = meshopt::simplify_sloppy_with_locks(indices, &adapter, &lock, wanted * 3, 1.0, None);
    if kept.is_empty() {
        return None;
    }
    let mut out = mesh.clone();
    out.triangles = kept.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let mut used = vec![false; out.positions.len()];
    for t in &out.triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    out.retain_vertices(&used);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The project's test grid of `n` x `n` squares, scaled to side `h` and
    /// moved to `offset` on every axis.
    fn grid(n: usize, h: f64, offset: f64) -> TriMesh {
        let mut mesh = crate::mesh::test_meshes::grid(n, |_, _| 0.0);
        for p in &mut mesh.positions {
            *p = Point3::new(offset + p.x * h, offset + p.y * h, offset);
        }
        mesh
    }

    #[test]
    fn dense_grid_is_coarsened_to_the_target_edge_with_input_vertices() {
        // 0.1-unit squares, far from the origin (f32 alone would blur them).
        let mesh = grid(200, 0.1, 1.0e4);
        let r = resample_to_edge(&mesh, 0.4).expect("16 x fewer triangles wanted");
        let ratio = r.triangle_count() as f64 / mesh.triangle_count() as f64;
        assert!((0.03..0.15).contains(&ratio), "triangle ratio {ratio}");
        let e = mean_edge_length_estimate(&r);
        assert!((0.2..0.8).contains(&e), "mean edge {e}");
        // The outline is kept whole: all 800 boundary vertices of the grid.
        let on_border = |x: f64| x == 1.0e4 || x == 1.0e4 + 200.0 * 0.1;
        let border = r.positions.iter().filter(|p| on_border(p.x) || on_border(p.y)).count();
        assert_eq!(border, 800);
        // Every kept vertex is an input vertex, exactly.
        for p in &r.positions {
            let (i, j) = ((p.x - 1.0e4) / 0.1, (p.y - 1.0e4) / 0.1);
            assert!((i - i.round()).abs() < 1e-6 && (j - j.round()).abs() < 1e-6, "{p}");
            assert_eq!(p.z, 1.0e4);
        }
        r.validate().unwrap();
    }

    #[test]
    fn meshes_already_near_the_target_are_left_alone() {
        let mesh = grid(50, 0.1, 0.0);
        assert!(resample_to_edge(&mesh, 0.12).is_none());
        assert!(resample_to_edge(&mesh, 0.05).is_none());
        assert!(resample_to_edge(&mesh, f64::NAN).is_none());
        assert!(resample_to_edge(&TriMesh::default(), 1.0).is_none());
        let mut broken = grid(50, 0.01, 0.0);
        broken.triangles[0][0] = 1_000_000;
        assert!(
            resample_to_edge(&broken, 1.0).is_none(),
            "an index out of range is refused"
        );
    }
}
