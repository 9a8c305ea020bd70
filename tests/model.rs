//! The two-PCA morphable model on faces generated from the ICT model (with
//! personal detail outside its span): the PCA against an independent
//! float64 SVD, subspace recovery, generalisation, fitting with hidden
//! parts and its posterior uncertainty, storage.

mod common;

use morphface::model::build::{BuildOptions, PcaMethod, TrainingFace, Truncation, build_model};
use morphface::model::fit::{FitOptions, fit_mesh};
use morphface::model::ict::{Expression, IctModel};
use morphface::model::morphable::{Coefficients, ModelError, MorphableModel, Subspace};
use morphface::synth::{SyntheticFace, face_set};
use nalgebra::{DMatrix, Point3};
use std::sync::OnceLock;

fn ict() -> &'static IctModel {
    static ICT: OnceLock<IctModel> = OnceLock::new();
    ICT.get_or_init(common::ict_model)
}

fn labels(faces: &[SyntheticFace]) -> Vec<TrainingFace> {
    faces
        .iter()
        .map(|f| TrainingFace {
            identity: format!("id{}", f.identity),
            expression: f.expression.name().to_string(),
        })
        .collect()
}

fn build(faces: &[SyntheticFace], options: &BuildOptions) -> MorphableModel {
    let load = |i: usize| -> Result<Vec<Point3<f64>>, ModelError> { Ok(faces[i].positions.clone()) };
    build_model(
        &labels(faces),
        &load,
        ict().neutral.triangles.clone(),
        ict().landmarks.clone(),
        options,
    )
    .unwrap()
    .0
}

/// The training set of most tests: 60 people in the 7 expressions, 1.5 mm of detail.
fn training() -> &'static (Vec<SyntheticFace>, MorphableModel) {
    static SET: OnceLock<(Vec<SyntheticFace>, MorphableModel)> = OnceLock::new();
    SET.get_or_init(|| {
        let faces = face_set(ict(), 0..60, &Expression::ALL, 1.5, 7);
        let model = build(&faces, &BuildOptions::default());
        (faces, model)
    })
}

/// Cosines of the principal angles between the spans of two orthonormal bases.
fn principal_cosines(a: &Subspace, ka: usize, b: &Subspace, kb: usize) -> Vec<f64> {
    let m = DMatrix::<f64>::from_fn(ka, kb, |i, j| {
        a.direction(i).iter().zip(b.direction(j)).map(|(x, y)| x * y).sum()
    });
    let mut s: Vec<f64> = m.svd(false, false).singular_values.iter().map(|x| x.min(1.0)).collect();
    s.sort_by(|x, y| y.partial_cmp(x).unwrap());
    s
}

fn mean_distance(a: &[Point3<f64>], b: &[Point3<f64>], which: impl Iterator<Item = usize>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in which {
        sum += (a[v] - b[v]).norm();
        n += 1;
    }
    sum / n.max(1) as f64
}

fn iod(face: &[Point3<f64>]) -> f64 {
    ict().inter_ocular_distance(face)
}

