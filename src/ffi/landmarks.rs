//! Landmark files.

use super::status::{FfiError, MF_ERROR_BUFFER_TOO_SMALL, boundary, mf_status};
use super::{c_path, out_ptr};
use crate::io::landmarks::read_landmarks;
use std::ffi::c_char;

/// Reads a landmark file (plain `x y z` text, MeshLab `.pp`, Bosphorus
/// `.lm3`, BU-3DFE `.bnd`; chosen by the extension) in two steps: with
/// `xyz` NULL, `*count` receives the number of points; then with `xyz`
/// holding `3 * capacity` doubles, the points are written as x, y, z
/// triples, a missing landmark as three NaNs, and `*count` is set again.
///
/// # Safety
/// `path` NUL-terminated; `xyz` NULL or writable for `3 * capacity` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_landmarks_load(
    path: *const c_char,
    xyz: *mut f64,
    capacity: usize,
    count: *mut usize,
) -> mf_status {
    boundary(|| {
        let count = out_ptr(count, "count")?;
        let path = unsafe { c_path(path, "path") }?;
        let l = read_landmarks(&path)?;
        unsafe { *count = l.points.len() };
        if xyz.is_null() {
            return Ok(());
        }
        if capacity < l.points.len() {
            return Err(FfiError::new(
                MF_ERROR_BUFFER_TOO_SMALL,
                format!("room for {capacity} landmarks, the file has {}", l.points.len()),
            ));
        }
        for (i, p) in l.points.iter().enumerate() {
            for a in 0..3 {
                // SAFETY: the caller guarantees 3 * capacity doubles.
                unsafe { *xyz.add(3 * i + a) = p[a] };
            }
        }
        Ok(())
    })
}
