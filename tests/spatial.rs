//! Correspondence search and alignment on the real data.

mod common;

use morphface::io::landmarks::{read_landmarks, read_vertex_indices};
use morphface::io::read_mesh;
use morphface::mesh::geometry::{NormalWeighting, mean_edge_length, vertex_normals};
use morphface::mesh::topology::Edges;
use morphface::rigid::{Similarity, align_landmarks_robust, rotation_angle_deg};
use morphface::spatial::SurfaceIndex;
use morphface::spatial::correspondence::{CorrespondenceRules, Status, Target, find};
use nalgebra::{Point3, Rotation3, Vector3};
use std::path::PathBuf;

fn template() -> (morphface::TriMesh, Vec<u32>) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/template");
    (
        read_mesh(root.join("ict_neutral.ply")).unwrap(),
        read_vertex_indices(root.join("ict_neutral_landmarks.txt")).unwrap(),
    )
}

/// The template aligned onto a real scan from its landmarks (51 of them for
/// the FLAME scan: iBUG 17-67), across units (cm onto mm and m).
#[test]
fn template_aligns_onto_real_scans_from_landmarks() {
    let (t, lm) = template();
    let cases = [
        (
            "scans/james/james.obj",
            "scans/james/james_landmarks_ibug68.txt",
            0usize,
            10.0,
        ),
        (
            "scans/flame-demo/scan.ply",
            "scans/flame-demo/scan_landmarks_ibug51.txt",
            17,
            0.01,
        ),
    ];
    for (scan_path, lm_path, first, cm_to_scan) in cases {
        let scan = read_mesh(common::bundled_data_dir().join(scan_path)).unwrap();
        let scan_lm = read_landmarks(common::bundled_data_dir().join(lm_path)).unwrap();
        let src: Vec<Point3<f64>> = (0..scan_lm.points.len())
            .map(|i| t.positions[lm[first + i] as usize])
            .collect();
        let a = align_landmarks_robust(&src, &scan_lm.points, true).unwrap();
        // The unit change is found from the landmarks (faces differ by some percent).
        let ratio = a.transform.scale / cm_to_scan;
        assert!((0.8..1.25).contains(&ratio), "{scan_path}: scale {}", a.transform.scale);
        // Aligned template vertices land near the scan: median distance a few mm.
        let index = SurfaceIndex::new(&scan).unwrap();
        let moved: Vec<Point3<f64>> = t.positions.iter().map(|p| a.transform.apply(p)).collect();
        let mut d: Vec<f64> = index
            .closest_points(&moved, f64::INFINITY)
            .iter()
            .map(|h| h.unwrap().distance)
            .collect();
        d.sort_by(|x, y| x.total_cmp(y));
        let median_mm = d[d.len() / 2] / cm_to_scan * 10.0;
        println!(
            "{scan_path}: scale {:.5}, {} landmark inliers, median template-scan distance {median_mm:.2} mm",
            a.transform.scale,
            a.inliers.iter().filter(|x| **x).count()
        );
        assert!(median_mm < 6.0, "{scan_path}: {median_mm} mm");
        // Correspondences: the default rules accept most of the face.
        let mut aligned = t.clone();
        aligned.positions = moved;
        let normals = vertex_normals(&aligned, NormalWeighting::Angle);
        let edge = mean_edge_length(&aligned, &Edges::new(&aligned));
        let (c, report) = find(
            &aligned.positions,
            &normals,
            &Target::Surface(&index),
            &CorrespondenceRules::default(),
            edge,
            None,
        );
        println!("  correspondences: {report:?}");
        assert!(report.accepted > t.vertex_count() / 3, "{report:?}");
        assert!(
            c.iter()
                .filter(|c| c.status == Status::Accepted)
                .all(|c| c.weight == 1.0 && c.distance <= 10.0 * edge)
        );
    }
}