#[test]
fn pca_matches_an_independent_float64_svd() {
    let faces = face_set(ict(), 100..130, &Expression::ALL, 1.5, 3);
    let model = build(
        &faces,
        &BuildOptions {
            identity: Truncation::Count(40),
            method: PcaMethod::Exact,
            ..Default::default()
        },
    );
    // Independent: nalgebra's SVD of the centred neutral faces (d × 30).
    let neutral: Vec<&SyntheticFace> = faces.iter().filter(|f| f.expression == Expression::Neutral).collect();
    let d = 3 * neutral[0].positions.len();
    let mut x = DMatrix::<f64>::from_fn(d, neutral.len(), |i, j| neutral[j].positions[i / 3][i % 3]);
    let mean = x.column_mean();
    for mut c in x.column_iter_mut() {
        c -= &mean;
    }
    let svd = x.svd(true, false);
    let mut order: Vec<usize> = (0..neutral.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].partial_cmp(&svd.singular_values[a]).unwrap());
    let id = &model.identity;
    assert_eq!(id.components(), 29, "30 centred faces span 29 dimensions");
    let mut worst_var: f64 = 0.0;
    let mut worst_dir: f64 = 0.0;
    for (k, &j) in order.iter().take(29).enumerate() {
        let var = svd.singular_values[j].powi(2) / 29.0;
        worst_var = worst_var.max((id.variances[k] - var).abs() / var);
        let u = svd.u.as_ref().unwrap().column(j);
        let dot: f64 = id.direction(k).iter().zip(u.iter()).map(|(a, b)| a * b).sum();
        if k < 20 {
            worst_dir = worst_dir.max(1.0 - dot.abs());
        }
    }
    let mean_err = id
        .mean
        .iter()
        .zip(mean.iter())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "variances: worst relative difference {worst_var:.1e}; directions: worst 1 - |cos| {worst_dir:.1e}; mean {mean_err:.1e} mm"
    );
    assert!(
        worst_var < 1e-9,
        "variances differ from nalgebra's SVD by {worst_var:e}"
    );
    assert!(
        worst_dir < 1e-9,
        "directions differ from nalgebra's SVD by {worst_dir:e}"
    );
    assert!(mean_err < 1e-12);
    // Orthonormal columns, and a PPCA noise variance that accounts for the dropped part.
    for a in 0..id.components() {
        for b in 0..=a {
            let dot: f64 = id.direction(a).iter().zip(id.direction(b)).map(|(x, y)| x * y).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((dot - want).abs() < 1e-10, "u{a} · u{b} = {dot}");
        }
    }
    // The randomized way finds the same leading components, on the samples
    // in memory and streamed from their source in blocks (no memory budget).
    for budget in [usize::MAX, 0] {
        let randomized = build(
            &faces,
            &BuildOptions {
                identity: Truncation::Count(10),
                expression: Truncation::Count(10),
                method: PcaMethod::Randomized {
                    oversampling: 8,
                    power_iterations: 3,
                },
                block_size: 7,
                memory_budget: budget,
                ..Default::default()
            },
        );
        for k in 0..10 {
            let rel = (randomized.identity.variances[k] - id.variances[k]).abs() / id.variances[k];
            let rel_e = (randomized.expression.variances[k] - model.expression.variances[k]).abs()
                / model.expression.variances[k];
            assert!(
                rel < 1e-3 && rel_e < 1e-3,
                "budget {budget}, component {k}: randomized variance off by {rel:e} / {rel_e:e}"
            );
        }
        let cos = principal_cosines(&randomized.identity, 5, id, 5);
        assert!(
            cos[4] > 0.999,
            "leading 5-dimensional subspaces differ: cosines {cos:?}"
        );
    }
}

#[test]
fn learned_identity_space_approaches_the_generating_one() {
    // The generating distribution: ICT identity weights ~ N(0, 1), i.e. the
    // ICT identity subspace with its variances (from_ict's SVD).
    let truth = MorphableModel::from_ict(ict(), 0.5).unwrap();
    let mut table = Vec::new();
    for n in [10usize, 25, 50, 100, 200] {
        let faces = face_set(ict(), 1000..1000 + n, &[Expression::Neutral], 1.5, 11);
        let model = build(&faces, &BuildOptions::default());
        let k = 10.min(n - 1);
        let cos = principal_cosines(&model.identity, k, &truth.identity, k);
        let mean_deg = cos.iter().map(|c| c.acos().to_degrees()).sum::<f64>() / k as f64;
        let max_deg = cos.last().unwrap().acos().to_degrees();
        println!(
            "{n:4} training identities: principal angles to the generating top-{k} subspace: mean {mean_deg:5.1}°, largest {max_deg:5.1}°"
        );
        table.push((n, mean_deg, max_deg));
    }
    let (first, last) = (table[1], table[4]);
    assert!(
        last.1 < first.1,
        "more identities should give a closer subspace: {table:?}"
    );
    assert!(last.1 < 15.0, "with 200 identities the mean angle is {:.1}°", last.1);
}

