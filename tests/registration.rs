//! Registration on simulated scans with known ground truth, and on the real scans.

mod common;

use morphface::model::ict::{Expression, IctModel};
use morphface::model::prior::ShapePrior;
use morphface::register::{Method, RegistrationInput, RegistrationOptions, ScanLandmarks, Template, register};
use morphface::synth::{Occluder, ScanSpec, Unit, simulate};
use nalgebra::Point3;

fn identity(seed: u64, k: usize) -> Vec<f64> {
    morphface::synth::seeded_identity(seed, k)
}

struct Case {
    name: &'static str,
    spec: ScanSpec,
}

fn suite() -> Vec<Case> {
    let base = |seed: u64| ScanSpec {
        identity: identity(seed, 100),
        rotation_deg: [6.0, -10.0, 4.0],
        translation_mm: [15.0, -25.0, 500.0],
        landmark_noise_mm: 2.0,
        // Personal detail the prior cannot reproduce, as on real faces.
        detail_mm: 1.5,
        seed,
        ..Default::default()
    };
    // Two views at 0.7 mm give 130k-150k-vertex scans, one view 50k-60k.
    let two_views = vec![-35.0, 35.0];
    vec![
        Case {
            name: "neutral-1view-mm",
            spec: base(1),
        },
        Case {
            name: "happy-2view-m",
            spec: ScanSpec {
                expression: Expression::Happy,
                views_deg: two_views.clone(),
                resolution_mm: 0.7,
                unit: Unit::Metres,
                ..base(2)
            },
        },
        Case {
            name: "surprise-1view-cm",
            spec: ScanSpec {
                expression: Expression::Surprise,
                unit: Unit::Centimetres,
                ..base(3)
            },
        },
        Case {
            name: "anger-hand-outliers",
            spec: ScanSpec {
                expression: Expression::Anger,
                occluders: vec![Occluder::Hand],
                outlier_fraction: 0.02,
                ..base(4)
            },
        },
        Case {
            name: "fear-glasses-hair",
            spec: ScanSpec {
                expression: Expression::Fear,
                occluders: vec![Occluder::Glasses, Occluder::Hair],
                landmark_noise_mm: 4.0,
                ..base(5)
            },
        },
        Case {
            name: "sad-eyesphere-crop",
            spec: ScanSpec {
                expression: Expression::Sad,
                occluders: vec![Occluder::EyeSphere],
                crop_radius_mm: Some(85.0),
                ..base(6)
            },
        },
        Case {
            name: "disgust-2view-noisy",
            spec: ScanSpec {
                expression: Expression::Disgust,
                views_deg: two_views.clone(),
                resolution_mm: 0.7,
                noise_mm: 0.4,
                landmark_noise_mm: 3.0,
                ..base(7)
            },
        },
        Case {
            name: "neutral-2view-mm",
            spec: ScanSpec {
                views_deg: two_views.clone(),
                resolution_mm: 0.7,
                landmark_noise_mm: 1.5,
                ..base(8)
            },
        },
    ]
}

#[test]
fn simulated_suite_accuracy() {
    // Folds: the prior's personal-detail bumps turn a few slivers over at
    // creases (at most 19 visible triangles beyond the aligned template's
    // when this was written, in about 12,000).
    run_suite(RegistrationOptions::default(), 1.3, 0.003);
}

/// Amberg's NICP on the same suite, from the same prior start.
#[test]
fn simulated_suite_accuracy_nicp() {
    // Per-vertex affine maps fold more easily than deformation gradients do.
    run_suite(
        RegistrationOptions {
            method: Method::Nicp,
            ..Default::default()
        },
        1.3,
        0.01,
    );
}

/// Triangles of `mesh` turned over against `rest` (same topology).
fn folds(mesh: &[Point3<f64>], rest: &[Point3<f64>], triangles: &[[u32; 3]]) -> usize {
    let normal = |p: &[Point3<f64>], t: &[u32; 3]| {
        (p[t[1] as usize] - p[t[0] as usize]).cross(&(p[t[2] as usize] - p[t[0] as usize]))
    };
    triangles
        .iter()
        .filter(|t| normal(mesh, t).dot(&normal(rest, t)) <= 0.0)
        .count()
}

