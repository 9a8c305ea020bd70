//! Property tests of geometry invariants on random meshes and point sets:
//! Laplacian rows sum to zero, rigid alignment does not depend on the order
//! of the points, an exact closest point is never farther than any vertex,
//! and reading what was written gives it back.

use morphface::io::{WriteOptions, read_mesh, write_mesh};
use morphface::mesh::TriMesh;
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use morphface::rigid::umeyama;
use morphface::spatial::SurfaceIndex;
use nalgebra::Point3;
use proptest::prelude::*;

/// A height field over an n × n grid with random heights: a valid, varied mesh.
fn height_field(n: usize, heights: &[f64]) -> TriMesh {
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            positions.push(Point3::new(
                i as f64,
                j as f64,
                heights[(j * (n + 1) + i) % heights.len()],
            ));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(positions, triangles)
}

fn point() -> impl Strategy<Value = Point3<f64>> {
    (-100.0..100.0f64, -100.0..100.0f64, -100.0..100.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn laplacian_rows_sum_to_zero(n in 1usize..8, heights in prop::collection::vec(-0.4..0.4f64, 1..30)) {
        let mesh = height_field(n, &heights);
        for kind in [LaplacianKind::Uniform, LaplacianKind::Cotangent] {
            let l = laplacian(&mesh, kind).unwrap();
            for (r, row) in l.outer_iterator().enumerate() {
                let sum: f64 = row.iter().map(|(_, v)| v).sum();
                let scale: f64 = row.iter().map(|(_, v)| v.abs()).sum::<f64>().max(1.0);
                prop_assert!(sum.abs() <= 1e-12 * scale, "row {r} sums to {sum}");
            }
        }
    }

    #[test]
    fn rigid_alignment_ignores_point_order(
        src in prop::collection::vec(point(), 4..40),
        angles in (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64),
        shift in point(),
        scale in 0.2..5.0f64,
        seed in any::<u64>(),
    ) {
        let r = nalgebra::Rotation3::from_euler_angles(angles.0, angles.1, angles.2);
        let dst: Vec<Point3<f64>> = src.iter().map(|p| Point3::from(r * p.coords * scale + shift.coords)).collect();
        let Ok(a) = umeyama(&src, &dst, None, true) else { return Ok(()); };
        // The same pairs in another order.
        let mut order: Vec<usize> = (0..src.len()).collect();
        let mut s = seed;
        for i in (1..order.len()).rev() {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            order.swap(i, (s >> 33) as usize % (i + 1));
        }
        let src2: Vec<_> = order.iter().map(|&i| src[i]).collect();
        let dst2: Vec<_> = order.iter().map(|&i| dst[i]).collect();
        let b = umeyama(&src2, &dst2, None, true).unwrap();
        prop_assert!((a.scale - b.scale).abs() <= 1e-9 * a.scale);
        prop_assert!((a.rotation.matrix() - b.rotation.matrix()).norm() <= 1e-9);
        prop_assert!((a.translation - b.translation).norm() <= 1e-7 * (1.0 + a.translation.norm()));
    }

    #[test]
    fn closest_point_is_never_farther_than_a_vertex(
        n in 1usize..6,
        heights in prop::collection::vec(-2.0..2.0f64, 1..20),
        queries in prop::collection::vec(point(), 1..20),
    ) {
        let mesh = height_field(n, &heights);
        let index = SurfaceIndex::new(&mesh).unwrap();
        for q in &queries {
            let hit = index.closest_point(q).unwrap();
            let nearest_vertex = mesh.positions.iter().map(|p| (p - q).norm()).fold(f64::INFINITY, f64::min);
            prop_assert!(hit.distance <= nearest_vertex * (1.0 + 1e-12) + 1e-12,
                "closest point at {} but a vertex at {}", hit.distance, nearest_vertex);
            prop_assert!(((hit.point - q).norm() - hit.distance).abs() <= 1e-9 * (1.0 + hit.distance));
        }
    }

    #[test]
    fn reading_what_was_written_gives_it_back(
        n in 1usize..6,
        heights in prop::collection::vec(-1e3..1e3f64, 1..20),
        format in 0usize..4,
    ) {
        let mesh = height_field(n, &heights);
        let dir = tempfile::tempdir().unwrap();
        let ext = ["ply", "obj", "off", "ply"][format];
        let path = dir.path().join(format!("m.{ext}"));
        let options = WriteOptions { binary: format != 3, single_precision: false };
        write_mesh(&path, &mesh, options).unwrap();
        let back = read_mesh(&path).unwrap();
        prop_assert_eq!(&back.triangles, &mesh.triangles);
        for (a, b) in back.positions.iter().zip(&mesh.positions) {
            prop_assert!((a - b).norm() <= 1e-12 * (1.0 + b.coords.norm()), "{a} vs {b} ({ext})");
        }
    }
}