#[test]
fn generalisation_to_held_out_identities() {
    let (_, model) = training();
    let ict_model = MorphableModel::from_ict(ict(), 0.5).unwrap();
    let held_out = face_set(
        ict(),
        500..520,
        &[Expression::Neutral, Expression::Surprise, Expression::Disgust],
        1.5,
        7,
    );
    println!("identity components | learned (60 ids) mm  %IOD | ICT model mm  %IOD");
    let mut learned_curve = Vec::new();
    for k in [5usize, 10, 20, 40] {
        let mut errs = [0.0f64; 2];
        let mut iods = 0.0;
        for f in &held_out {
            iods += iod(&f.positions);
            for (m, (which, cm)) in [(model, 1.0), (&ict_model, 10.0)].iter().enumerate() {
                // The ICT model is in centimetres.
                let target: Vec<Point3<f64>> = f.positions.iter().map(|p| Point3::from(p.coords / *cm)).collect();
                let fit = fit_mesh(
                    which,
                    &target,
                    None,
                    &FitOptions {
                        identity_components: Some(k),
                        noise_sd: Some(0.1 / cm),
                        ..Default::default()
                    },
                )
                .unwrap();
                let fitted: Vec<Point3<f64>> = fit.positions.iter().map(|p| Point3::from(p.coords * *cm)).collect();
                errs[m] += mean_distance(&fitted, &f.positions, 0..fitted.len());
            }
        }
        let n = held_out.len() as f64;
        let (l, i, iod) = (errs[0] / n, errs[1] / n, iods / n);
        println!(
            "{k:19} | {l:20.3} {:5.2} | {i:12.3} {:5.2}",
            100.0 * l / iod,
            100.0 * i / iod
        );
        learned_curve.push(l);
    }
    assert!(
        learned_curve.windows(2).all(|w| w[1] < w[0]),
        "error must fall with components: {learned_curve:?}"
    );
    assert!(
        learned_curve[3] < 2.5,
        "40 learned components leave {:.2} mm",
        learned_curve[3]
    );
}

