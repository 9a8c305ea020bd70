//! The `morphface` program, run as a user would.

mod common;

use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn morphface(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_morphface"))
        .args(args)
        .output()
        .expect("run morphface")
}

fn template() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/template/ict_neutral.ply")
}

/// Every subcommand documents itself with an example and can print its report as JSON.
#[test]
fn every_subcommand_has_an_example_and_json() {
    let out = morphface(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let commands: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 20, "{commands:?}");
    for c in commands {
        let help = String::from_utf8_lossy(&morphface(&[c, "--help"]).stdout).into_owned();
        assert!(help.contains("Example: morphface"), "{c} --help has no example");
        assert!(help.contains("--json"), "{c} --help has no --json");
    }
}

#[test]
fn inspect_reports_structure_and_problems() {
    let out = morphface(&["inspect", template().to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["vertices"], 9409);
    assert_eq!(r["triangles"], 18461);
    assert_eq!(r["units_guess"], "Centimetres");
    assert_eq!(r["boundary_loop_lengths"].as_array().unwrap().len(), 4);
    assert_eq!(r["problems"]["non_manifold_edges"], 0);

    let flame = common::bundled_data_dir().join("scans/flame-demo/scan.ply");
    let out = morphface(&["inspect", flame.to_str().unwrap(), "--json"]);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["units_guess"], "Metres");
    assert_eq!(r["problems"]["non_manifold_edges"], 11);
    assert_eq!(r["problems"]["unreferenced_vertices"], 62);
    assert_eq!(r["repair_would_change"]["unreferenced_vertices_removed"], 62);

    let text = morphface(&["inspect", flame.to_str().unwrap()]);
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(text.contains("11 non-manifold edges"), "{text}");
}

fn read_mtx(path: &Path) -> (usize, Vec<(usize, usize, f64)>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('%'));
    let header: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let entries: Vec<(usize, usize, f64)> = lines
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w[0].parse().unwrap(), w[1].parse().unwrap(), w[2].parse().unwrap())
        })
        .collect();
    assert_eq!(header[2], entries.len());
    (header[0], entries)
}

