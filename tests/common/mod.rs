//! Shared helpers of the integration tests: where the real data lives.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data` beside the project (or `$MORPHFACE_DATA`). The real
/// scans are part of what the tests check, so a missing folder is a failure,
/// not a skip.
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
    let d = data_dir().join("scans");
    vec![
        ("james", d.join("james/james.obj")),
        ("flame-demo", d.join("flame-demo/scan.ply")),
        ("nricp-source", d.join("nricp/faceSource.ply")),
        ("nricp-target", d.join("nricp/faceTarget.ply")),
        ("nricp-missing", d.join("nricp/faceTargetMissing.ply")),
    ]
}