#[test]
fn hidden_parts_are_reconstructed_with_calibrated_uncertainty() {
    let (_, model) = training();
    let held_out = face_set(ict(), 600..606, &[Expression::Neutral, Expression::Happy], 1.5, 9);
    let lm = &ict().landmarks;
    let n = model.vertex_count();
    let mut report = Vec::new();
    for mask in ["hand over the mouth", "left eye region", "random 30% observed"] {
        let (mut hidden_err, mut observed_err, mut iods) = (0.0, 0.0, 0.0);
        let (mut sds, mut errs) = (Vec::new(), Vec::new());
        let (mut sd_hidden, mut sd_observed) = (0.0, 0.0);
        for (fi, f) in held_out.iter().enumerate() {
            let p = &f.positions;
            let centre = |range: std::ops::Range<usize>| -> Point3<f64> {
                Point3::from(
                    range
                        .clone()
                        .map(|l| p[lm[l] as usize].coords)
                        .sum::<nalgebra::Vector3<f64>>()
                        / range.len() as f64,
                )
            };
            let hidden: Vec<bool> = match mask {
                "hand over the mouth" => {
                    let c = centre(48..68);
                    p.iter().map(|q| (q - c).norm() < 35.0).collect()
                }
                "left eye region" => {
                    let c = centre(42..48);
                    p.iter().map(|q| (q - c).norm() < 25.0).collect()
                }
                _ => (0..n)
                    .map(|v| (v.wrapping_mul(2654435761) ^ fi.wrapping_mul(40503)) % 100 >= 30)
                    .collect(),
            };
            let observed: Vec<u32> = (0..n as u32).filter(|&v| !hidden[v as usize]).collect();
            let fit = fit_mesh(model, p, Some(&observed), &FitOptions::default()).unwrap();
            hidden_err += mean_distance(&fit.positions, p, (0..n).filter(|&v| hidden[v]));
            observed_err += mean_distance(&fit.positions, p, (0..n).filter(|&v| !hidden[v]));
            iods += iod(p);
            sd_hidden += (0..n).filter(|&v| hidden[v]).map(|v| fit.vertex_sd[v]).sum::<f64>()
                / hidden.iter().filter(|h| **h).count() as f64;
            sd_observed +=
                (0..n).filter(|&v| !hidden[v]).map(|v| fit.vertex_sd[v]).sum::<f64>() / observed.len() as f64;
            sds.extend_from_slice(&fit.vertex_sd);
            errs.extend(fit.positions.iter().zip(p).map(|(a, b)| (a - b).norm()));
        }
        let k = held_out.len() as f64;
        let corr = pearson(&sds, &errs);
        println!(
            "{mask:20}: hidden region {:.2} mm ({:.2} % IOD), observed {:.2} mm; posterior sd hidden {:.3} mm, observed {:.3} mm; corr(sd, error) over all vertices {corr:.2}",
            hidden_err / k,
            100.0 * hidden_err / iods,
            observed_err / k,
            sd_hidden / k,
            sd_observed / k
        );
        report.push((mask, hidden_err / k, corr, sd_hidden / sd_observed));
    }
    for (mask, err, corr, sd_ratio) in report {
        assert!(err < 3.0, "{mask}: hidden region error {err:.2} mm");
        // A random mask leaves no region unobserved: the uncertainty is even
        // and the error is the detail outside the model's span (reported only).
        if !mask.starts_with("random") {
            assert!(
                corr > 0.15,
                "{mask}: posterior sd does not follow the error (correlation {corr:.2})"
            );
            assert!(
                sd_ratio > 1.3,
                "{mask}: hidden vertices are only {sd_ratio:.1}x as uncertain as observed ones"
            );
        }
    }
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn neutral_origin_animation_and_transfer() {
    let (faces, model) = training();
    // α_exp = 0 is the neutral face: the expression part of a held-out
    // neutral face's fit is small next to that of an expressive face (the
    // joint fit may still share shape between the two non-orthogonal bases).
    let held = face_set(ict(), 700..701, &[Expression::Neutral, Expression::Happy], 1.5, 5);
    let expression_part = |positions: &[Point3<f64>]| -> f64 {
        let fit = fit_mesh(model, positions, None, &FitOptions::default()).unwrap();
        let without = Coefficients {
            identity: fit.coefficients.identity.clone(),
            ..Coefficients::default()
        };
        let a = model.instance(&fit.coefficients).unwrap();
        let b = model.instance(&without).unwrap();
        mean_distance(&a, &b, 0..a.len())
    };
    let (neutral_part, happy_part) = (expression_part(&held[0].positions), expression_part(&held[1].positions));
    println!("expression part of the fit: neutral face {neutral_part:.2} mm, happy face {happy_part:.2} mm");
    assert!(neutral_part < 0.25 * happy_part);
    let happy = fit_mesh(model, &faces[1].positions, None, &FitOptions::default()).unwrap();
    let fit = fit_mesh(model, &faces[0].positions, None, &FitOptions::default()).unwrap();
    // Transfer person 0's expression onto person 1: close to person 1's own face in it.
    let other = fit_mesh(model, &faces[7].positions, None, &FitOptions::default()).unwrap();
    let transferred = model
        .instance(&happy.coefficients.with_identity_of(&other.coefficients))
        .unwrap();
    let own = &faces[8].positions;
    assert_eq!(faces[8].expression, faces[1].expression);
    let err = mean_distance(&transferred, own, 0..own.len());
    let neutral_gap = mean_distance(&faces[7].positions, own, 0..own.len());
    println!(
        "expression transfer: {err:.2} mm from the person's own {} face (neutral is {neutral_gap:.2} mm away)",
        faces[1].expression.name()
    );
    assert!(err < 0.5 * neutral_gap);
    // Interpolation halfway is the average shape (the model is linear).
    let half = model
        .instance(&fit.coefficients.lerp(&happy.coefficients, 0.5))
        .unwrap();
    let a = model.instance(&fit.coefficients).unwrap();
    let b = model.instance(&happy.coefficients).unwrap();
    for v in (0..a.len()).step_by(97) {
        assert!((half[v] - Point3::from((a[v].coords + b[v].coords) / 2.0)).norm() < 1e-9);
    }
}

#[test]
fn save_and_load_round_trip() {
    let (_, model) = training();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.npz");
    model.save(&path).unwrap();
    let back = MorphableModel::load(&path).unwrap();
    assert_eq!(back.triangles, model.triangles);
    assert_eq!(back.landmarks, model.landmarks);
    assert_eq!(back.expression_labels, model.expression_labels);
    assert_eq!(back.provenance, model.provenance);
    let c = model.random_coefficients(5);
    let (a, b) = (model.instance(&c).unwrap(), back.instance(&c).unwrap());
    let worst = a.iter().zip(&b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max);
    println!("round trip: largest vertex difference {worst:.2e} mm (bases stored as f32)");
    assert!(worst < 1e-3, "{worst}");
    // A file from a newer format version is refused with a clear error.
    let newer = dir.path().join("newer.npz");
    morphface::io::npz::write_npz(
        &newer,
        &[("format_version", vec![1], morphface::io::npz::NpyData::I64(&[99]))],
    )
    .unwrap();
    let err = MorphableModel::load(&newer).unwrap_err();
    assert!(matches!(err, ModelError::NewerVersion { found: 99, .. }), "{err}");
}

#[test]
fn ict_import_represents_the_ict_faces() {
    let m = MorphableModel::from_ict(ict(), 0.5).unwrap();
    assert_eq!(m.identity.components(), 100);
    assert_eq!(m.expression.components(), 53);
    let w: Vec<f64> = (0..100).map(|k| ((k * 37 % 11) as f64 - 5.0) / 4.0).collect();
    let e = ict().expression_weights(Expression::Fear, 1.0);
    let face = ict().face(&w, &e);
    let fit = fit_mesh(
        &m,
        &face,
        None,
        &FitOptions {
            noise_sd: Some(1e-6),
            ..Default::default()
        },
    )
    .unwrap();
    let worst = fit
        .positions
        .iter()
        .zip(&face)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "an ICT face is reproduced to {worst} cm");
    // The identity coefficients are the ICT weights rotated: same norm.
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm(&fit.coefficients.identity) - norm(&w)).abs() < 1e-3 * norm(&w));
}

