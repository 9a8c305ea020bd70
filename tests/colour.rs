//! The colour model end to end: coloured scans (vertex colours, OBJ
//! textures) registered with their colour, a colour PCA built, saved,
//! exported, fitted and sampled.

mod common;

use morphface::mesh::{TriMesh, rgb_unit};
use morphface::model::build::{BuildOptions, TrainingFace, Truncation, build_colour_model, build_model};
use morphface::model::fit::fit_colour;
use morphface::model::morphable::{Coefficients, MorphableModel};
use morphface::register::{RegistrationInput, ScanLandmarks, register};
use morphface::synth::{ScanSpec, simulate, synthetic_albedo};

/// Mean absolute difference per channel, in [0, 1] units, over `vertices`.
fn colour_error(a: &[[f64; 3]], b: &[[f64; 3]], vertices: impl Iterator<Item = usize>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in vertices {
        sum += (0..3).map(|c| (a[v][c] - b[v][c]).abs()).sum::<f64>() / 3.0;
        n += 1;
    }
    sum / n.max(1) as f64
}

#[test]
fn registration_carries_the_scan_colour_to_the_template() {
    let ict = common::ict_model();
    let spec = ScanSpec {
        identity: morphface::synth::seeded_identity(7, ict.identity.len()),
        rotation_deg: [4.0, -12.0, 2.0],
        translation_mm: [5.0, -10.0, 450.0],
        landmark_noise_mm: 1.5,
        detail_mm: 1.5,
        colour_seed: Some(7),
        seed: 7,
        ..Default::default()
    };
    let s = simulate(&ict, &spec);
    assert!(s.scan.colors.is_some(), "the simulator colours the scan");
    let truth = s.colours.clone().unwrap();
    let input = RegistrationInput::new(common::template(), &s.scan, ScanLandmarks::Given(&s.landmarks))
        .with_prior(Some(common::prior()));
    let r = register(input).unwrap();
    let got: Vec<[f64; 3]> = r
        .mesh
        .colors
        .as_ref()
        .expect("registered colours")
        .iter()
        .map(|&c| rgb_unit(c))
        .collect();
    let seen = |v: &usize| s.visible[*v] && r.corresponded[*v];
    let n = got.len();
    let observed = colour_error(&got, &truth, (0..n).filter(seen));
    // The template's mean skin colour as a guess: what carrying colour must beat.
    let mean = {
        let mut m = [0.0; 3];
        truth.iter().for_each(|c| (0..3).for_each(|k| m[k] += c[k] / n as f64));
        vec![m; n]
    };
    let baseline = colour_error(&mean, &truth, (0..n).filter(seen));
    let filled = colour_error(&got, &truth, (0..n).filter(|v| !r.corresponded[*v]));
    println!(
        "colour error at the {} seen vertices {observed:.4} (mean colour {baseline:.4}); filled vertices {filled:.4}",
        (0..n).filter(seen).count()
    );
    // Sub-millimetre registration on 0.8 mm samples: within a few 8-bit levels.
    assert!(observed < 0.02, "{observed}");
    assert!(observed < baseline / 3.0, "{observed} against {baseline}");
    assert!(filled.is_finite() && filled < 0.2, "{filled}");
    // Without colour in the scan, none in the result.
    let mut plain = s.scan.clone();
    plain.colors = None;
    let input = RegistrationInput::new(common::template(), &plain, ScanLandmarks::Given(&s.landmarks))
        .with_prior(Some(common::prior()));
    assert!(register(input).unwrap().mesh.colors.is_none());
}

/// A small training set in colour: `people` neutral faces (and one smile
/// each) with their synthetic albedo.
fn coloured_training_set(people: usize) -> (Vec<TrainingFace>, Vec<TriMesh>) {
    let ict = common::ict_model();
    let faces = morphface::synth::face_set(
        &ict,
        0..people,
        &[
            morphface::model::ict::Expression::Neutral,
            morphface::model::ict::Expression::Happy,
        ],
        0.0,
        3,
    );
    let mut labels = Vec::new();
    let mut meshes = Vec::new();
    for f in faces {
        let mut m = TriMesh::new(f.positions, ict.neutral.triangles.clone());
        m.colors = Some(
            synthetic_albedo(&ict, 100 + f.identity as u64)
                .iter()
                .map(|&c| morphface::mesh::rgba_from_unit(c))
                .collect(),
        );
        labels.push(TrainingFace {
            identity: format!("p{}", f.identity),
            expression: f.expression.name().to_string(),
        });
        meshes.push(m);
    }
    (labels, meshes)
}