fn run_suite(options: RegistrationOptions, limit_mm: f64, max_flipped_fraction: f64) {
    let model = common::ict_model();
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let use_prior = true;
    let mut total = 0.0;
    let mut worst: f64 = 0.0;
    for case in suite() {
        let s = simulate(&model, &case.spec);
        let input = RegistrationInput::new(&template, &s.scan, ScanLandmarks::Given(&s.landmarks))
            .with_prior(use_prior.then_some(&prior))
            .with_options(options.clone());
        let r = register(input).unwrap();
        let per_mm = case.spec.unit.per_mm();
        let errs: Vec<f64> = (0..s.truth.len())
            .filter(|&i| s.visible[i])
            .map(|i| (r.mesh.positions[i] - s.truth[i]).norm() / per_mm)
            .collect();
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let rigid: Vec<Point3<f64>> = template.mesh.positions.iter().map(|p| r.alignment.apply(p)).collect();
        let rigid_err = (0..s.truth.len())
            .filter(|&i| s.visible[i])
            .map(|i| (rigid[i] - s.truth[i]).norm() / per_mm)
            .sum::<f64>()
            / errs.len() as f64;
        println!(
            "{:<22} scan {:>6} v | visible error {:.3} mm ({:.2} % IOD), landmark-only similarity {:.2} mm | p2s median {:.3} mm | {} corresponded | {:.2} s (prior {:.2}, corr {:.2}, fact {:.2}, solve {:.2}) | {} flipped | {} reoriented",
            case.name,
            s.scan.vertex_count(),
            mean,
            100.0 * mean * per_mm / s.iod,
            rigid_err,
            r.metrics.point_to_surface_median / per_mm,
            r.metrics.corresponded,
            r.timings.total,
            r.timings.prior,
            r.timings.correspondences,
            r.timings.factorisation,
            r.timings.solves,
            r.metrics.flipped_triangles,
            r.scan_triangles_reoriented
        );
        total += mean;
        worst = worst.max(mean);
        assert!(
            mean < 0.6 * rigid_err,
            "{}: {mean:.3} mm is not well below the similarity's {rigid_err:.3} mm",
            case.name
        );
        assert!(mean < 3.5, "{}: {mean:.3} mm", case.name);
        assert!(r.mesh.positions.iter().all(|p| p.iter().all(|x| x.is_finite())));
        // Fold-overs where the scanner saw the face: no more triangles turned
        // over against the truth than the landmark-aligned template has
        // (the truth's own personal detail folds small triangles at creases,
        // which no smooth registration reproduces).
        let seen: Vec<[u32; 3]> = template
            .mesh
            .triangles
            .iter()
            .filter(|t| t.iter().all(|&v| s.visible[v as usize]))
            .copied()
            .collect();
        let (ours, baseline) = (
            folds(&r.mesh.positions, &s.truth, &seen),
            folds(&rigid, &s.truth, &seen),
        );
        println!("  visible triangles flipped against the truth: {ours} (aligned template: {baseline})");
        assert!(
            ours as f64 <= baseline as f64 + max_flipped_fraction * seen.len() as f64,
            "{}: {ours} visible triangles flipped against the truth, the aligned template {baseline}",
            case.name
        );
    }
    let n = suite().len() as f64;
    println!("suite mean {:.3} mm, worst case {:.3} mm", total / n, worst);
    // Identities at the ICT model's natural spread (all 100 modes N(0, 1))
    // with 1.5 mm of out-of-model detail: 1.16-1.18 mm for both methods
    // when this was written.
    assert!(
        total / n < limit_mm,
        "{:?}: mean visible error {:.3} mm",
        options.method,
        total / n
    );
}