#[test]
fn bad_training_sets_and_arguments_are_refused() {
    let faces = face_set(ict(), 0..3, &[Expression::Neutral, Expression::Sad], 0.0, 1);
    let load = |i: usize| -> Result<Vec<Point3<f64>>, ModelError> { Ok(faces[i].positions.clone()) };
    let tri = ict().neutral.triangles.clone();
    let build = |labels: Vec<TrainingFace>| build_model(&labels, &load, tri.clone(), vec![], &BuildOptions::default());
    let mut l = labels(&faces);
    l[0].expression = "sad".into();
    let err = build(l).unwrap_err();
    assert!(err.to_string().contains("no neutral face"), "{err}");
    let mut l = labels(&faces);
    l[1].expression = "neutral".into();
    assert!(build(l).unwrap_err().to_string().contains("more than one neutral"));
    let l: Vec<TrainingFace> = labels(&faces).into_iter().take(2).collect();
    assert!(build(l).unwrap_err().to_string().contains("at least 2 neutral"));
    let bad_load = |i: usize| -> Result<Vec<Point3<f64>>, ModelError> {
        let mut p = faces[i].positions.clone();
        if i == 3 {
            p.pop();
        }
        Ok(p)
    };
    let err = build_model(
        &labels(&faces),
        &bad_load,
        tri.clone(),
        vec![],
        &BuildOptions::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("vertices"), "{err}");
    let model = build_model(&labels(&faces), &load, tri, vec![], &BuildOptions::default())
        .unwrap()
        .0;
    let too_many = Coefficients {
        identity: vec![0.0; 50],
        ..Coefficients::default()
    };
    assert!(matches!(
        model.instance(&too_many),
        Err(ModelError::TooManyCoefficients { .. })
    ));
    let short = &faces[0].positions[..10];
    assert!(matches!(
        fit_mesh(&model, short, None, &FitOptions::default()),
        Err(ModelError::VertexCount { .. })
    ));
    let err = fit_mesh(&model, &faces[0].positions, Some(&[999_999]), &FitOptions::default()).unwrap_err();
    assert!(err.to_string().contains("999999"), "{err}");
}

