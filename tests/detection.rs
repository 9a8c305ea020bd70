//! Registration without landmarks: the face, its units and pose found in
//! simulated scans in any orientation, and scans without one face refused.

mod common;

use morphface::TriMesh;
use morphface::model::ict::Expression;
use morphface::model::prior::ShapePrior;
use morphface::register::detect::{DetectionOptions, detect_landmarks};
use morphface::register::{RegisterError, RegistrationInput, RegistrationOptions, ScanLandmarks, Template, register};
use morphface::synth::{Occluder, ScanSpec, SimulatedScan, Unit, simulate};
use nalgebra::{Point3, Vector3};

fn scan(seed: u64, rotation_deg: [f64; 3], unit: Unit, expression: Expression) -> SimulatedScan {
    scan_with(seed, rotation_deg, unit, expression, Vec::new())
}

fn scan_with(
    seed: u64,
    rotation_deg: [f64; 3],
    unit: Unit,
    expression: Expression,
    occluders: Vec<Occluder>,
) -> SimulatedScan {
    let model = common::ict_model();
    simulate(
        &model,
        &ScanSpec {
            identity: morphface::synth::seeded_identity(seed, 100),
            expression,
            rotation_deg,
            translation_mm: [40.0, -120.0, 700.0],
            unit,
            views_deg: vec![-35.0, 35.0],
            detail_mm: 1.5,
            occluders,
            seed,
            ..Default::default()
        },
    )
}

/// Mean distance (scan units) of the detected face's vertices from the
/// truth, over the vertices the scanner saw.
fn detected_face_error(template: &Template, prior: &ShapePrior, s: &SimulatedScan, options: &DetectionOptions) -> f64 {
    let d = detect_landmarks(template, Some(prior), &s.scan, options).unwrap();
    let e: Vec<f64> = (0..s.truth.len())
        .filter(|&i| s.visible[i])
        .map(|i| (d.face[i] - s.truth[i]).norm())
        .collect();
    e.iter().sum::<f64>() / e.len() as f64
}

/// Far from upright, in three units: the detected landmarks lie near the
/// true landmark vertices, and the registration from them is about as good
/// as the one from annotated landmarks.
#[test]
fn detects_and_registers_faces_in_any_pose() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    for (seed, rotation, unit, expression) in [
        (11, [150.0, 30.0, -60.0], Unit::Millimetres, Expression::Happy),
        (12, [-80.0, 0.0, 120.0], Unit::Metres, Expression::Neutral),
        (13, [20.0, 170.0, 10.0], Unit::Centimetres, Expression::Surprise),
    ] {
        let s = scan(seed, rotation, unit, expression);
        let per_mm = unit.per_mm();
        let d = detect_landmarks(&template, Some(&prior), &s.scan, &DetectionOptions::default()).unwrap();
        let errors: Vec<f64> = template
            .landmarks
            .iter()
            .zip(&d.landmarks)
            .filter(|(_, p)| p.x.is_finite())
            .map(|(&v, p)| (p - s.truth[v as usize]).norm() / per_mm)
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        println!(
            "seed {seed}: {} landmarks shown, mean error {mean:.2} mm, score {:.2} (runner-up {:.2}), scale {:.4} (guess {:.4}), {:.2} s",
            errors.len(),
            d.score,
            d.runner_up_score,
            d.scale,
            d.scale_guess,
            d.seconds
        );
        assert!(errors.len() >= 30, "seed {seed}: only {} landmarks shown", errors.len());
        assert!(mean < 4.0, "seed {seed}: detected landmarks {mean:.2} mm off");
        // Scan units per template centimetre.
        let true_scale = 10.0 * per_mm;
        assert!(
            (d.scale / true_scale - 1.0).abs() < 0.25,
            "seed {seed}: scale {} for {true_scale}",
            d.scale
        );
        assert!(d.confidence.iter().all(|c| (0.0..=1.0).contains(c)));

        let options = RegistrationOptions::default();
        let visible_error = |mesh: &TriMesh| {
            let e: Vec<f64> = (0..s.truth.len())
                .filter(|&i| s.visible[i])
                .map(|i| (mesh.positions[i] - s.truth[i]).norm() / per_mm)
                .collect();
            e.iter().sum::<f64>() / e.len() as f64
        };
        let detection = DetectionOptions::default();
        let free = RegistrationInput::new(&template, &s.scan, ScanLandmarks::Detected(&detection))
            .with_prior(Some(&prior))
            .with_options(options.clone());
        let free = register(free).unwrap();
        // The registration detects as detect_landmarks does.
        let found = free.detection.as_ref().expect("detected");
        assert_eq!(found.fitted_landmarks, d.fitted_landmarks, "seed {seed}");
        assert_eq!(free.landmarks, d.fitted_landmarks, "seed {seed}");
        let given = RegistrationInput::new(&template, &s.scan, ScanLandmarks::Given(&s.landmarks))
            .with_prior(Some(&prior))
            .with_options(options);
        let given = register(given).unwrap();
        let (free, given) = (visible_error(&free.mesh), visible_error(&given.mesh));
        println!("seed {seed}: visible error {free:.3} mm without landmarks, {given:.3} mm with");
        // Without landmarks nothing holds the face's parts in place along the
        // surface but the prior: worse, but far from a wrong pose's centimetres.
        assert!(
            free < 2.5 && free < 2.5 * given,
            "seed {seed}: {free:.3} against {given:.3} mm"
        );
    }
}

