//! The model commands of the `morphface` program, run as a user would:
//! build-model from a manifest of meshes on disk, fit, reconstruct,
//! import-model, export-model (BFM 2017 HDF5 with the `hdf5` feature),
//! evaluate, and their errors.

mod common;

use morphface::io::{WriteOptions, write_mesh};
use morphface::mesh::TriMesh;
use morphface::model::ict::{Expression, IctModel};
use morphface::model::morphable::{Coefficients, MorphableModel};
use morphface::synth::face_set;
use std::path::Path;
use std::process::{Command, Output};

fn morphface(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_morphface"))
        .args(args)
        .output()
        .expect("run morphface")
}

fn ok(out: &Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The JSON report a successful `--json` run printed on standard output.
fn json_report(out: &Output) -> serde_json::Value {
    ok(out);
    serde_json::from_slice(&out.stdout).expect("--json prints one JSON document on stdout")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Writes 12 identities × 3 expressions as PLY files and their manifest.
fn write_training_set(dir: &Path, ict: &IctModel) -> std::path::PathBuf {
    let faces = face_set(
        ict,
        0..12,
        &[Expression::Neutral, Expression::Happy, Expression::Surprise],
        1.0,
        3,
    );
    std::fs::create_dir_all(dir.join("faces")).unwrap();
    let mut csv = String::from("mesh,identity,expression\n");
    for f in &faces {
        let name = format!("faces/p{}_{}.ply", f.identity, f.expression.name());
        let mesh = TriMesh::new(f.positions.clone(), ict.neutral.triangles.clone());
        write_mesh(dir.join(&name), &mesh, WriteOptions::default()).unwrap();
        csv.push_str(&format!("{name},person{},{}\n", f.identity, f.expression.name()));
    }
    let manifest = dir.join("train.csv");
    std::fs::write(&manifest, csv).unwrap();
    manifest
}

#[test]
fn build_fit_reconstruct_from_the_command_line() {
    let ict = common::ict_model();
    let dir = tempfile::tempdir().unwrap();
    let manifest = write_training_set(dir.path(), &ict);
    let model_path = dir.path().join("model.npz");
    let report = dir.path().join("build.json");
    ok(&morphface(&[
        "build-model",
        "--manifest",
        s(&manifest),
        "--out",
        s(&model_path),
        "--identity-components",
        "8",
        "--expression-components",
        "6",
        "--report",
        s(&report),
        "--plot",
        s(&dir.path().join("compactness.png")),
    ]));
    assert!(
        std::fs::read(dir.path().join("compactness.png"))
            .unwrap()
            .starts_with(b"\x89PNG")
    );
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["identities"], 12);
    assert_eq!(r["expression_samples"], 24);
    assert_eq!(r["identity_components"], 8);
    assert_eq!(r["expression_components"], 6);
    let model = MorphableModel::load(&model_path).unwrap();
    assert_eq!(model.landmarks.len(), 68, "ICT topology gets the template's landmarks");
    assert_eq!(model.expression_labels, vec!["happy", "surprise"]);

    // A held-out person, happy; the mouth region hidden.
    let held = &face_set(&ict, 40..41, &[Expression::Happy], 1.0, 3)[0];
    let mesh_path = dir.path().join("held.ply");
    write_mesh(
        &mesh_path,
        &TriMesh::new(held.positions.clone(), ict.neutral.triangles.clone()),
        WriteOptions::default(),
    )
    .unwrap();
    let mouth = ict.landmarks[62] as usize;
    let observed: Vec<usize> = (0..held.positions.len())
        .filter(|&v| (held.positions[v] - held.positions[mouth]).norm() > 30.0)
        .collect();
    let observed_path = dir.path().join("observed.txt");
    std::fs::write(
        &observed_path,
        observed.iter().map(|v| format!("{v}\n")).collect::<String>(),
    )
    .unwrap();
    for command in ["fit", "reconstruct"] {
        let out_path = dir.path().join(format!("{command}.ply"));
        let fit_report = dir.path().join(format!("{command}.json"));
        let sd_path = dir.path().join(format!("{command}_sd.txt"));
        ok(&morphface(&[
            command,
            "--model",
            s(&model_path),
            "--mesh",
            s(&mesh_path),
            "--observed",
            s(&observed_path),
            "--out",
            s(&out_path),
            "--report",
            s(&fit_report),
            "--uncertainty",
            s(&sd_path),
        ]));
        let result = morphface::io::read_mesh(&out_path).unwrap();
        assert_eq!(result.vertex_count(), held.positions.len());
        let hidden: Vec<usize> = (0..held.positions.len()).filter(|v| !observed.contains(v)).collect();
        let err = hidden
            .iter()
            .map(|&v| (result.positions[v] - held.positions[v]).norm())
            .sum::<f64>()
            / hidden.len() as f64;
        let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&fit_report).unwrap()).unwrap();
        let (sd_obs, sd_hidden) = (
            r["posterior_sd_mean_observed"].as_f64().unwrap(),
            r["posterior_sd_mean_unobserved"].as_f64().unwrap(),
        );
        println!(
            "{command}: hidden mouth region {err:.2} mm; posterior sd observed {sd_obs:.3}, hidden {sd_hidden:.3} mm"
        );
        // Against the model's mean face: the fit must recover most of the hidden shape.
        let mean = model.instance(&Coefficients::default()).unwrap();
        let base = hidden
            .iter()
            .map(|&v| (mean[v] - held.positions[v]).norm())
            .sum::<f64>()
            / hidden.len() as f64;
        println!("{command}: the mean face is {base:.2} mm off there");
        assert!(
            err < 0.6 * base,
            "{command}: hidden region error {err:.2} mm, the mean face's {base:.2} mm"
        );
        assert!(sd_hidden > sd_obs);
        assert_eq!(
            std::fs::read_to_string(&sd_path).unwrap().lines().count(),
            held.positions.len()
        );
        if command == "reconstruct" {
            // Observed vertices far from the seam keep the registered positions exactly.
            let far = observed
                .iter()
                .copied()
                .filter(|&v| (held.positions[v] - held.positions[mouth]).norm() > 60.0)
                .max_by_key(|&v| v)
                .unwrap();
            assert!((result.positions[far] - held.positions[far]).norm() < 1e-5);
        }
    }

    // Random faces, an animation, a caricature, and a distance map coloured for MeshLab.
    let samples = dir.path().join("samples");
    let report = json_report(&morphface(&[
        "sample",
        "--model",
        s(&model_path),
        "--count",
        "3",
        "--out",
        s(&samples),
        "--json",
    ]));
    assert_eq!(report["samples"].as_array().map(Vec::len), Some(3));
    let a = morphface::io::read_mesh(samples.join("sample_0000.ply")).unwrap();
    let b = morphface::io::read_mesh(samples.join("sample_0001.ply")).unwrap();
    assert_eq!(a.vertex_count(), held.positions.len());
    assert!((a.positions[0] - b.positions[0]).norm() > 1e-6, "samples differ");
    let frames = dir.path().join("frames");
    let neutral_face = dir.path().join("faces/p0_neutral.ply");
    let smile = dir.path().join("faces/p1_happy.ply");
    ok(&morphface(&[
        "animate",
        "--model",
        s(&model_path),
        "--face",
        s(&neutral_face),
        "--expression",
        s(&smile),
        "--frames",
        "4",
        "--out",
        s(&frames),
    ]));
    let first = morphface::io::read_mesh(frames.join("frame_0000.ply")).unwrap();
    let last = morphface::io::read_mesh(frames.join("frame_0003.ply")).unwrap();
    let neutral_mesh = morphface::io::read_mesh(&neutral_face).unwrap();
    let mouth_motion = (last.positions[mouth] - first.positions[mouth]).norm();
    let fit_gap = (first.positions[mouth] - neutral_mesh.positions[mouth]).norm();
    println!(
        "animation: the mouth moves {mouth_motion:.2} mm; the first frame is {fit_gap:.2} mm from the neutral face there"
    );
    assert!(mouth_motion > 2.0 && fit_gap < mouth_motion);
    let caricature = dir.path().join("caricature.ply");
    let report = json_report(&morphface(&[
        "caricature",
        "--model",
        s(&model_path),
        "--mesh",
        s(&neutral_face),
        "--factor",
        "2",
        "--out",
        s(&caricature),
        "--json",
    ]));
    let (before, after) = (
        report["identity_norm_sd"].as_f64().unwrap(),
        report["caricature_identity_norm_sd"].as_f64().unwrap(),
    );
    assert!(
        (after - 2.0 * before).abs() < 1e-9 * before.max(1.0),
        "{before} -> {after}"
    );
    let coloured = dir.path().join("coloured.ply");
    let distances = dir.path().join("d.txt");
    ok(&morphface(&[
        "compare",
        "--mesh",
        s(&caricature),
        "--reference",
        s(&neutral_face),
        "--out",
        s(&distances),
        "--coloured",
        s(&coloured),
    ]));
    let out = morphface(&[
        "compare",
        "--mesh",
        s(&caricature),
        "--reference",
        s(&neutral_face),
        "--out",
        s(&distances),
        "--json",
    ]);
    let stats: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(stats["mean"].as_f64().unwrap() > 0.5 && stats["vertices"] == 9409);
    let c = morphface::io::read_mesh(&coloured).unwrap();
    let colours = c.colors.expect("vertex colours");
    assert!(colours.iter().any(|x| x != &colours[0]), "a colour map, not one colour");
    let d: Vec<f64> = std::fs::read_to_string(&distances)
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    assert!(
        d.iter().sum::<f64>() / d.len() as f64 > 0.5,
        "the caricature moves the face"
    );
    // Evaluation writes its curves.
    let eval = dir.path().join("eval");
    ok(&morphface(&[
        "evaluate",
        "--manifest",
        s(&manifest),
        "--out",
        s(&eval),
        "--folds",
        "3",
        "--samples",
        "5",
    ]));
    for name in [
        "compactness_identity",
        "compactness_expression",
        "generalisation",
        "specificity",
    ] {
        let text = std::fs::read_to_string(eval.join(format!("{name}.csv"))).unwrap();
        assert!(text.starts_with("components,mean,sd\n"), "{name}: {text}");
        assert!(text.lines().count() > 2, "{name}: {text}");
    }
    for name in ["compactness", "generalisation", "specificity"] {
        let png = std::fs::read(eval.join(format!("{name}.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{name}.png");
    }
    let g = std::fs::read_to_string(eval.join("generalisation.csv")).unwrap();
    let errors: Vec<f64> = g
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(
        errors.last().unwrap() < errors.first().unwrap(),
        "generalisation improves with components: {g}"
    );
}

#[test]
fn import_and_export_models() {
    let Some(ict) = common::ict_npz() else { return };
    let dir = tempfile::tempdir().unwrap();
    let ict_model = dir.path().join("ict.npz");
    ok(&morphface(&[
        "import-model",
        "--format",
        "ict-npz",
        "--in",
        s(&ict),
        "--out",
        s(&ict_model),
    ]));
    let m = MorphableModel::load(&ict_model).unwrap();
    assert_eq!((m.identity.components(), m.expression.components()), (100, 53));
    let h5 = dir.path().join("ict.h5");
    let out = morphface(&[
        "export-model",
        "--model",
        s(&ict_model),
        "--format",
        "bfm2017-h5",
        "--out",
        s(&h5),
    ]);
    if cfg!(feature = "hdf5") {
        ok(&out);
        let back = dir.path().join("back.npz");
        ok(&morphface(&[
            "import-model",
            "--format",
            "bfm2017-h5",
            "--in",
            s(&h5),
            "--out",
            s(&back),
        ]));
        let b = MorphableModel::load(&back).unwrap();
        let c = Coefficients {
            identity: (0..100).map(|k| ((k % 7) as f64 - 3.0) / 2.0).collect(),
            expression: (0..53).map(|k| ((k % 5) as f64 - 2.0) / 2.0).collect(),
            colour: Vec::new(),
        };
        let (p, q) = (m.instance(&c).unwrap(), b.instance(&c).unwrap());
        let scale = p.iter().map(|x| x.coords.norm()).fold(0.0, f64::max);
        let worst = p.iter().zip(&q).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
        println!("BFM 2017 HDF5 round trip: largest vertex difference {worst:.2e} cm (face size {scale:.1} cm)");
        assert!(worst < 1e-5 * scale, "{worst}");
        assert_eq!(b.landmarks, m.landmarks);
        assert_eq!(b.expression_labels, m.expression_labels);
        assert_eq!(b.triangles, m.triangles);
        // h5py sees the BFM 2017 paths and shapes (when ./run test provides a Python with h5py).
        if let Some(python) = std::env::var_os("MORPHFACE_PYTHON") {
            let sizes = ["9409", "18461", "100", "53"].map(Path::new);
            common::python_check(
                &python,
                "check_bfm2017_h5.py",
                &[&h5, sizes[0], sizes[1], sizes[2], sizes[3]],
            );
            // eos (eos-py) builds its MorphableModel from the file's shape,
            // expression and colour groups, as its BFM 2017 recipe does, and
            // draws morphface's face for the same coefficients.
            let coefficients = dir.path().join("coefficients.txt");
            let line = |v: &[f64]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ");
            std::fs::write(
                &coefficients,
                format!("{}\n{}\n", line(&c.identity), line(&c.expression)),
            )
            .unwrap();
            let expected = dir.path().join("expected.txt");
            let text: String = p.iter().map(|v| format!("{} {} {}\n", v.x, v.y, v.z)).collect();
            std::fs::write(&expected, text).unwrap();
            common::python_check(&python, "check_bfm2017_eos.py", &[&h5, &coefficients, &expected]);
        }
    } else {
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("--features hdf5"));
    }
    assert!(!dir.path().join("ict.h5.partial").exists());
}

#[test]
fn bad_manifests_and_arguments_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "file,who,what\nx.ply,a,neutral\n").unwrap();
    let out = morphface(&[
        "build-model",
        "--manifest",
        s(&bad),
        "--out",
        s(&dir.path().join("m.npz")),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no 'mesh' column"));
    std::fs::write(
        &bad,
        "mesh,identity,expression\nmissing.ply,a,neutral\nmissing2.ply,b,neutral\n",
    )
    .unwrap();
    let out = morphface(&[
        "build-model",
        "--manifest",
        s(&bad),
        "--out",
        s(&dir.path().join("m.npz")),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.ply"));
    assert!(!dir.path().join("m.npz").exists(), "nothing written on failure");
    let out = morphface(&["export-model", "--model", s(&bad), "--format", "vrml", "--out", "x"]);
    assert!(!out.status.success());
    let out = morphface(&["import-model", "--format", "obj", "--in", s(&bad), "--out", "x"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown --format"));
}
