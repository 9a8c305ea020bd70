//! ABI and library versions.

use std::ffi::c_char;

/// The version of the C ABI. It changes whenever a declaration in
/// `morphface.h` changes incompatibly; the shared library's SONAME is
/// `libmorphface.so.<MF_ABI_VERSION>`.
pub const MF_ABI_VERSION: u32 = 1;
/// The library version, major part (also the crate version).
pub const MF_VERSION_MAJOR: u32 = 0;
/// The library version, minor part.
pub const MF_VERSION_MINOR: u32 = 1;
/// The library version, patch part.
pub const MF_VERSION_PATCH: u32 = 0;

const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");

/// The ABI version of the linked library; compare with `MF_ABI_VERSION` to
/// detect a header/library mismatch at run time.
#[unsafe(no_mangle)]
pub extern "C" fn mf_abi_version() -> u32 {
    MF_ABI_VERSION
}

/// The version of the linked library as a static string, `"MAJOR.MINOR.PATCH"`.
#[unsafe(no_mangle)]
pub extern "C" fn mf_version_string() -> *const c_char {
    VERSION.as_ptr() as *const c_char
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_macros_match_the_crate() {
        let want = format!("{MF_VERSION_MAJOR}.{MF_VERSION_MINOR}.{MF_VERSION_PATCH}");
        assert_eq!(want, env!("CARGO_PKG_VERSION"));
        let s = unsafe { std::ffi::CStr::from_ptr(mf_version_string()) };
        assert_eq!(s.to_str().unwrap(), want);
    }
}
