//! ABI and library versions.

/// The version of the C ABI. It changes whenever a declaration in
/// `morphface.h` changes incompatibly; the shared library's SONAME is
/// `libmorphface.so.<MF_ABI_VERSION>`.
pub const MF_ABI_VERSION: u32 = 1;
