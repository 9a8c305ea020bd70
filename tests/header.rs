//! `include/morphface.h` must be what cbindgen generates from the code now.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn header_is_up_to_date() {
    if std::env::var_os("MORPHFACE_SKIP_HEADER_CHECK").is_some() {
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("morphface-header-{}.h", std::process::id()));
    let status = Command::new("cbindgen")
        .current_dir(&root)
        .args(["--quiet", "--config", "cbindgen.toml", "--output"])
        .arg(&out)
        .status()
        .expect("cbindgen is not installed: `cargo install --locked cbindgen@0.29.4` (the README's test command does), or set MORPHFACE_SKIP_HEADER_CHECK=1");
    assert!(status.success(), "cbindgen failed");
    let generated = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let committed = std::fs::read_to_string(root.join("include/morphface.h")).unwrap();
    assert!(
        generated == committed,
        "include/morphface.h is out of date: run `cbindgen --config cbindgen.toml --output include/morphface.h`"
    );
}
