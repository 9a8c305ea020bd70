//! Landmark files.

use super::status::{FfiError, boundary, mf_status};
use super::views::{OutArray, set_count};
use super::{c_path, out_ptr};
use crate::face;
use crate::io::landmarks::read_landmarks;
use nalgebra::Point3;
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
        let path = unsafe { c_path(path, "path") }?;
        let l = read_landmarks(&path)?;
        unsafe { set_count(count, l.points.len()) };
        let xyz = OutArray::new(xyz, capacity.saturating_mul(3), "xyz (3 doubles per landmark)");
        xyz.check(3 * l.points.len())?;
        unsafe { xyz.write(l.points.iter().flat_map(|p| [p.x, p.y, p.z])) };
        Ok(())
    })
}

/// Reads `count` points (x, y, z triples) from `xyz`.
///
/// # Safety
/// `xyz` readable for `3 * count` doubles when non-NULL.
unsafe fn points(xyz: *const f64, count: usize) -> Result<Vec<Point3<f64>>, FfiError> {
    if xyz.is_null() {
        return Err(FfiError::null("xyz"));
    }
    // SAFETY: the caller guarantees 3 * count doubles.
    let v = unsafe { std::slice::from_raw_parts(xyz, 3 * count) };
    Ok(v.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect())
}

/// The landmarks in the iBUG 68-point order: `count` 68 (copied) or 51
/// (iBUG 17-67, as many annotation tools give them: the jaw line 0-16
/// becomes NaN). `xyz` holds `3 * count` doubles, `out68` receives
/// `3 * 68`; any other count is `MF_ERROR_INVALID_ARGUMENT`.
///
/// # Safety
/// `xyz` readable for `3 * count` doubles; `out68` writable for `3 * 68`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_landmarks_to_68(xyz: *const f64, count: usize, out68: *mut f64) -> mf_status {
    boundary(|| {
        let out68 = out_ptr(out68, "out68")?;
        if count != face::LANDMARKS && count != face::LANDMARKS_WITHOUT_JAW {
            return Err(FfiError::invalid(format!(
                "count is {count}: give {} iBUG landmarks or {} (17-67, without the jaw line)",
                face::LANDMARKS,
                face::LANDMARKS_WITHOUT_JAW
            )));
        }
        let full = face::to_68(&unsafe { points(xyz, count) }?).expect("68 or 51 points");
        // SAFETY: the caller guarantees 3 * 68 doubles.
        let out = unsafe { std::slice::from_raw_parts_mut(out68, 3 * face::LANDMARKS) };
        for (o, p) in out.chunks_exact_mut(3).zip(&full) {
            o.copy_from_slice(&[p.x, p.y, p.z]);
        }
        Ok(())
    })
}

/// The inter-ocular distance of 68 iBUG landmarks (`3 * 68` doubles):
/// between the centroids of the eyes (points 36-41 and 42-47), the unit of
/// the paper's error figures. NaN when one of those points is missing.
///
/// # Safety
/// `xyz68` readable for `3 * 68` doubles; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_landmarks_inter_ocular_distance(xyz68: *const f64, out: *mut f64) -> mf_status {
    boundary(|| {
        let out = out_ptr(out, "out")?;
        let p = unsafe { points(xyz68, face::LANDMARKS) }?;
        unsafe { *out = face::inter_ocular_distance(&p) };
        Ok(())
    })
}
