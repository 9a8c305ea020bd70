//! Each stage of the registration on its own (align, prepare the scan, start
//! shape, constraints, fit, measure), and the stages run by hand giving what
//! `register` gives.

mod common;

use common::{prior, template};

use morphface::TriMesh;
use morphface::model::prior::ShapePrior;
use morphface::register::align::align;
use morphface::register::clean::prepare_scan;
use morphface::register::constraints::Constraints;
use morphface::register::fit::{FitProblem, Smoothness, SystemPlan, fit};
use morphface::register::metrics::{MeasureInput, measure};
use morphface::register::start::start_shape;
use morphface::register::{RegisterError, RegistrationInput, RegistrationOptions, ScanLandmarks, Timings, register};
use morphface::rigid::Similarity;
use morphface::synth::{ScanSpec, SimulatedScan, Unit, simulate};
use nalgebra::{Point3, Rotation3, Vector3};
use std::sync::OnceLock;

/// A one-view scan in mm with exact landmarks.
fn scan() -> &'static SimulatedScan {
    static S: OnceLock<SimulatedScan> = OnceLock::new();
    S.get_or_init(|| {
        let model = common::ict_model();
        simulate(
            &model,
            &ScanSpec {
                identity: morphface::synth::seeded_identity(5, 100),
                resolution_mm: 1.5,
                rotation_deg: [5.0, 10.0, -3.0],
                translation_mm: [20.0, 10.0, 500.0],
                unit: Unit::Millimetres,
                landmark_noise_mm: 0.0,
                detail_mm: 1.0,
                seed: 5,
                ..Default::default()
            },
        )
    })
}

#[test]
fn align_recovers_a_known_similarity() {
    let t = template();
    let truth = Similarity {
        scale: 7.5,
        rotation: Rotation3::from_euler_angles(0.4, -1.1, 2.0),
        translation: Vector3::new(100.0, -50.0, 900.0),
    };
    let landmarks: Vec<Point3<f64>> = t
        .landmark_points(&t.mesh.positions)
        .iter()
        .map(|p| truth.apply(p))
        .collect();
    let a = align(t, &landmarks).unwrap();
    assert!(
        (a.transform.scale / truth.scale - 1.0).abs() < 1e-9,
        "{}",
        a.transform.scale
    );
    let worst = t
        .mesh
        .positions
        .iter()
        .zip(&a.mesh.positions)
        .map(|(p, q)| (truth.apply(p) - q).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "aligned template {worst} off the truth");
    assert!(a.inliers.iter().all(|&x| x));
    // The IOD is the landmarks', in the scan's units; the edge scales too.
    let iod_template = morphface::face::inter_ocular_distance(&t.landmark_points(&t.mesh.positions));
    assert!((a.iod / (iod_template * truth.scale) - 1.0).abs() < 1e-9);
    // Wrong counts and degenerate landmarks are named.
    assert!(matches!(
        align(t, &landmarks[..10]),
        Err(RegisterError::LandmarkCount { .. })
    ));
    let mut line = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); landmarks.len()];
    for (k, p) in line.iter_mut().take(5).enumerate() {
        *p = Point3::new(k as f64, 0.0, 0.0);
    }
    assert!(matches!(align(t, &line), Err(RegisterError::ScanLandmarks(_))));
}