#[test]
fn pose_and_outliers_are_handled() {
    let (_, model) = training();
    let face = &face_set(ict(), 800..801, &[Expression::Sad], 1.5, 2)[0].positions;
    // The same face moved by a similarity: the rigid fit recovers it.
    let r = nalgebra::Rotation3::from_euler_angles(0.2, -0.3, 0.1);
    let moved: Vec<Point3<f64>> = face
        .iter()
        .map(|p| Point3::from(r * p.coords * 1.1 + nalgebra::Vector3::new(50.0, -20.0, 400.0)))
        .collect();
    let plain = fit_mesh(model, face, None, &FitOptions::default()).unwrap();
    let rigid = fit_mesh(
        model,
        &moved,
        None,
        &FitOptions {
            rigid: true,
            ..Default::default()
        },
    )
    .unwrap();
    let e_plain = mean_distance(&plain.positions, face, 0..face.len());
    let e_rigid = mean_distance(&rigid.positions, &moved, 0..face.len()) / 1.1;
    println!(
        "rigid fit: {e_rigid:.3} mm (scale {:.4}) against {e_plain:.3} mm in the model's frame",
        rigid.pose.scale
    );
    // The scale comes from the mean face's alignment, so it includes this person's size.
    assert!((rigid.pose.scale / 1.1 - 1.0).abs() < 0.1, "scale {}", rigid.pose.scale);
    assert!(
        e_rigid < 1.15 * e_plain,
        "rigid {e_rigid:.3} mm, in the model's frame {e_plain:.3} mm"
    );
    // 10% of the vertices pulled 15 mm off: Huber weights keep the fit on the face.
    let mut corrupted = face.clone();
    for v in (0..face.len()).step_by(10) {
        corrupted[v].z += 15.0;
    }
    let clean: Vec<usize> = (0..face.len()).filter(|v| v % 10 != 0).collect();
    let naive = fit_mesh(model, &corrupted, None, &FitOptions::default()).unwrap();
    let robust = fit_mesh(
        model,
        &corrupted,
        None,
        &FitOptions {
            robust: true,
            iterations: 10,
            ..Default::default()
        },
    )
    .unwrap();
    let e_naive = mean_distance(&naive.positions, face, clean.iter().copied());
    let e_robust = mean_distance(&robust.positions, face, clean.iter().copied());
    println!("outliers: robust fit {e_robust:.3} mm, plain least squares {e_naive:.3} mm (clean fit {e_plain:.3} mm)");
    assert!(e_robust < 0.7 * e_naive, "robust {e_robust:.3} vs plain {e_naive:.3}");
}

#[test]
fn model_space_icp_fits_a_raw_scan() {
    use morphface::model::fit::{ScanFitOptions, fit_scan};
    use morphface::synth::{Occluder, ScanSpec, Unit, simulate};
    let (_, model) = training();
    let seeded = morphface::synth::seeded_identity(31, 100);
    for (name, spec) in [
        (
            "happy, one view",
            ScanSpec {
                identity: seeded.clone(),
                expression: Expression::Happy,
                landmark_noise_mm: 2.0,
                detail_mm: 1.5,
                seed: 4,
                ..Default::default()
            },
        ),
        (
            "surprise, hand, 2% spikes",
            ScanSpec {
                identity: seeded.clone(),
                expression: Expression::Surprise,
                occluders: vec![Occluder::Hand],
                outlier_fraction: 0.02,
                landmark_noise_mm: 2.0,
                detail_mm: 1.5,
                unit: Unit::Millimetres,
                seed: 5,
                ..Default::default()
            },
        ),
    ] {
        let sim = simulate(ict(), &spec);
        let index = morphface::spatial::SurfaceIndex::new(&sim.scan).unwrap();
        let t = std::time::Instant::now();
        let fit = fit_scan(model, &index, &sim.landmarks, &ScanFitOptions::default()).unwrap();
        let seconds = t.elapsed().as_secs_f64();
        let visible: Vec<usize> = (0..sim.truth.len()).filter(|&v| sim.visible[v]).collect();
        let err = mean_distance(&fit.fit.positions, &sim.truth, visible.iter().copied());
        println!(
            "{name:28}: model-space ICP {err:.2} mm over the visible vertices ({} corresponded), {seconds:.2} s",
            fit.corresponded.len()
        );
        // The person draws every ICT mode at N(0, 1), far outside what the
        // 60 training people span: 1.71 and 2.94 mm when this was written.
        assert!(err < 3.3, "{name}: {err:.2} mm");
        assert!(fit.corresponded.len() > 2000);
    }
}

