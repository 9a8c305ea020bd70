//! Gives the shared library a SONAME tied to the C ABI version
//! (`libmorphface.so.<MF_ABI_VERSION>`), so that consumers link against the
//! ABI name and not the unversioned development symlink. The version is read
//! from `src/ffi/version.rs`, its single source of truth.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/ffi/version.rs");
    let source = std::fs::read_to_string("src/ffi/version.rs").expect("src/ffi/version.rs");
    let abi = source
        .lines()
        .find_map(|line| line.trim().strip_prefix("pub const MF_ABI_VERSION: u32 = "))
        .and_then(|rest| rest.trim_end_matches(';').trim().parse::<u32>().ok())
        .expect("MF_ABI_VERSION in src/ffi/version.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libmorphface.so.{abi}");
    }
}
