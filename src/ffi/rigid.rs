//! Similarity alignment and ICP.

use super::handle::borrow;
use super::out_ptr;
use super::spatial::mf_surface_index;
use super::status::{FfiError, MF_ERROR_DEGENERATE, boundary, mf_status};
use super::versioned::{self, versioned};
use super::views::{mf_points_buffer, mf_points_view, read_points, write_points};
use crate::rigid::icp::{IcpMetric, IcpOptions, IcpReport, icp};
use crate::rigid::{RigidError, Similarity, align_landmarks_robust, check_configuration, umeyama};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// `x ↦ scale · R x + t`, with `R` a proper rotation stored row-major
/// (`rotation[3 * row + column]`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_similarity {
    pub scale: f64,
    pub rotation: [f64; 9],
    pub translation: [f64; 3],
}

impl From<&Similarity> for mf_similarity {
    fn from(s: &Similarity) -> Self {
        let m = s.rotation.matrix();
        let mut rotation = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                rotation[3 * r + c] = m[(r, c)];
            }
        }
        mf_similarity {
            scale: s.scale,
            rotation,
            translation: [s.translation.x, s.translation.y, s.translation.z],
        }
    }
}

fn similarity_from(s: &mf_similarity) -> Result<Similarity, FfiError> {
    let m = Matrix3::from_row_slice(&s.rotation);
    let orthogonal = (m.transpose() * m - Matrix3::identity()).norm() < 1e-6 && m.determinant() > 0.0;
    let valid = orthogonal && s.scale > 0.0 && s.scale.is_finite() && s.translation.iter().all(|x| x.is_finite());
    if !valid {
        return Err(FfiError::invalid(
            "the similarity needs a proper rotation, a positive scale and a finite translation",
        ));
    }
    Ok(Similarity {
        scale: s.scale,
        rotation: Rotation3::from_matrix(&m),
        translation: Vector3::new(s.translation[0], s.translation[1], s.translation[2]),
    })
}

impl From<RigidError> for FfiError {
    fn from(e: RigidError) -> Self {
        let status = match e {
            RigidError::Degenerate(_) | RigidError::TooFewPoints { .. } => MF_ERROR_DEGENERATE,
            _ => super::status::MF_ERROR_INVALID_ARGUMENT,
        };
        FfiError::new(status, e.to_string())
    }
}

fn write_similarity(out: *mut mf_similarity, s: &Similarity) -> Result<(), FfiError> {
    let out = out_ptr(out, "out")?;
    unsafe { *out = mf_similarity::from(s) };
    Ok(())
}

/// The weighted least-squares similarity taking `src[i]` onto `dst[i]`
/// (Umeyama); `weights` NULL or one per pair; `with_scale` 0 for a rigid
/// motion. Pairs with a NaN point or zero weight are skipped.
/// `MF_ERROR_DEGENERATE` when fewer than 3 usable pairs remain or they are
/// collinear.
///
/// # Safety
/// Views as documented; `weights` NULL or `src.count` doubles; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_similarity_from_points(
    src: mf_points_view,
    dst: mf_points_view,
    weights: *const f64,
    with_scale: i32,
    out: *mut mf_similarity,
) -> mf_status {
    boundary(|| {
        out_ptr(out, "out")?;
        let s = unsafe { read_points(&src, "src") }?;
        let d = unsafe { read_points(&dst, "dst") }?;
        let w = if weights.is_null() {
            None
        } else {
            Some(unsafe { std::slice::from_raw_parts(weights, s.len()) })
        };
        write_similarity(out, &umeyama(&s, &d, w, with_scale != 0)?)
    })
}

/// Robust landmark alignment report. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_robust_alignment_report {
    pub struct_size: u32,
    /// Landmark pairs used in the final fit.
    pub inliers: usize,
    /// RMS residual of the inliers (target units).
    pub inlier_rms: f64,
    /// Robust estimate of the landmark noise (target units).
    pub noise_sigma: f64,
}

/// Aligns landmarks `src` onto `dst` ignoring wrong ones (least median of
/// squares, then a refit on the inliers). Missing landmarks are NaN.
/// `inlier_flags` (NULL or `src.count` bytes) receives 1 for each landmark
/// used; `report` may be NULL.
///
/// # Safety
/// Views as documented; outputs NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_similarity_from_landmarks_robust(
    src: mf_points_view,
    dst: mf_points_view,
    with_scale: i32,
    out: *mut mf_similarity,
    inlier_flags: *mut u8,
    report: *mut mf_robust_alignment_report,
) -> mf_status {
    boundary(|| {
        out_ptr(out, "out")?;
        unsafe { versioned::check_output(report) }?;
        let s = unsafe { read_points(&src, "src") }?;
        let d = unsafe { read_points(&dst, "dst") }?;
        let r = align_landmarks_robust(&s, &d, with_scale != 0)?;
        write_similarity(out, &r.transform)?;
        if !inlier_flags.is_null() {
            for (i, &f) in r.inliers.iter().enumerate() {
                unsafe { *inlier_flags.add(i) = f as u8 };
            }
        }
        if !report.is_null() {
            let value = mf_robust_alignment_report {
                struct_size: 0,
                inliers: r.inliers.iter().filter(|x| **x).count(),
                inlier_rms: r.inlier_rms,
                noise_sigma: r.noise_sigma,
            };
            unsafe { versioned::write(report, value) }?;
        }
        Ok(())
    })
}

/// Checks that landmarks can define a pose: `MF_OK`, or `MF_ERROR_DEGENERATE`
/// naming the problem (fewer than 3 present, coincident, collinear).
///
/// # Safety
/// `points` as documented.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_landmarks_check(points: mf_points_view) -> mf_status {
    boundary(|| {
        let p = unsafe { read_points(&points, "points") }?;
        Ok(check_configuration(&p)?)
    })
}