/// The template registered onto the real scans with their landmarks: the
/// paper's two metrics, in % of the inter-ocular distance.
#[test]
fn real_scans_register_with_small_surface_error() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let cases = [
        ("scans/james/james.obj", "scans/james/james_landmarks_ibug68.txt"),
        (
            "scans/flame-demo/scan.ply",
            "scans/flame-demo/scan_landmarks_ibug51.txt",
        ),
    ];
    for (scan_path, lm_path) in cases {
        let mut scan = morphface::io::read_mesh(common::bundled_data_dir().join(scan_path)).unwrap();
        morphface::mesh::repair::repair(&mut scan, &Default::default()).unwrap();
        let lm = morphface::io::landmarks::read_landmarks(common::bundled_data_dir().join(lm_path))
            .unwrap()
            .points;
        // 51 points are iBUG 17-67.
        let mut full = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); 68 - lm.len()];
        full.extend(lm);
        let input = RegistrationInput::new(&template, &scan, ScanLandmarks::Given(&full)).with_prior(Some(&prior));
        let r = register(input).unwrap();
        let m = &r.metrics;
        println!(
            "{scan_path}: feature-point error {:.2} % IOD, point-to-surface mean {:.2} % IOD (median {:.4} scan units), {} corresponded, {:.2} s",
            m.feature_point_error_percent_iod,
            m.point_to_surface_percent_iod,
            m.point_to_surface_median,
            m.corresponded,
            r.timings.total
        );
        assert!(m.point_to_surface_percent_iod < 1.5, "{scan_path}");
        assert!(m.feature_point_error_percent_iod < 10.0, "{scan_path}");
        assert!(m.corresponded > template.mesh.vertex_count() / 2, "{scan_path}");
    }
}

/// A scan's vertices alone (a point cloud, as PCL pipelines hold scans),
/// triangulated by `mesh::cloud`, register about as well as the scanner's
/// mesh: one view, two views in metres, a hand with outliers. Faces from the
/// bundled model, so that this runs on every clone.
#[test]
fn point_clouds_register_like_meshes() {
    use morphface::mesh::cloud::{CloudOptions, PointCloud, triangulate};
    use morphface::mesh::repair::{RepairOptions, repair};
    let model = IctModel::built_in().unwrap();
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let (mut mesh_total, mut cloud_total) = (0.0, 0.0);
    let cases: Vec<Case> = suite()
        .into_iter()
        .filter(|c| ["neutral-1view-mm", "happy-2view-m", "anger-hand-outliers"].contains(&c.name))
        .collect();
    for case in &cases {
        let s = simulate(&model, &case.spec);
        let cloud = PointCloud::new(s.scan.positions.clone());
        let (mut from_cloud, report) = triangulate(&cloud, &CloudOptions::default()).unwrap();
        repair(&mut from_cloud, &RepairOptions::default()).unwrap();
        let error = |scan: &morphface::TriMesh| {
            let input =
                RegistrationInput::new(&template, scan, ScanLandmarks::Given(&s.landmarks)).with_prior(Some(&prior));
            let r = register(input).unwrap();
            let per_mm = case.spec.unit.per_mm();
            let errs: Vec<f64> = (0..s.truth.len())
                .filter(|&i| s.visible[i])
                .map(|i| (r.mesh.positions[i] - s.truth[i]).norm() / per_mm)
                .collect();
            errs.iter().sum::<f64>() / errs.len() as f64
        };
        let (m, c) = (error(&s.scan), error(&from_cloud));
        println!(
            "{:<22} mesh {m:.3} mm, point cloud {c:.3} mm ({} of {} points in {} triangles, the scanner's mesh {})",
            case.name,
            report.points_used,
            report.points,
            report.triangles,
            s.scan.triangle_count()
        );
        assert!(report.points_used as f64 > 0.97 * report.points as f64, "{report:?}");
        assert!(
            c < 1.25 * m + 0.05,
            "{}: cloud {c:.3} mm against the mesh's {m:.3}",
            case.name
        );
        mesh_total += m;
        cloud_total += c;
    }
    println!(
        "mean: mesh {:.3} mm, point cloud {:.3} mm",
        mesh_total / 3.0,
        cloud_total / 3.0
    );
    assert!(
        cloud_total <= 1.1 * mesh_total,
        "{cloud_total:.3} against {mesh_total:.3}"
    );
}