#[test]
fn prepare_scan_drops_what_is_not_the_face_and_orients_the_rest() {
    let s = scan();
    let a = align(template(), &s.landmarks).unwrap();
    // A blob half a metre away, and the whole scan wound inside out.
    let mut dirty = s.scan.clone();
    let base = dirty.vertex_count() as u32;
    let far = Vector3::new(500.0, 0.0, 0.0);
    let blob: Vec<Point3<f64>> = (0..4).map(|k| s.scan.positions[k] + far).collect();
    dirty.positions.extend(blob);
    dirty.triangles.push([base, base + 1, base + 2]);
    dirty.triangles.push([base, base + 2, base + 3]);
    dirty.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    let options = RegistrationOptions {
        scan_resolution: None,
        ..Default::default()
    };
    let clean = prepare_scan(&s.scan, &a, &options).unwrap();
    let prepared = prepare_scan(&dirty, &a, &options).unwrap();
    assert_eq!(prepared.vertices_removed, clean.vertices_removed + 4);
    // The same face is left, turned back but for small patches the vote
    // cannot tell (they agree and disagree with the template alike).
    let (kept, kept_clean) = (prepared.surface.mesh(), clean.surface.mesh());
    assert!(kept.positions == kept_clean.positions, "other vertices kept");
    assert_eq!(kept.triangle_count(), kept_clean.triangle_count());
    let same = kept
        .triangles
        .iter()
        .zip(&kept_clean.triangles)
        .filter(|(a, b)| a == b)
        .count();
    assert!(
        same as f64 > 0.95 * kept.triangle_count() as f64,
        "{same} of {} triangles wound as in the clean scan",
        kept.triangle_count()
    );
    assert!(prepared.triangles_reoriented as f64 > 0.95 * kept.triangle_count() as f64);
    assert!(
        clean.triangles_reoriented < 10,
        "{} of a clean scan reoriented",
        clean.triangles_reoriented
    );
    // A scan nowhere near the aligned template has nothing left.
    let mut away = s.scan.clone();
    away.positions.iter_mut().for_each(|p| *p += far);
    assert!(matches!(
        prepare_scan(&away, &a, &options),
        Err(RegisterError::NoOverlap)
    ));
}

#[test]
fn the_prior_start_is_nearer_the_scan_than_the_aligned_template() {
    let s = scan();
    let a = align(template(), &s.landmarks).unwrap();
    let prepared = prepare_scan(&s.scan, &a, &RegistrationOptions::default()).unwrap();
    let plain = start_shape(template(), None, &a, &prepared.surface, &s.landmarks, 1.0).unwrap();
    assert_eq!(plain.positions, a.mesh.positions);
    assert_eq!(plain.landmark_trust, 1.0);
    let fitted = start_shape(template(), Some(prior()), &a, &prepared.surface, &s.landmarks, 1.0).unwrap();
    // The simulated landmarks are as good as the fit expects.
    assert_eq!(fitted.landmark_trust, 1.0);
    let (plain, fitted) = (plain.positions, fitted.positions);
    let error = |v: &[Point3<f64>]| {
        let e: Vec<f64> = (0..v.len())
            .filter(|&i| s.visible[i])
            .map(|i| (v[i] - s.truth[i]).norm())
            .collect();
        e.iter().sum::<f64>() / e.len() as f64
    };
    let (before, after) = (error(&plain), error(&fitted));
    assert!(after < 0.5 * before, "prior start {after:.2} mm against {before:.2} mm");
    // A prior of another topology is refused by name.
    let small = ShapePrior {
        mean: prior().mean[..100].to_vec(),
        ..prior().clone()
    };
    let e = start_shape(template(), Some(&small), &a, &prepared.surface, &s.landmarks, 1.0).unwrap_err();
    assert!(e.to_string().contains("the prior has 100 vertices"), "{e}");
}

#[test]
fn constraints_follow_the_start_shape_and_the_options() {
    let s = scan();
    let t = template();
    let a = align(t, &s.landmarks).unwrap();
    let options = RegistrationOptions::default();
    let c = Constraints::new(t, &a.mesh.positions, &s.landmarks, a.iod, &options, &options.with_prior);
    let (centre, normal) = c.neck_plane.expect("the neck plane is on with a prior");
    assert!((normal.norm() - 1.0).abs() < 1e-12);
    // The neck boundary lies near its plane (within a fraction of its spread).
    let spread = t
        .regions
        .neck_boundary
        .iter()
        .map(|&v| (a.mesh.positions[v as usize] - centre).norm())
        .fold(0.0, f64::max);
    let off = t
        .regions
        .neck_boundary
        .iter()
        .map(|&v| (a.mesh.positions[v as usize] - centre).dot(&normal).abs())
        .fold(0.0, f64::max);
    assert!(off < 0.2 * spread, "{off} off a plane of radius {spread}");
    assert_eq!(c.back.iter().filter(|&&b| b).count(), t.regions.back.len());
    // Off by default, off with a closed mouth; the plain schedule has no neck plane.
    assert!(c.mouth_curve.is_none());
    let plain = Constraints::new(
        t,
        &a.mesh.positions,
        &s.landmarks,
        a.iod,
        &options,
        &options.without_prior,
    );
    assert!(plain.neck_plane.is_none());
    let no_shell = RegistrationOptions {
        back_shell: false,
        ..Default::default()
    };
    let c = Constraints::new(
        t,
        &a.mesh.positions,
        &s.landmarks,
        a.iod,
        &no_shell,
        &no_shell.with_prior,
    );
    assert!(c.back.iter().all(|&b| !b));
}

