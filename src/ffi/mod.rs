//! The C ABI, declared in `include/morphface.h` (generated from this module
//! by cbindgen; do not edit the header by hand).
//!
//! Conventions, the same for every entry point:
//! - Fallible functions return an `mf_status` (`MF_OK` = 0); the message of
//!   the last call on the calling thread is `mf_last_error_message()`.
//! - No panic crosses the boundary: a bug becomes `MF_ERROR_INTERNAL`.
//! - Handles (`mf_mesh*`) are created by `*_create`/`*_load`/`*_clone`, owned
//!   by the caller and freed by the matching `*_destroy`, which accepts NULL.
//!   Outputs through `T** out` are written only on success.
//! - Buffers passed in (views, arrays, strings) are borrowed for the call
//!   only; the library never keeps a caller pointer.
//! - Output arrays follow one rule (see [`views`]): a capacity, the result
//!   written at the start, `MF_ERROR_BUFFER_TOO_SMALL` writing nothing when
//!   short, NULL for an output not wanted, and a count output wherever the
//!   size is not known in advance (a first call with NULL arrays sizes them).
//! - Handles are created, borrowed and freed through `handle`; accessors
//!   of what a handle holds are named `mf_<handle>_get_<what>`.
//! - Units are those of the data (no rescaling); coordinates are
//!   right-handed; triangles counter-clockwise around their normal.
//! - Versioned structures start with `uint32_t struct_size`, the size the
//!   caller's header gives them: options are initialised with
//!   `mf_*_init(&o, sizeof o)`, reports get `r.struct_size = sizeof r`. A
//!   caller built against an older header (a shorter structure) or a newer
//!   one (a longer structure whose unknown fields are zero) works with this
//!   library; see [`versioned`].

pub(crate) mod handle;
pub mod landmarks;
pub mod mesh;
pub mod model;
pub mod register;
pub mod rigid;
pub mod spatial;
pub mod status;
pub mod version;
pub mod versioned;
pub mod views;

use status::FfiError;
use std::ffi::{CStr, c_char};
use std::path::PathBuf;

/// Checks an output pointer.
pub(crate) fn out_ptr<T>(p: *mut T, name: &str) -> Result<*mut T, FfiError> {
    if p.is_null() { Err(FfiError::null(name)) } else { Ok(p) }
}

/// A file path from a NUL-terminated string (bytes taken as they are on Unix).
///
/// # Safety
/// `p` must be NULL or a NUL-terminated string.
pub(crate) unsafe fn c_path(p: *const c_char, name: &str) -> Result<PathBuf, FfiError> {
    if p.is_null() {
        return Err(FfiError::null(name));
    }
    let bytes = unsafe { CStr::from_ptr(p) }.to_bytes();
    if bytes.is_empty() {
        return Err(FfiError::invalid(format!("argument '{name}' is an empty path")));
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        let s = std::str::from_utf8(bytes).map_err(|_| FfiError::invalid(format!("argument '{name}' is not UTF-8")))?;
        Ok(PathBuf::from(s))
    }
}
