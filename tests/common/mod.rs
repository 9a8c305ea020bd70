//! Shared helpers of the integration tests: where the real data lives.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data` beside the project (or `$MORPHFACE_DATA`). The real
/// scans are part of what the tests check, so a missing folder is a failure,
/// not a skip.
/// The data that ships with the project (`data/`: the template, its prior,
/// the real scans): present on every clone.
pub fn bundled_data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

pub fn data_dir() -> PathBuf {
    let dir = std::env::var_os("MORPHFACE_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    assert!(
        dir.join("README.md").exists(),
        "real face data not found at {} (set MORPHFACE_DATA)",
        dir.display()
    );
    dir
}

pub fn ict_npz() -> PathBuf {
    data_dir().join("ict-face/ict_face_only.npz")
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