fn build(labels: &[TrainingFace], meshes: &[TriMesh], colour: Truncation) -> MorphableModel {
    let options = BuildOptions {
        colour,
        ..BuildOptions::default()
    };
    let load = |i: usize| Ok(meshes[i].positions.clone());
    let (mut model, _) = build_model(labels, &load, meshes[0].triangles.clone(), Vec::new(), &options).unwrap();
    let load_colour = |i: usize| {
        Ok(meshes[i]
            .colors
            .as_ref()
            .map(|c| c.iter().map(|&k| rgb_unit(k)).collect()))
    };
    let (subspace, report) = build_colour_model(labels, &load_colour, &options)
        .unwrap()
        .expect("coloured faces");
    assert_eq!(
        report.samples,
        labels.iter().filter(|f| f.expression == "neutral").count()
    );
    model.colour = Some(subspace);
    model
}

#[test]
fn the_colour_model_is_built_saved_fitted_and_sampled() {
    let (labels, meshes) = coloured_training_set(12);
    let model = build(&labels, &meshes, Truncation::Count(40));
    let colour = model.colour.as_ref().unwrap();
    // 12 neutral faces: at most 11 directions of variation.
    assert_eq!(colour.components(), 11);
    assert!(colour.variances.windows(2).all(|w| w[0] >= w[1]));
    // Each training albedo is reproduced exactly by its projection.
    let first: Vec<f64> = meshes[0]
        .colors
        .as_ref()
        .unwrap()
        .iter()
        .flat_map(|&c| rgb_unit(c))
        .collect();
    let beta = colour.project(&first);
    let c = Coefficients {
        colour: beta,
        ..Coefficients::default()
    };
    let back = model.colour_instance(&c).unwrap().unwrap();
    let worst = back
        .iter()
        .flatten()
        .zip(&first)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
    // Samples and instances carry colour; too many coefficients are refused.
    let sample = model.mesh(&model.random_coefficients(3)).unwrap();
    assert_eq!(sample.colors.as_ref().map(Vec::len), Some(model.vertex_count()));
    let too_many = Coefficients {
        colour: vec![0.0; 12],
        ..Coefficients::default()
    };
    assert!(model.colour_instance(&too_many).is_err());

    // The native file keeps the colour model; a model without colour has none after a round trip.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.npz");
    model.save(&path).unwrap();
    let loaded = MorphableModel::load(&path).unwrap();
    let lc = loaded.colour.as_ref().expect("colour loaded");
    assert_eq!(lc.components(), 11);
    let again = loaded.colour_instance(&model.random_coefficients(5)).unwrap().unwrap();
    let want = model.colour_instance(&model.random_coefficients(5)).unwrap().unwrap();
    assert!(
        again
            .iter()
            .flatten()
            .zip(want.iter().flatten())
            .all(|(a, b)| (a - b).abs() < 1e-5)
    );
    let mut grey = model.clone();
    grey.colour = None;
    grey.save(&path).unwrap();
    assert!(MorphableModel::load(&path).unwrap().colour.is_none());

    // Fitting a new person's colour from 60 % of the vertices beats the mean
    // colour everywhere, observed or not.
    let ict = common::ict_model();
    let truth = synthetic_albedo(&ict, 999);
    let n = truth.len();
    let observed: Vec<u32> = (0..n as u32).filter(|v| v % 5 < 3).collect();
    let fit = fit_colour(&model, &truth, Some(&observed), None).unwrap();
    let mean = model.colour_instance(&Coefficients::default()).unwrap().unwrap();
    let hidden = || (0..n).filter(|v| v % 5 >= 3);
    let (fitted, baseline) = (
        colour_error(&fit.colours, &truth, hidden()),
        colour_error(&mean, &truth, hidden()),
    );
    println!(
        "colour fit of a new person: hidden vertices {fitted:.4} against the mean colour's {baseline:.4}, RMS residual {:.4}",
        fit.rms_residual
    );
    assert!(fitted < 0.8 * baseline, "{fitted} against {baseline}");
    // Bad input is an error, not a panic.
    assert!(fit_colour(&model, &truth[..10], None, None).is_err());
    assert!(fit_colour(&grey, &truth, None, None).is_err());
    assert!(fit_colour(&model, &truth, Some(&[n as u32]), None).is_err());

    // BFM 2017: /color holds the colour PCA, read back as it was written.
    #[cfg(feature = "hdf5")]
    {
        let h5 = dir.path().join("m.h5");
        model.save_as(&h5).unwrap();
        let back = MorphableModel::open(&h5).unwrap();
        let bc = back.colour.as_ref().expect("colour imported");
        assert_eq!(bc.components(), 11);
        let c = model.random_coefficients(9);
        let (p, q) = (
            model.colour_instance(&c).unwrap().unwrap(),
            back.colour_instance(&c).unwrap().unwrap(),
        );
        let worst = p
            .iter()
            .flatten()
            .zip(q.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5, "{worst}");
        // A model without colour exports the grey stand-in and imports without colour.
        grey.save_as(&h5).unwrap();
        assert!(MorphableModel::open(&h5).unwrap().colour.is_none());
        // eos (eos-py, when ./run test provides it) draws the same colours.
        if let Some(python) = std::env::var_os("MORPHFACE_PYTHON") {
            model.save_as(&h5).unwrap();
            let write = |name: &str, text: String| {
                let p = dir.path().join(name);
                std::fs::write(&p, text).unwrap();
                p
            };
            let line = |v: &[f64]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ");
            let coefficients = write(
                "coefficients.txt",
                format!("{}\n{}\n{}\n", line(&c.identity), line(&c.expression), line(&c.colour)),
            );
            let shape = model.instance(&c).unwrap();
            let expected = write(
                "expected.txt",
                shape.iter().map(|v| format!("{} {} {}\n", v.x, v.y, v.z)).collect(),
            );
            let colours = write(
                "colours.txt",
                p.iter().map(|v| format!("{} {} {}\n", v[0], v[1], v[2])).collect(),
            );
            common::python_check(
                &python,
                "check_bfm2017_eos.py",
                &[&h5, &coefficients, &expected, &colours],
            );
        }
    }
}