/// Something that is not one face is refused, not registered confidently wrong.
#[test]
fn scans_without_one_face_are_refused() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let options = DetectionOptions::default();
    // A gently curved sheet of head size, in mm.
    let k = 80;
    let positions: Vec<Point3<f64>> = (0..k * k)
        .map(|i| {
            let (x, y) = ((i % k) as f64 * 3.0, (i / k) as f64 * 3.0);
            Point3::new(x, y, 0.002 * (x - 120.0).powi(2))
        })
        .collect();
    let triangles: Vec<[u32; 3]> = (0..(k - 1) * (k - 1))
        .flat_map(|c| {
            let (i, j) = ((c % (k - 1)) as u32, (c / (k - 1)) as u32);
            let v = |a: u32, b: u32| b * k as u32 + a;
            [
                [v(i, j), v(i + 1, j), v(i + 1, j + 1)],
                [v(i, j), v(i + 1, j + 1), v(i, j + 1)],
            ]
        })
        .collect();
    let sheet = TriMesh::new(positions, triangles);
    let e = detect_landmarks(&template, Some(&prior), &sheet, &options).unwrap_err();
    assert!(
        matches!(e, RegisterError::NoFace { .. } | RegisterError::SeveralFaces { .. }),
        "{e}"
    );
    // The same face twice, side by side.
    let s = scan(14, [0.0, 20.0, 0.0], Unit::Millimetres, Expression::Neutral);
    let n = s.scan.vertex_count() as u32;
    let mut positions = s.scan.positions.clone();
    positions.extend(s.scan.positions.iter().map(|p| p + Vector3::new(400.0, 0.0, 0.0)));
    let mut triangles = s.scan.triangles.clone();
    triangles.extend(s.scan.triangles.iter().map(|t| t.map(|v| v + n)));
    let two = TriMesh::new(positions, triangles);
    let e = detect_landmarks(&template, Some(&prior), &two, &options).unwrap_err();
    assert!(matches!(e, RegisterError::SeveralFaces { .. }), "{e}");
    assert!(e.to_string().contains("two places"), "{e}");
    // Options out of range are named.
    let bad = DetectionOptions {
        min_score: f64::NAN,
        ..Default::default()
    };
    let e = detect_landmarks(&template, Some(&prior), &s.scan, &bad).unwrap_err();
    assert!(e.to_string().contains("min_score"), "{e}");
    let bad = DetectionOptions {
        tolerance_iod: -0.1,
        ..Default::default()
    };
    let e = detect_landmarks(&template, Some(&prior), &s.scan, &bad).unwrap_err();
    assert!(e.to_string().contains("tolerance_iod"), "{e}");
    let bad = DetectionOptions {
        prior_fit: morphface::model::prior::PriorFitOptions {
            point_weight: -1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let e = detect_landmarks(&template, Some(&prior), &s.scan, &bad).unwrap_err();
    assert!(e.to_string().contains("point_weight"), "{e}");
}

/// A scan that shows the head but not its face (everything within 1.3
/// IODs of the nose tip cut away) has a pose the search can only guess:
/// the detection says so (`uncertain`, confidences scaled down by the face
/// coverage), where the whole scan is certain.
#[test]
fn a_scan_without_the_face_is_uncertain() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let s = scan(21, [10.0, 30.0, 0.0], Unit::Millimetres, Expression::Neutral);
    let nose = s.truth[template.landmarks[30] as usize];
    let away = |v: &u32| (s.scan.positions[*v as usize] - nose).norm() > 1.3 * s.iod;
    let headless = TriMesh::new(
        s.scan.positions.clone(),
        s.scan
            .triangles
            .iter()
            .filter(|t| t.iter().all(away))
            .copied()
            .collect(),
    );
    let mut coverage = Vec::new();
    for (what, mesh, uncertain) in [("whole", &s.scan, false), ("without the face", &headless, true)] {
        let d = detect_landmarks(&template, Some(&prior), mesh, &DetectionOptions::default()).unwrap();
        println!("{what}: face coverage {:.3}, score {:.2}", d.face_coverage, d.score);
        assert_eq!(d.uncertain, uncertain, "{what}: face coverage {:.3}", d.face_coverage);
        assert!(d.confidence.iter().all(|&c| c <= d.score * d.face_coverage + 1e-12));
        coverage.push(d.face_coverage);
    }
    assert!(coverage[0] > 0.6 && coverage[1] < 0.1, "face coverage {coverage:?}");
}