#[test]
fn laplacian_matrix_market_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = morphface::io::read_mesh(template()).unwrap();
    for (kind, name) in [
        (LaplacianKind::Cotangent, "cotangent"),
        (LaplacianKind::Uniform, "uniform"),
    ] {
        let out_path = dir.path().join(format!("{name}.mtx"));
        let out = morphface(&[
            "laplacian",
            "--mesh",
            template().to_str().unwrap(),
            "--kind",
            name,
            "--out",
            out_path.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let (n, entries) = read_mtx(&out_path);
        let l = laplacian(&mesh, kind).unwrap();
        assert_eq!(n, 9409);
        assert_eq!(entries.len(), l.nnz());
        for (i, j, v) in entries {
            assert_eq!(*l.get(i - 1, j - 1).unwrap(), v, "entry ({i}, {j})");
        }
    }
}

#[test]
fn errors_name_the_problem_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = morphface(&["inspect", "/no/such/mesh.ply"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/mesh.ply"));

    let bad = dir.path().join("flat.off");
    std::fs::write(&bad, "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n").unwrap();
    let target = dir.path().join("L.mtx");
    let out = morphface(&[
        "laplacian",
        "--mesh",
        bad.to_str().unwrap(),
        "--out",
        target.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("degenerate"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!target.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no temporary file is left behind"
    );

    let registered = dir.path().join("registered.ply");
    for bad in ["0", "-1", "nan", "fine"] {
        let out = morphface(&[
            "register",
            "--scan",
            // Refused before anything is read.
            "/no/such/scan.ply",
            "--scan-landmarks",
            "/no/such/landmarks.txt",
            "--out",
            registered.to_str().unwrap(),
            &format!("--scan-resolution={bad}"),
        ]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--scan-resolution") && err.contains(bad), "{err}");
        assert!(!registered.exists());
    }
}

#[test]
fn convert_repairs_and_keeps_landmarks_on_their_vertices() {
    let Some(ict) = common::ict_npz() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out_mesh = dir.path().join("ict.obj");
    let out_lm = dir.path().join("ict_landmarks.txt");
    let out = morphface(&[
        "convert",
        ict.to_str().unwrap(),
        out_mesh.to_str().unwrap(),
        "--repair",
        "--landmark-indices",
        out_lm.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (m, l) = morphface::io::npz::read_ict_template(&ict).unwrap();
    assert_eq!(morphface::io::read_mesh(&out_mesh).unwrap(), m);
    assert_eq!(morphface::io::landmarks::read_vertex_indices(&out_lm).unwrap(), l);
    // The shipped template is this conversion, in single precision.
    let shipped = morphface::io::read_mesh(template()).unwrap();
    assert_eq!(shipped.triangles, m.triangles);
    assert!(shipped.positions.iter().zip(&m.positions).all(|(a, b)| a == b));
    let shipped_lm = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/template/ict_neutral_landmarks.txt");
    assert_eq!(morphface::io::landmarks::read_vertex_indices(shipped_lm).unwrap(), l);
}

#[test]
fn repair_align_and_denoise() {
    let dir = tempfile::tempdir().unwrap();
    let flame = common::bundled_data_dir().join("scans/flame-demo/scan.ply");
    let repaired = dir.path().join("flame.ply");
    let out = morphface(&["repair", flame.to_str().unwrap(), repaired.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["unreferenced_vertices_removed"], 62);
    assert_eq!(
        morphface::io::read_mesh(&repaired).unwrap().vertex_count(),
        r["vertices_out"].as_u64().unwrap() as usize
    );
    // James (mm) into the template's frame (cm): scale about 0.1, the jaw landmarks agree.
    let james = common::bundled_data_dir().join("scans/james");
    let aligned = dir.path().join("james.ply");
    let out = morphface(&[
        "align",
        "--scan",
        james.join("james.obj").to_str().unwrap(),
        "--scan-landmarks",
        james.join("james_landmarks_ibug68.txt").to_str().unwrap(),
        "--out",
        aligned.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let scale = r["scale"].as_f64().unwrap();
    assert!((0.08..0.12).contains(&scale), "mm to cm with a person's size: {scale}");
    assert!(r["inlier_rms"].as_f64().unwrap() < 1.0);
    assert!(dir.path().join("james.landmarks.txt").exists());
    // Denoising: a noisy simulated scan (from the built-in model: no
    // --model) comes back smooth and close to the truth.
    let case = dir.path().join("noisy");
    let out = morphface(&[
        "synth",
        "--out",
        case.to_str().unwrap(),
        "--noise-mm",
        "0.6",
        "--resolution-mm",
        "1.2",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let smooth = dir.path().join("smooth.ply");
    let out = morphface(&[
        "denoise",
        "--scan",
        case.join("scan.ply").to_str().unwrap(),
        "--scan-landmarks",
        case.join("landmarks.txt").to_str().unwrap(),
        "--out",
        smooth.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let smooth = morphface::io::read_mesh(&smooth).unwrap();
    let truth = morphface::io::read_mesh(case.join("truth.ply")).unwrap();
    let visible: Vec<usize> = std::fs::read_to_string(case.join("visible.txt"))
        .unwrap()
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect();
    let err = visible
        .iter()
        .map(|&v| (smooth.positions[v] - truth.positions[v]).norm())
        .sum::<f64>()
        / visible.len() as f64;
    println!("denoised: {err:.2} mm from the truth with 0.6 mm scanner noise");
    assert!(err < 1.5, "{err}");
}

#[test]
fn landmarks_are_detected_checked_and_registered_from() {
    let dir = tempfile::tempdir().unwrap();
    let james = common::bundled_data_dir().join("scans/james");
    let scan = james.join("james.obj");
    // The annotation with the nose tip moved by 3 cm: the check flags it.
    let annotated = morphface::io::landmarks::read_landmarks(james.join("james_landmarks_ibug68.txt"))
        .unwrap()
        .points;
    let mut wrong = annotated.clone();
    wrong[30].x += 30.0;
    let wrong_path = dir.path().join("wrong.txt");
    morphface::io::landmarks::write_landmarks_text(&wrong_path, &wrong).unwrap();
    let found = dir.path().join("found.txt");
    let out = morphface(&[
        "landmarks",
        "--scan",
        scan.to_str().unwrap(),
        "--out",
        found.to_str().unwrap(),
        "--check",
        wrong_path.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let points = morphface::io::landmarks::read_landmarks(&found).unwrap().points;
    assert_eq!(points.len(), 68);
    assert!(r["landmarks_shown"].as_u64().unwrap() >= 40, "{r}");
    assert_eq!(r["detection"]["confidence"].as_array().unwrap().len(), 68);
    let flagged: Vec<u64> = r["check"]["flagged"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(flagged.contains(&30), "{flagged:?}");
    // James's jaw annotation follows his silhouette, not the template's
    // contour vertices; the inner face agrees.
    let inner = flagged.iter().filter(|&&i| i >= 17).count();
    assert!(inner < 15, "most annotations agree with the detection: {flagged:?}");
    // Register without --scan-landmarks: the report says they were detected.
    let registered = dir.path().join("r.ply");
    let out = morphface(&[
        "register",
        "--scan",
        scan.to_str().unwrap(),
        "--out",
        registered.to_str().unwrap(),
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["landmarks"], "detected");
    assert!(r["detection"]["score"].as_f64().unwrap() > 0.2);
    assert!(
        r["metrics"]["point_to_surface_percent_iod"].as_f64().unwrap() < 2.0,
        "{r}"
    );
    // A bad check distance is refused before anything is read.
    let out = morphface(&[
        "landmarks",
        "--scan",
        "/no/such.ply",
        "--out",
        found.to_str().unwrap(),
        "--check-distance=-1",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--check-distance"));
}

/// A real scan as PCL holds it: James's vertices alone in a binary PCD and in
/// a PLY without faces register as the mesh does, the command saying how it
/// triangulated them.
#[test]
fn point_cloud_scans_register() {
    let dir = tempfile::tempdir().unwrap();
    let james = common::bundled_data_dir().join("scans/james");
    let landmarks = james.join("james_landmarks_ibug68.txt");
    let mesh = morphface::io::read_mesh(james.join("james.obj")).unwrap();
    let cloud = morphface::mesh::cloud::PointCloud::new(mesh.positions.clone());
    let pcd = dir.path().join("james.pcd");
    morphface::io::pcd::write(&pcd, &cloud, true).unwrap();
    let ply = dir.path().join("james_points.ply");
    let points_only = morphface::TriMesh::new(mesh.positions.clone(), Vec::new());
    morphface::io::write_mesh(&ply, &points_only, Default::default()).unwrap();
    let register = |scan: &Path, out: &Path| -> serde_json::Value {
        let o = morphface(&[
            "register",
            "--scan",
            scan.to_str().unwrap(),
            "--scan-landmarks",
            landmarks.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{stderr}");
        if scan.extension().unwrap() != "obj" {
            assert!(stderr.contains("a point cloud, triangulated"), "{stderr}");
        }
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let reference = register(&james.join("james.obj"), &dir.path().join("mesh.ply"));
    let p2s = |r: &serde_json::Value| r["metrics"]["point_to_surface_percent_iod"].as_f64().unwrap();
    for scan in [&pcd, &ply] {
        let r = register(scan, &dir.path().join("from_cloud.ply"));
        println!(
            "{}: point-to-surface {:.3} % IOD (the mesh: {:.3} %)",
            scan.display(),
            p2s(&r),
            p2s(&reference)
        );
        assert!(p2s(&r) < 1.2 * p2s(&reference) + 0.05, "{r}");
    }
}

/// The report names the schedule that followed the prior fit: the prior
/// path's after the built-in prior, the plain method's with `--prior none`
/// and after a prior of too few modes to hold a person's proportions (a
/// model built from a few registrations), which still starts the fit.
#[test]
fn register_reports_the_schedule_its_prior_calls_for() {
    let dir = tempfile::tempdir().unwrap();
    let james = common::bundled_data_dir().join("scans/james");
    let mut few = morphface::model::prior::ShapePrior::default_ict().unwrap();
    few.identity.truncate(7);
    let few_path = dir.path().join("few_modes.npz");
    few.save(&few_path, 0.0).unwrap();
    let register = |prior: &str| -> serde_json::Value {
        let o = morphface(&[
            "register",
            "--scan",
            james.join("james.obj").to_str().unwrap(),
            "--scan-landmarks",
            james.join("james_landmarks_ibug68.txt").to_str().unwrap(),
            "--prior",
            prior,
            "--out",
            dir.path().join("r.ply").to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    for (prior, used, schedule) in [
        ("auto", true, "with_prior"),
        ("none", false, "without_prior"),
        (few_path.to_str().unwrap(), true, "without_prior"),
    ] {
        let r = register(prior);
        assert_eq!(r["used_prior"], used, "--prior {prior}");
        assert_eq!(r["schedule"], schedule, "--prior {prior}");
        // The plain method's schedule runs 8 stages, the prior path's 2.
        let stages = r["iterations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["stiffness"].as_f64().unwrap().to_bits())
            .collect::<std::collections::BTreeSet<_>>()
            .len();
        assert_eq!(
            stages,
            if schedule == "with_prior" { 2 } else { 8 },
            "--prior {prior}: {r}"
        );
    }
}