#[test]
fn a_training_set_without_colour_builds_no_colour_model() {
    let (labels, mut meshes) = coloured_training_set(3);
    // One coloured neutral face is not a PCA.
    for m in meshes.iter_mut().skip(1) {
        m.colors = None;
    }
    let load_colour = |i: usize| {
        Ok(meshes[i]
            .colors
            .as_ref()
            .map(|c| c.iter().map(|&k| rgb_unit(k)).collect()))
    };
    assert!(
        build_colour_model(&labels, &load_colour, &BuildOptions::default())
            .unwrap()
            .is_none()
    );
}

#[test]
fn an_obj_texture_becomes_vertex_colours() {
    let dir = tempfile::tempdir().unwrap();
    // A quad whose texture is red on the left half and blue on the right.
    let mut img = image::RgbaImage::new(8, 8);
    for (x, _, p) in img.enumerate_pixels_mut() {
        *p = if x < 4 {
            image::Rgba([200, 10, 10, 255])
        } else {
            image::Rgba([10, 10, 200, 255])
        };
    }
    img.save(dir.path().join("skin.png")).unwrap();
    std::fs::write(
        dir.path().join("face.mtl"),
        "newmtl m\nKd 1 1 1\nmap_Kd -s 1 1 1 skin.png\n",
    )
    .unwrap();
    let obj = "mtllib face.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0.1 0.1\nvt 0.9 0.1\nvt 0.9 0.9\nvt 0.1 0.9\nusemtl m\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n";
    std::fs::write(dir.path().join("face.obj"), obj).unwrap();
    let m = morphface::io::read_mesh(dir.path().join("face.obj")).unwrap();
    let c = m.colors.expect("colours from the texture");
    assert_eq!(c[0], [200, 10, 10, 255]);
    assert_eq!(c[1], [10, 10, 200, 255]);
    assert_eq!(c[3], [200, 10, 10, 255]);
    // A texture the folder does not have (shared scans often lack theirs): no colour, no error.
    std::fs::remove_file(dir.path().join("skin.png")).unwrap();
    assert!(
        morphface::io::read_mesh(dir.path().join("face.obj"))
            .unwrap()
            .colors
            .is_none()
    );
    // One that is not an image: an error naming it.
    std::fs::write(dir.path().join("skin.png"), "not a png").unwrap();
    let e = morphface::io::read_mesh(dir.path().join("face.obj"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("skin.png"), "{e}");
}

#[test]
fn the_c_abi_reads_fits_and_sets_colours() {
    use morphface::ffi::mesh::{mf_mesh, mf_mesh_destroy, mf_mesh_get_colors, mf_mesh_set_colors};
    use morphface::ffi::model::*;
    use morphface::ffi::status::*;
    let (labels, meshes) = coloured_training_set(5);
    let model = build(&labels, &meshes, Truncation::Count(40));
    let n = model.vertex_count();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.npz");
    model.save(&path).unwrap();
    let c_path = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    let mut m: *mut mf_model = std::ptr::null_mut();
    unsafe {
        assert_eq!(mf_model_load(c_path.as_ptr(), &mut m), MF_OK);
        let mut info = mf_model_info {
            struct_size: std::mem::size_of::<mf_model_info>() as u32,
            ..Default::default()
        };
        assert_eq!(mf_model_get_info(m, &mut info), MF_OK);
        assert_eq!((info.has_colour, info.colour_components), (1, 4));
        // The mean colour, and a buffer too small for it.
        let mut rgb = vec![0.0; 3 * n];
        assert_eq!(
            mf_model_get_colour(m, std::ptr::null(), 0, rgb.as_mut_ptr(), rgb.len()),
            MF_OK
        );
        let mean = &model.colour.as_ref().unwrap().mean;
        assert!(rgb.iter().zip(mean).all(|(a, b)| (a - b).abs() < 1e-6));
        assert_eq!(
            mf_model_get_colour(m, std::ptr::null(), 0, rgb.as_mut_ptr(), 10),
            MF_ERROR_BUFFER_TOO_SMALL
        );
        // Fitting the colour of coefficients (1, -1, 0.5) gives them back (up to the prior's pull).
        let beta = [1.0, -1.0, 0.5];
        assert_eq!(
            mf_model_get_colour(m, beta.as_ptr(), 3, rgb.as_mut_ptr(), rgb.len()),
            MF_OK
        );
        let (mut out, mut needed, mut rms) = ([0.0; 4], 0usize, -1.0);
        let status = mf_model_fit_colour(
            m,
            rgb.as_ptr(),
            n,
            std::ptr::null(),
            0,
            out.as_mut_ptr(),
            4,
            &mut needed,
            &mut rms,
        );
        assert_eq!(status, MF_OK);
        assert_eq!(needed, 4);
        assert!(
            out.iter().zip([1.0, -1.0, 0.5, 0.0]).all(|(a, b)| (a - b).abs() < 0.05),
            "{out:?}"
        );
        assert!((0.0..0.01).contains(&rms), "{rms}");
        let status = mf_model_fit_colour(
            m,
            rgb.as_ptr(),
            n - 1,
            std::ptr::null(),
            0,
            out.as_mut_ptr(),
            4,
            &mut needed,
            &mut rms,
        );
        assert_eq!(status, MF_ERROR_INVALID_ARGUMENT);
        // Instances carry the colour; meshes take new colours of the right count only.
        let mut mesh: *mut mf_mesh = std::ptr::null_mut();
        assert_eq!(
            mf_model_instance(m, std::ptr::null(), 0, std::ptr::null(), 0, &mut mesh),
            MF_OK
        );
        let (mut bytes, mut has) = (vec![0u8; 4 * n], 0u32);
        assert_eq!(
            mf_mesh_get_colors(mesh, bytes.as_mut_ptr(), bytes.len(), &mut has),
            MF_OK
        );
        assert_eq!(has, 1);
        assert_eq!(bytes[..4], morphface::mesh::rgba_from_unit([mean[0], mean[1], mean[2]]));
        assert_eq!(
            mf_mesh_get_colors(mesh, bytes.as_mut_ptr(), 8, &mut has),
            MF_ERROR_BUFFER_TOO_SMALL
        );
        assert_eq!(
            mf_mesh_set_colors(mesh, bytes.as_ptr(), n - 1),
            MF_ERROR_INVALID_ARGUMENT
        );
        assert_eq!(mf_mesh_set_colors(mesh, std::ptr::null(), 0), MF_OK);
        assert_eq!(mf_mesh_get_colors(mesh, std::ptr::null_mut(), 0, &mut has), MF_OK);
        assert_eq!(has, 0);
        mf_mesh_destroy(mesh);
        mf_model_destroy(m);
        // A model without colour: the colour calls say so.
        let mut grey = model.clone();
        grey.colour = None;
        grey.save(&path).unwrap();
        let mut g: *mut mf_model = std::ptr::null_mut();
        assert_eq!(mf_model_load(c_path.as_ptr(), &mut g), MF_OK);
        assert_eq!(
            mf_model_get_colour(g, std::ptr::null(), 0, rgb.as_mut_ptr(), rgb.len()),
            MF_ERROR_UNSUPPORTED
        );
        mf_model_destroy(g);
    }
}

#[test]
fn the_command_line_fits_reconstructs_and_samples_colour() {
    let (labels, meshes) = coloured_training_set(6);
    let model = build(&labels, &meshes, Truncation::Count(40));
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name);
    let s = |path: &std::path::Path| path.to_str().unwrap().to_string();
    model.save(p("m.npz")).unwrap();
    // A training face, coloured, observed on one half.
    let face = &meshes[2];
    morphface::io::write_mesh(p("face.ply"), face, morphface::io::WriteOptions::default()).unwrap();
    let n = face.vertex_count();
    let observed: Vec<usize> = (0..n).filter(|&v| face.positions[v].x > 0.0).collect();
    std::fs::write(
        p("observed.txt"),
        observed.iter().map(|v| format!("{v}\n")).collect::<String>(),
    )
    .unwrap();
    let run = |args: &[String]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_morphface"))
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let args = |cmd: &str, out: &str| -> Vec<String> {
        [
            cmd,
            "--model",
            &s(&p("m.npz")),
            "--mesh",
            &s(&p("face.ply")),
            "--observed",
            &s(&p("observed.txt")),
            "--out",
            &s(&p(out)),
        ]
        .map(String::from)
        .to_vec()
    };
    let mut fit_args = args("fit", "fit.ply");
    fit_args.extend(["--no-pose", "--report", &s(&p("fit.json"))].map(String::from));
    run(&fit_args);
    run(&args("reconstruct", "rec.ply"));
    let truth: Vec<[f64; 3]> = face.colors.as_ref().unwrap().iter().map(|&c| rgb_unit(c)).collect();
    let hidden = || (0..n).filter(|v| face.positions[*v].x <= 0.0);
    for out in ["fit.ply", "rec.ply"] {
        let m = morphface::io::read_mesh(p(out)).unwrap();
        let got: Vec<[f64; 3]> = m
            .colors
            .as_ref()
            .expect("a coloured result")
            .iter()
            .map(|&c| rgb_unit(c))
            .collect();
        let e = colour_error(&got, &truth, hidden());
        assert!(
            e < 0.01,
            "{out}: colour error {e} at the hidden vertices of a training face"
        );
        if out == "rec.ply" {
            // The reconstruction keeps the observed colours exactly.
            let (kept, own) = (m.colors.as_ref().unwrap(), face.colors.as_ref().unwrap());
            assert!(observed.iter().all(|&v| kept[v] == own[v]), "observed colours kept");
        }
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p("fit.json")).unwrap()).unwrap();
    assert_eq!(report["coefficients"]["colour"].as_array().map(Vec::len), Some(5));
    assert!(report["colour_rms_residual"].as_f64().unwrap() < 0.01);
    run(&[
        "sample",
        "--model",
        &s(&p("m.npz")),
        "--out",
        &s(&p("samples")),
        "--count",
        "2",
    ]
    .map(String::from));
    let sample = morphface::io::read_mesh(p("samples/sample_0000.ply")).unwrap();
    assert_eq!(sample.colors.map(|c| c.len()), Some(n));
}