/// The expression weights follow their own prior schedule when one is
/// given: held at neutral by a strong one, a surprised face's open mouth
/// and raised brows are not fitted, and the detected face is farther from
/// the truth than with the default schedule.
#[test]
fn the_expression_follows_its_own_prior_schedule() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let s = scan(31, [10.0, -20.0, 5.0], Unit::Millimetres, Expression::Surprise);
    let face_error = |options: &DetectionOptions| detected_face_error(&template, &prior, &s, options);
    let default = DetectionOptions::default();
    let mut neutral = default.clone();
    neutral.prior_fit.expression_noise_iod = Some([1.0, 1.0]);
    let (free, held) = (face_error(&default), face_error(&neutral));
    println!("detected face: {free:.3} mm with the default schedule, {held:.3} mm with the expression held");
    assert!(free < 0.8 * held, "{free:.3} against {held:.3} mm");
}

/// Hair lies in front of the skin, never behind it: the detection's fit
/// lets scan points in front of the face go sooner than those behind it,
/// and a face under a fringe is found closer than with symmetric weights.
#[test]
fn the_fit_lets_hair_in_front_of_the_face_go() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let s = scan_with(
        41,
        [-30.0, 60.0, 100.0],
        Unit::Millimetres,
        Expression::Neutral,
        vec![Occluder::Hair],
    );
    let face_error = |options: &DetectionOptions| detected_face_error(&template, &prior, &s, options);
    let default = DetectionOptions::default();
    let mut symmetric = default.clone();
    symmetric.prior_fit.front_robust_factor = 1.0;
    let (one_sided, both) = (face_error(&default), face_error(&symmetric));
    println!("detected face under hair: {one_sided:.3} mm one-sided, {both:.3} mm symmetric");
    assert!(one_sided < 0.9 * both, "{one_sided:.3} against {both:.3} mm");
}