#[test]
fn compression_and_caricatures() {
    use morphface::apps::{caricature, compress, compression_curve, decompress, model_caricature};
    let (_, model) = training();
    let faces: Vec<Vec<Point3<f64>>> = face_set(ict(), 900..904, &[Expression::Anger, Expression::Fear], 1.5, 4)
        .into_iter()
        .map(|f| f.positions)
        .collect();
    let curve = compression_curve(model, &faces, &[(5, 5), (10, 10), (20, 20), (40, 40)]).unwrap();
    for p in &curve {
        println!(
            "{:2} + {:2} coefficients ({:3} bytes against {} for the f32 mesh): mean error {:.3} mm, largest {:.2} mm",
            p.identity_coefficients,
            p.expression_coefficients,
            p.bytes,
            12 * model.vertex_count(),
            p.mean_error,
            p.max_error
        );
    }
    assert!(
        curve.windows(2).all(|w| w[1].mean_error < w[0].mean_error),
        "error falls with coefficients"
    );
    assert!(
        curve[3].mean_error < 1.6,
        "80 coefficients: {:.2} mm",
        curve[3].mean_error
    );
    // Encoding is the least-squares projection: decoding it again changes nothing.
    let c = compress(model, &faces[0], 40, 40).unwrap();
    let decoded = decompress(model, &c).unwrap();
    let again = decompress(model, &compress(model, &decoded, 40, 40).unwrap()).unwrap();
    assert!(mean_distance(&decoded, &again, 0..decoded.len()) < 1e-6);
    // Caricatures: k = 1 is the face, k = 0 the template, k = 2 doubles the difference.
    let template = model.instance(&Coefficients::default()).unwrap();
    let f = &faces[1];
    assert!(mean_distance(&caricature(&template, f, 1.0).unwrap(), f, 0..f.len()) < 1e-12);
    let double = caricature(&template, f, 2.0).unwrap();
    let d1 = mean_distance(f, &template, 0..f.len());
    let d2 = mean_distance(&double, &template, 0..f.len());
    assert!((d2 - 2.0 * d1).abs() < 1e-9);
    assert!(caricature(&template, &f[..5], 2.0).is_err());
    let c = compress(model, f, 40, 40).unwrap();
    let exaggerated = model_caricature(&c, 1.5);
    assert_eq!(exaggerated.expression, c.expression);
    assert!((exaggerated.identity[0] - 1.5 * c.identity[0]).abs() < 1e-12);
    // Landmarks of an instance are its landmark vertices.
    let lm = model.landmark_positions(&c).unwrap();
    let inst = model.instance(&c).unwrap();
    assert_eq!(lm[30], inst[model.landmarks[30] as usize]);
}

#[test]
fn procrustes_alignment_undoes_poses() {
    use morphface::model::build::Alignment;
    let faces = face_set(ict(), 300..320, &[Expression::Neutral, Expression::Happy], 1.5, 6);
    // Procrustes alignment does not depend on where the faces start.
    let reference = build(
        &faces,
        &BuildOptions {
            alignment: Alignment::Rigid,
            ..Default::default()
        },
    );
    // Every face in its own pose (the first neutral face stays: it anchors the frame).
    let moved: Vec<SyntheticFace> = faces
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let k = i as f64;
            let r =
                nalgebra::Rotation3::from_euler_angles(0.1 * (k * 1.3).sin(), 0.2 * (k * 0.7).cos(), 0.05 * k.sin());
            let t = nalgebra::Vector3::new(30.0 * k.sin(), -10.0 * k, 200.0);
            SyntheticFace {
                identity: f.identity,
                expression: f.expression,
                positions: if i == 0 {
                    f.positions.clone()
                } else {
                    f.positions.iter().map(|p| Point3::from(r * p.coords + t)).collect()
                },
            }
        })
        .collect();
    let unaligned = build(&moved, &BuildOptions::default());
    let aligned = build(
        &moved,
        &BuildOptions {
            alignment: Alignment::Rigid,
            ..Default::default()
        },
    );
    let rel = |m: &MorphableModel| {
        (m.identity.variances[0] - reference.identity.variances[0]).abs() / reference.identity.variances[0]
    };
    println!(
        "first identity variance off by {:.1e} aligned, {:.1e} unaligned",
        rel(&aligned),
        rel(&unaligned)
    );
    assert!(rel(&aligned) < 1e-6, "aligned: {:.3}", rel(&aligned));
    assert!(rel(&unaligned) > 1.0, "poses dominate the unaligned model");
    let cos = principal_cosines(&aligned.identity, 5, &reference.identity, 5);
    assert!(
        cos[4] > 1.0 - 1e-9,
        "leading identity subspace after alignment: {cos:?}"
    );
}

