//! Shared helpers of the integration tests: where the real data lives.
#![allow(dead_code)]

use std::path::PathBuf;

/// The data that ships with the project (`data/`: the template, its prior,
/// the real scans): present on every clone.
pub fn bundled_data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

/// `../shared/data` beside the project (or `$MORPHFACE_DATA`), when this
/// machine has it.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("MORPHFACE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    dir.join("README.md").exists().then_some(dir)
}

/// The full ICT model's file, or `None` with a note on stderr: a test that
/// needs the file itself returns early (`let Some(p) = ict_npz() else { return };`),
/// so a clone without `../shared` passes on the bundled data alone.
pub fn ict_npz() -> Option<PathBuf> {
    let path = data_dir()
        .map(|d| d.join("ict-face/ict_face_only.npz"))
        .filter(|p| p.exists());
    if path.is_none() {
        eprintln!(
            "skipped: the full ICT model (../shared/data/ict-face/ict_face_only.npz or $MORPHFACE_DATA) is not on this machine"
        );
    }
    path
}

/// The ICT model the tests draw faces from: the full one when present,
/// else the built-in one (the bundled template with the prior's 100
/// identity modes and 53 expressions: the same faces to 0.04 mm).
pub fn ict_model() -> morphface::model::ict::IctModel {
    match ict_npz() {
        Some(p) => morphface::model::ict::IctModel::load(p).unwrap(),
        None => {
            eprintln!("using the built-in ICT model instead");
            morphface::model::ict::IctModel::built_in().unwrap()
        }
    }
}

/// `synth`'s model arguments: the full model when present, else none (the built-in one).
pub fn synth_model_args() -> Vec<String> {
    ict_npz()
        .map(|p| vec!["--model".to_string(), p.to_str().unwrap().to_string()])
        .unwrap_or_default()
}

/// The real scans: (name, mesh path, landmark path if any).
pub fn real_scans() -> Vec<(&'static str, PathBuf)> {
    let d = bundled_data_dir().join("scans");
    vec![
        ("james", d.join("james/james.obj")),
        ("flame-demo", d.join("flame-demo/scan.ply")),
        ("nricp-source", d.join("nricp/faceSource.ply")),
        ("nricp-target", d.join("nricp/faceTarget.ply")),
        ("nricp-missing", d.join("nricp/faceTargetMissing.ply")),
    ]
}

/// A mesh as VRML 2.0 text (one IndexedFaceSet), which the library reads
/// but does not write: for reader tests and fuzz seeds.
pub fn vrml_text(mesh: &morphface::TriMesh) -> String {
    let mut s = String::from(
        "#VRML V2.0 utf8\nTransform { children [ Shape {\n geometry IndexedFaceSet {\n  coord Coordinate { point [\n",
    );
    for p in &mesh.positions {
        s.push_str(&format!("   {} {} {},\n", p.x, p.y, p.z));
    }
    s.push_str("  ] }\n  coordIndex [\n");
    for t in &mesh.triangles {
        s.push_str(&format!("   {}, {}, {}, -1,\n", t[0], t[1], t[2]));
    }
    s.push_str("  ]\n } } ] }\n");
    s
}

/// The built-in template, loaded once per test binary.
pub fn template() -> &'static morphface::register::Template {
    static T: std::sync::OnceLock<morphface::register::Template> = std::sync::OnceLock::new();
    T.get_or_init(|| morphface::register::Template::default_ict().unwrap())
}

/// The built-in ICT shape prior, loaded once per test binary.
pub fn prior() -> &'static morphface::model::prior::ShapePrior {
    static P: std::sync::OnceLock<morphface::model::prior::ShapePrior> = std::sync::OnceLock::new();
    P.get_or_init(|| morphface::model::prior::ShapePrior::default_ict().unwrap())
}

/// Runs the outside reader `tests/<script>` (h5py, eos-py) with `python` on
/// `args`, prints what it says and fails the test with its stderr when it fails.
pub fn python_check(python: &std::ffi::OsStr, script: &str, args: &[&std::path::Path]) {
    let out = std::process::Command::new(python)
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests").join(script))
        .args(args)
        .output()
        .unwrap();
    println!("{}", String::from_utf8_lossy(&out.stdout));
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