/// An open mouth shows as a gap in the scan between the lips: the
/// detection reads its rims (and says so) and keeps the inner lips within
/// reach of them. Where the fit finds the lips anyway, as on these open
/// mouths in several poses, the rims leave them where they are: the
/// detected inner lips are no farther from the truth than without them.
/// (`register::lips`' unit tests check the rims themselves and that a
/// scan without an opening has none.)
#[test]
fn an_open_mouth_bounds_the_inner_lips() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let with = DetectionOptions::default();
    let without = DetectionOptions {
        lips_from_mouth_opening: false,
        ..with.clone()
    };
    let inner_lip_error = |s: &SimulatedScan, options: &DetectionOptions| {
        let d = detect_landmarks(&template, Some(&prior), &s.scan, options).unwrap();
        let e = (60..68)
            .map(|l| (d.fitted_landmarks[l] - s.truth[template.landmarks[l] as usize]).norm())
            .sum::<f64>()
            / 8.0;
        (e, d.lips_from_mouth_opening)
    };
    let (mut sum_with, mut sum_without) = (0.0, 0.0);
    for (seed, rotation, expression) in [
        (51, [5.0, 10.0, 0.0], Expression::Surprise),
        (52, [-10.0, -25.0, 5.0], Expression::Fear),
        (53, [150.0, 20.0, 30.0], Expression::Surprise),
    ] {
        let s = scan(seed, rotation, Unit::Millimetres, expression);
        let (e_with, read) = inner_lip_error(&s, &with);
        let (e_without, _) = inner_lip_error(&s, &without);
        println!("seed {seed}: inner lips {e_with:.2} mm with the rims, {e_without:.2} without");
        assert!(read, "seed {seed}: the open mouth's rims were not read");
        sum_with += e_with;
        sum_without += e_without;
    }
    assert!(
        sum_with <= 1.05 * sum_without,
        "{sum_with:.2} against {sum_without:.2} mm"
    );
}

/// A prior fit started a few degrees off, as the detection's search may
/// leave it (one view, 8° of pitch): the full fit turns the face right,
/// but its softening shape has meanwhile followed the wrong pose. A short
/// stiff fit first (`PriorFitOptions::pose_iterations`, the detection's
/// default) finds the pose before the shape softens (here 0.80-0.91 mm ->
/// 0.68-0.77 over the visible vertices).
#[test]
fn a_stiff_first_fit_recovers_from_a_start_off_in_pitch() {
    use morphface::model::prior::{FitTarget, fit_prior};
    use morphface::rigid::{Similarity, umeyama};
    use nalgebra::Rotation3;
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let tpos = &template.mesh.positions;
    let nose = tpos[template.landmarks[morphface::face::NOSE_TIP] as usize];
    let ears: Vec<usize> = (0..tpos.len())
        .filter(|&v| tpos[v].x.abs() > 6.5 && tpos[v].z < 4.0 && (-3.0..5.0).contains(&tpos[v].y))
        .collect();
    let model = common::ict_model();
    for (seed, expression) in [
        (21, Expression::Surprise),
        (22, Expression::Neutral),
        (23, Expression::Happy),
    ] {
        let s = simulate(
            &model,
            &ScanSpec {
                identity: morphface::synth::seeded_identity(seed, 100),
                expression,
                rotation_deg: [0.0, 18.0, 0.0],
                translation_mm: [0.0, 0.0, 700.0],
                unit: Unit::Millimetres,
                views_deg: vec![0.0],
                detail_mm: 1.5,
                seed,
                ..Default::default()
            },
        );
        let truth_pose = umeyama(tpos, &s.truth, None, true).unwrap();
        // 8° of pitch about the nose tip, in the template's frame.
        let pitch = Rotation3::from_axis_angle(&Vector3::x_axis(), 8f64.to_radians());
        let about_nose = Similarity {
            scale: 1.0,
            rotation: pitch,
            translation: nose.coords - pitch * nose.coords,
        };
        let start = truth_pose.then_after(&about_nose);
        let surface = morphface::spatial::SurfaceIndex::new(&s.scan).unwrap();
        let edges = morphface::mesh::topology::Edges::new(&template.mesh);
        let edge = morphface::mesh::geometry::mean_edge_length(&template.mesh, &edges) * truth_pose.scale;
        let nan = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); template.landmarks.len()];
        let target = FitTarget {
            scan: &surface,
            landmarks: &nan,
            curves: &[],
            edge,
        };
        let error = |pose_iterations: usize| {
            let options = morphface::model::prior::PriorFitOptions {
                pose_iterations,
                ..DetectionOptions::default().prior_fit
            };
            let fit = fit_prior(
                &prior,
                &template.mesh.triangles,
                &template.landmarks,
                &target,
                &start,
                &options,
            );
            let mean = |vs: &mut dyn Iterator<Item = usize>| {
                let e: Vec<f64> = vs
                    .filter(|&v| s.visible[v])
                    .map(|v| (fit.positions[v] - s.truth[v]).norm())
                    .collect();
                e.iter().sum::<f64>() / e.len().max(1) as f64
            };
            (mean(&mut (0..tpos.len())), mean(&mut ears.iter().copied()))
        };
        let (plain, stiff_first) = (error(0), error(DetectionOptions::default().prior_fit.pose_iterations));
        println!(
            "seed {seed}: visible {:.2} -> {:.2} mm, ears {:.2} -> {:.2} mm",
            plain.0, stiff_first.0, plain.1, stiff_first.1
        );
        assert!(
            stiff_first.0 < plain.0 - 0.03,
            "seed {seed}: {plain:?} -> {stiff_first:?}"
        );
    }
}