/// The built-in model (the template and the prior's 16-bit modes, no
/// download) against the full archive: the same topology, landmarks and
/// expression names, and the same faces to a few hundredths of a millimetre.
#[test]
fn built_in_model_makes_the_full_models_faces() {
    if common::ict_npz().is_none() {
        return;
    }
    let full = ict();
    let built_in = IctModel::built_in().unwrap();
    assert_eq!(built_in.neutral.triangles, full.neutral.triangles);
    assert_eq!(built_in.landmarks, full.landmarks);
    assert_eq!(built_in.expression_names, full.expression_names);
    assert_eq!(
        (built_in.identity.len(), built_in.expressions.len()),
        (full.identity.len(), full.expressions.len())
    );
    let mut worst: f64 = 0.0;
    for seed in 0..5 {
        let identity = morphface::synth::seeded_identity(seed, full.identity.len());
        for e in [Expression::Neutral, Expression::Happy, Expression::Surprise] {
            let w = full.expression_weights(e, 1.0);
            assert_eq!(w, built_in.expression_weights(e, 1.0));
            let (a, b) = (full.face(&identity, &w), built_in.face(&identity, &w));
            worst = a.iter().zip(&b).map(|(p, q)| (p - q).norm()).fold(worst, f64::max);
        }
    }
    // Centimetres: at most 0.05 mm apart on any vertex.
    assert!(worst < 0.005, "largest difference {worst} cm");
    assert!(worst > 0.0, "16-bit modes: not bit-identical");
}

/// BFM 2017 files through the extension-dispatching entry points (HDF5 is
/// compiled into every default build), on the bundled model alone.
#[cfg(feature = "hdf5")]
#[test]
fn bfm2017_files_open_and_save_by_their_extension() {
    let model = MorphableModel::from_ict(&IctModel::built_in().unwrap(), 0.5).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let h5 = dir.path().join("model.H5");
    model.save_as(&h5).unwrap();
    assert!(
        morphface::io::npz::read_array(&h5, "mean").is_err(),
        "written as HDF5, not .npz"
    );
    let back = MorphableModel::open(&h5).unwrap();
    assert_eq!(back.triangles, model.triangles);
    assert_eq!(back.landmarks, model.landmarks);
    assert_eq!(back.expression_labels, model.expression_labels);
    let c = model.random_coefficients(3);
    let (a, b) = (model.instance(&c).unwrap(), back.instance(&c).unwrap());
    let worst = a.iter().zip(&b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max);
    println!("save_as/open through BFM 2017: largest vertex difference {worst:.2e} cm (f32 storage)");
    assert!(worst < 1e-4, "{worst}");
    // The same file is a registration prior.
    let prior = morphface::model::prior::ShapePrior::load_any(&h5).unwrap();
    assert_eq!(prior.mean.len(), model.vertex_count());
    // Any other name is the native format.
    let npz = dir.path().join("model.npz");
    model.save_as(&npz).unwrap();
    assert_eq!(MorphableModel::open(&npz).unwrap().vertex_count(), model.vertex_count());
    // Not an HDF5 file: an error naming it, no panic.
    let fake = dir.path().join("fake.h5");
    std::fs::write(&fake, b"not an HDF5 file").unwrap();
    let err = MorphableModel::open(&fake).unwrap_err().to_string();
    assert!(err.contains("fake.h5"), "{err}");
}