/// 68 landmarks with 2 of them 5 cm off still give the pose (rotation error
/// under 1 degree), on the real landmark set of the James scan (mm).
#[test]
fn two_wrong_landmarks_of_68_do_not_ruin_the_pose() {
    let lm = read_landmarks(common::bundled_data_dir().join("scans/james/james_landmarks_ibug68.txt")).unwrap();
    let truth = Similarity {
        scale: 1.0,
        rotation: Rotation3::from_euler_angles(0.5, -0.2, 1.2),
        translation: Vector3::new(40.0, -12.0, 300.0),
    };
    for (a, b) in [(8, 30), (36, 45), (0, 16), (48, 54)] {
        let mut dst: Vec<Point3<f64>> = lm.points.iter().map(|p| truth.apply(p)).collect();
        dst[a].x += 50.0;
        dst[b].y -= 50.0;
        let r = align_landmarks_robust(&lm.points, &dst, true).unwrap();
        let err = rotation_angle_deg(&(r.transform.rotation * truth.rotation.inverse()));
        assert!(err < 1.0, "landmarks {a}, {b}: {err} degrees");
        assert!(!r.inliers[a] && !r.inliers[b]);
        let plain = morphface::rigid::umeyama(&lm.points, &dst, None, true).unwrap();
        println!(
            "wrong {a}, {b}: robust {err:.2e} deg, plain Umeyama {:.3} deg",
            rotation_angle_deg(&(plain.rotation * truth.rotation.inverse()))
        );
    }
}

#[test]
fn closest_command_writes_points_distances_and_faces() {
    let dir = tempfile::tempdir().unwrap();
    let scan = common::bundled_data_dir().join("scans/nricp/faceTarget.ply");
    let mesh = read_mesh(&scan).unwrap();
    let points = dir.path().join("q.txt");
    let q: Vec<Point3<f64>> = mesh
        .positions
        .iter()
        .step_by(50)
        .map(|p| p + Vector3::new(0.001, -0.002, 0.003))
        .collect();
    let mut text: String = q.iter().map(|p| format!("{} {} {}\n", p.x, p.y, p.z)).collect();
    text.push_str("nan nan nan\n");
    std::fs::write(&points, text).unwrap();
    let out = dir.path().join("c.txt");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_morphface"))
        .args([
            "closest",
            "--mesh",
            scan.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let index = SurfaceIndex::new(&mesh).unwrap();
    let lines: Vec<String> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(lines.len(), q.len() + 1);
    for (p, line) in q.iter().zip(&lines) {
        let w: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        let h = index.closest_point(p).unwrap();
        assert_eq!(w, vec![h.point.x, h.point.y, h.point.z, h.distance, h.triangle as f64]);
    }
    assert_eq!(lines.last().unwrap(), "nan nan nan nan -1");
}

/// A search seeded with a nearby triangle (the previous iteration's answer)
/// returns exactly what the unseeded search returns, on a real scan, with
/// good, poor and out-of-range hints and with a distance limit.
#[test]
fn hinted_closest_points_equal_unhinted_ones() {
    let scan = read_mesh(common::bundled_data_dir().join("scans/flame-demo/scan.ply")).unwrap();
    let index = SurfaceIndex::new(&scan).unwrap();
    let bbox_diag = {
        let (lo, hi) = scan.positions.iter().fold(
            (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
        );
        (hi - lo).norm()
    };
    let t = scan.triangle_count() as u32;
    let mut checked = 0;
    for (k, p) in scan.positions.iter().enumerate().step_by(97) {
        // Off the surface by up to 3% of the size, in a direction varying with k.
        let off = Vector3::new(
            (k as f64 * 0.37).sin(),
            (k as f64 * 0.71).cos(),
            (k as f64 * 0.13).sin(),
        );
        let q = p + off * 0.03 * bbox_diag;
        for limit in [f64::INFINITY, 0.01 * bbox_diag] {
            let plain = index.closest_point_within(&q, limit);
            for hint in [plain.map_or(0, |h| h.triangle), (k as u32 * 7919) % t, u32::MAX] {
                let hinted = index.closest_point_hinted(&q, limit, hint);
                match (plain, hinted) {
                    (None, None) => {}
                    (Some(a), Some(b)) => {
                        assert!((a.distance - b.distance).abs() <= 1e-12 * bbox_diag, "{a:?} vs {b:?}");
                        assert!((a.point - b.point).norm() <= 1e-9 * bbox_diag);
                    }
                    other => panic!("hint {hint} changed the answer: {other:?}"),
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 1000);
}