/// Cutting the starts to a quarter halfway through the search's coarse
/// stage finds the pose that carrying all of them on finds; a share of 0 is
/// refused.
#[test]
fn a_quarter_of_the_starts_finds_the_pose_all_of_them_find() {
    let template = Template::default_ict().unwrap();
    let prior = ShapePrior::default_ict().unwrap();
    let nose = template.landmarks[morphface::face::NOSE_TIP] as usize;
    for (seed, rotation, unit) in [
        (31, [120.0, -40.0, 75.0], Unit::Millimetres),
        (32, [-30.0, 160.0, -20.0], Unit::Metres),
    ] {
        let s = scan(seed, rotation, unit, Expression::Neutral);
        let all = DetectionOptions {
            coarse_halfway_kept: 1.0,
            ..DetectionOptions::default()
        };
        let a = detect_landmarks(&template, Some(&prior), &s.scan, &all).unwrap();
        let q = detect_landmarks(&template, Some(&prior), &s.scan, &DetectionOptions::default()).unwrap();
        let iod = 63.0 * unit.per_mm();
        let apart = (a.face[nose] - q.face[nose]).norm() / iod;
        let turn = morphface::rigid::rotation_angle_deg(&(a.pose.rotation * q.pose.rotation.inverse()));
        println!("seed {seed}: nose tips {apart:.4} IOD apart, poses {turn:.2}° apart");
        assert!(apart < 0.02 && turn < 1.0, "seed {seed}: {apart:.4} IOD, {turn:.2}°");
        assert!(
            (a.face[nose] - s.truth[nose]).norm() / iod < 0.1,
            "seed {seed}: both far from the truth"
        );
    }
    let s = scan(31, [0.0; 3], Unit::Millimetres, Expression::Neutral);
    let none = DetectionOptions {
        coarse_halfway_kept: 0.0,
        ..DetectionOptions::default()
    };
    let e = detect_landmarks(&template, Some(&prior), &s.scan, &none).unwrap_err();
    assert!(
        matches!(&e, RegisterError::Invalid(m) if m.contains("coarse_halfway_kept")),
        "{e}"
    );
}