/// The stages called one by one give `register`'s mesh to the bit, and its
/// progress runs from above 0 to 1 and can cancel.
#[test]
fn the_stages_by_hand_are_the_registration() {
    let s = scan();
    let t = template();
    let options = RegistrationOptions::default();
    let a = align(t, &s.landmarks).unwrap();
    let prepared = prepare_scan(&s.scan, &a, &options).unwrap();
    let start = start_shape(t, Some(prior()), &a, &prepared.surface, &s.landmarks, 1.0).unwrap();
    let (start, landmark_trust) = (start.positions, start.landmark_trust);
    let mesh = TriMesh::new(start.clone(), a.mesh.triangles.clone());
    let schedule = &options.with_prior;
    let constraints = Constraints::new(t, &start, &s.landmarks, a.iod, &options, schedule);
    let problem = FitProblem {
        template: t,
        scan: &prepared.surface,
        scan_landmarks: &s.landmarks,
        inliers: &a.inliers,
        start: &start,
        landmark_trust,
        edge: a.edge,
        constraints: &constraints,
        options: &options,
        schedule,
    };
    // The system analysed on the aligned template's topology before the
    // start shape existed: its pattern is the start shape's, so the fit
    // refactorises it instead of analysing again.
    let plan = SystemPlan::new(&a.mesh).unwrap();
    let smoothness = Smoothness::new(&plan.gram, &mesh).unwrap();
    let mut analysed = plan.solver.expect("the template's system is analysed");
    let dim = smoothness.dtd.rows();
    analysed
        .refactorise(&(&smoothness.dtd + &sprs::CsMat::<f64>::eye(dim)))
        .expect("the start shape's system has the analysed pattern");
    let mut iterations = 0;
    let fitted = fit(
        &problem,
        &mesh,
        &smoothness,
        Some(analysed),
        &mut Timings::default(),
        &mut || {
            iterations += 1;
            Ok(())
        },
    )
    .unwrap();
    assert_eq!(iterations, fitted.log.len());
    let result = TriMesh::new(fitted.positions, mesh.triangles.clone());
    let measured = measure(
        &MeasureInput {
            template: t,
            scan: &prepared.surface,
            scan_landmarks: &s.landmarks,
            rest: &a.mesh.positions,
            previous: fitted.correspondences.as_deref(),
            edge: a.edge,
            iod: a.iod,
            options: &options,
        },
        &result,
    );

    let mut fractions = Vec::new();
    let mut record = |f: f64| {
        fractions.push(f);
        true
    };
    let input = RegistrationInput::new(t, &s.scan, ScanLandmarks::Given(&s.landmarks))
        .with_prior(Some(prior()))
        .with_progress(&mut record);
    let r = register(input).unwrap();
    assert_eq!(r.mesh.positions, result.positions, "register differs from its stages");
    assert_eq!(r.corresponded, measured.corresponded);
    assert_eq!(r.metrics.flipped_triangles, measured.metrics.flipped_triangles);
    assert!(r.detection.is_none());
    assert_eq!(r.landmarks, s.landmarks);
    assert!(
        fractions.windows(2).all(|w| w[0] < w[1]) && fractions[0] > 0.0,
        "{fractions:?}"
    );
    assert!(*fractions.last().unwrap() <= 1.0);

    // Cancelling at the third step stops with Cancelled.
    let mut calls = 0;
    let mut cancel = |_: f64| {
        calls += 1;
        calls < 3
    };
    let input = RegistrationInput::new(t, &s.scan, ScanLandmarks::Given(&s.landmarks))
        .with_prior(Some(prior()))
        .with_progress(&mut cancel);
    assert!(matches!(register(input), Err(RegisterError::Cancelled)));
    assert_eq!(calls, 3);
}