/// Applies a similarity to points: `out[i] = T(in[i])` (`out.count` at least `in.count`;
/// the two may be the same memory).
///
/// # Safety
/// `transform` valid; views as documented.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_similarity_apply(
    transform: *const mf_similarity,
    points: mf_points_view,
    out: mf_points_buffer,
) -> mf_status {
    boundary(|| {
        let t = similarity_from(unsafe { borrow(transform, "transform") }?)?;
        let p = unsafe { read_points(&points, "points") }?;
        unsafe { write_points(&out, p.iter().map(|q| t.apply(q)).map(|q| [q.x, q.y, q.z]), "out") }
    })
}

/// ICP metric.
pub const MF_ICP_POINT_TO_POINT: i32 = 0;
/// Point-to-plane ICP (the default: faster convergence on smooth surfaces).
pub const MF_ICP_POINT_TO_PLANE: i32 = 1;

/// ICP options; initialise with `mf_icp_options_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_icp_options {
    pub struct_size: u32,
    /// `MF_ICP_POINT_TO_POINT` or `MF_ICP_POINT_TO_PLANE`.
    pub metric: i32,
    /// Non-zero: estimate a scale too (point-to-point only).
    pub with_scale: i32,
    pub max_iterations: u32,
    /// Keep this fraction of the closest pairs, in (0, 1].
    pub trim_fraction: f64,
    /// Ignore pairs farther than this (target units); INFINITY: no limit.
    pub max_distance: f64,
    /// Stop when an update moves no point more than this fraction of the source's size.
    pub tolerance: f64,
}

/// What ICP did. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_icp_report {
    pub struct_size: u32,
    pub iterations: u32,
    /// RMS distance of the kept pairs (target units).
    pub rms: f64,
    pub inlier_fraction: f64,
    /// 1 when the tolerance was reached before `max_iterations`.
    pub converged: i32,
}

impl From<&IcpReport> for mf_icp_report {
    fn from(r: &IcpReport) -> Self {
        mf_icp_report {
            struct_size: 0,
            iterations: r.iterations as u32,
            rms: r.rms,
            inlier_fraction: r.inlier_fraction,
            converged: r.converged as i32,
        }
    }
}

versioned!(mf_robust_alignment_report, mf_icp_options, mf_icp_report);

/// The defaults of `mf_icp_options` (the whole structure of this version).
fn icp_options_defaults() -> mf_icp_options {
    let d = IcpOptions::default();
    mf_icp_options {
        struct_size: std::mem::size_of::<mf_icp_options>() as u32,
        metric: MF_ICP_POINT_TO_PLANE,
        with_scale: 0,
        max_iterations: d.max_iterations as u32,
        trim_fraction: d.trim_fraction,
        max_distance: d.max_distance,
        tolerance: d.tolerance,
    }
}

/// Initialises `options` (`struct_size`: `sizeof(mf_icp_options)` in the caller's header) with the defaults: point-to-plane, no scale, 100
/// iterations, no trimming, no distance limit, tolerance 1e-12.
///
/// # Safety
/// `options` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_icp_options_init(options: *mut mf_icp_options, struct_size: u32) -> mf_status {
    boundary(|| unsafe { versioned::init(options, struct_size, icp_options_defaults()) })
}

/// Deprecated (until 1.0): `mf_icp_options_init(options, sizeof *options)`, which
/// writes no more than the caller's structure holds.
///
/// # Safety
/// `options` NULL or writable for this version's `sizeof(mf_icp_options)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_icp_options_init(options, sizeof *options)")]
pub unsafe extern "C" fn mf_icp_options_default(options: *mut mf_icp_options) -> mf_status {
    unsafe { mf_icp_options_init(options, std::mem::size_of::<mf_icp_options>() as u32) }
}

/// Aligns `source` points onto the surface indexed by `target` with ICP,
/// starting from `initial` (NULL: identity). The result maps source to target.
///
/// # Safety
/// Handles and views valid; `options` NULL (defaults) or initialised;
/// `report` NULL or with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_icp(
    source: mf_points_view,
    target: *const mf_surface_index,
    options: *const mf_icp_options,
    initial: *const mf_similarity,
    out: *mut mf_similarity,
    report: *mut mf_icp_report,
) -> mf_status {
    boundary(|| {
        let t = &unsafe { borrow(target, "target") }?.index;
        out_ptr(out, "out")?;
        let opts = if options.is_null() {
            IcpOptions::default()
        } else {
            let o = unsafe { versioned::read(options, icp_options_defaults()) }?;
            IcpOptions {
                metric: match o.metric {
                    MF_ICP_POINT_TO_POINT => IcpMetric::PointToPoint,
                    MF_ICP_POINT_TO_PLANE => IcpMetric::PointToPlane,
                    m => return Err(FfiError::invalid(format!("unknown ICP metric {m}"))),
                },
                with_scale: o.with_scale != 0,
                max_iterations: o.max_iterations as usize,
                trim_fraction: o.trim_fraction,
                max_distance: o.max_distance,
                tolerance: o.tolerance,
            }
        };
        unsafe { versioned::check_output(report) }?;
        let start = if initial.is_null() {
            Similarity::identity()
        } else {
            similarity_from(unsafe { &*initial })?
        };
        let s = unsafe { read_points(&source, "source") }?;
        let r = icp(&s, t, &start, &opts)?;
        write_similarity(out, &r.transform)?;
        if !report.is_null() {
            let value = mf_icp_report::from(&r);
            unsafe { versioned::write(report, value) }?;
        }
        Ok(())
    })
}
