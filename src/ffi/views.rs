//! Strided views of caller-owned memory: points (3 scalars each) and
//! triangles (3 indices each), read or written in place, so that PCL
//! `PointXYZ` arrays (16-byte stride), OpenCV `CV_32FC3`/`CV_64FC3` matrices
//! and Eigen row- or column-major `N × 3` matrices need no copy on the
//! caller's side.
//!
//! Point `i`, coordinate `c` lives at byte offset
//! `i * point_stride + c * coord_stride` from `data`. Interleaved `xyz`
//! doubles: `point_stride = 24, coord_stride = 8`. A column-major Eigen
//! `N × 3` matrix of doubles: `point_stride = 8, coord_stride = 8 N`. The
//! addressed elements must not overlap. No alignment is required.
//!
//! Every output of the C API follows one rule, implemented here by
//! `OutArray` and the `write_*` functions:
//! - an array comes with its capacity in elements (a `count`/`*_capacity`
//!   argument, or a buffer's `count`), except an array with one entry per
//!   element of an input of the same call (one per query), whose length is
//!   that input's;
//! - the library writes the result's `n` entries at the start of the array;
//!   a capacity below `n` is `MF_ERROR_BUFFER_TOO_SMALL`, and then none of
//!   the call's arrays is written;
//! - a NULL array (a buffer with NULL `data`) is an output not wanted: it is
//!   skipped, never an error;
//! - where `n` cannot be known before the call from the handle's counts, the
//!   function returns it through a `size_t *` count, set also when the arrays
//!   are NULL or short: a first call with NULL arrays sizes them.

use super::status::{FfiError, MF_ERROR_BUFFER_TOO_SMALL};
use nalgebra::Point3;
use std::ffi::c_void;

/// The scalar type of a points view.
#[allow(non_camel_case_types)]
pub type mf_scalar_type = i32;
/// `float` (IEEE 754 binary32).
pub const MF_SCALAR_FLOAT32: mf_scalar_type = 1;
/// `double` (IEEE 754 binary64).
pub const MF_SCALAR_FLOAT64: mf_scalar_type = 2;

/// The index type of a triangles view.
#[allow(non_camel_case_types)]
pub type mf_index_type = i32;
/// `uint32_t` indices.
pub const MF_INDEX_UINT32: mf_index_type = 1;
/// `int32_t` indices (negative values are rejected).
pub const MF_INDEX_INT32: mf_index_type = 2;

/// Read-only view of `count` points of 3 scalars. Borrowed for the duration
/// of the call only: the library never keeps the pointer.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_points_view {
    /// Address of coordinate x of point 0 (may be NULL only when `count` is 0).
    pub data: *const c_void,
    /// Number of points.
    pub count: usize,
    /// Bytes from a point to the next.
    pub point_stride: usize,
    /// Bytes from a point's x to its y, and from y to z.
    pub coord_stride: usize,
    /// `MF_SCALAR_FLOAT32` or `MF_SCALAR_FLOAT64`.
    pub scalar_type: mf_scalar_type,
}

/// Writable view of `count` points of 3 scalars, laid out as in
/// `mf_points_view`; borrowed for the duration of the call.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_points_buffer {
    pub data: *mut c_void,
    pub count: usize,
    pub point_stride: usize,
    pub coord_stride: usize,
    pub scalar_type: mf_scalar_type,
}

/// Read-only view of `count` triangles of 3 vertex indices each: triangle
/// `t`, corner `k` at byte offset `t * triangle_stride + k * index_stride`.
/// Packed `uint32_t[count][3]`: `triangle_stride = 12, index_stride = 4`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_indices_view {
    pub data: *const c_void,
    pub count: usize,
    pub triangle_stride: usize,
    pub index_stride: usize,
    /// `MF_INDEX_UINT32` or `MF_INDEX_INT32`.
    pub index_type: mf_index_type,
}

/// Writable view of `count` triangles, laid out as in `mf_indices_view`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_indices_buffer {
    pub data: *mut c_void,
    pub count: usize,
    pub triangle_stride: usize,
    pub index_stride: usize,
    pub index_type: mf_index_type,
}

/// A checked layout of `count` items of 3 elements of `size` bytes.
struct Layout {
    count: usize,
    item_stride: usize,
    element_stride: usize,
}

impl Layout {
    /// Checks strides, overflow and overlap. `what` names the view in errors.
    fn new(
        what: &str,
        data_null: bool,
        count: usize,
        item_stride: usize,
        element_stride: usize,
        size: usize,
    ) -> Result<Layout, FfiError> {
        if count == 0 {
            return Ok(Layout {
                count,
                item_stride,
                element_stride,
            });
        }
        if data_null {
            return Err(FfiError::null(&format!("{what}.data")));
        }
        if item_stride == 0 || element_stride == 0 {
            return Err(FfiError::invalid(format!(
                "{what}: strides must be non-zero (point/triangle stride {item_stride}, coordinate/index stride {element_stride})"
            )));
        }
        // The last element must be addressable.
        (count - 1)
            .checked_mul(item_stride)
            .and_then(|a| element_stride.checked_mul(2).and_then(|b| a.checked_add(b)))
            .and_then(|a| a.checked_add(size))
            .filter(|&a| a <= isize::MAX as usize)
            .ok_or_else(|| {
                FfiError::invalid(format!(
                    "{what}: count {count} with stride {item_stride} overflows the address space"
                ))
            })?;
        // Interleaved: the 3 elements fit within one item stride; planar: each
        // of the 3 planes holds all items before the next one starts.
        let interleaved = element_stride >= size && item_stride >= 2 * element_stride + size;
        let planar = item_stride >= size && element_stride >= (count - 1) * item_stride + size;
        if !(interleaved || planar) {
            return Err(FfiError::invalid(format!(
                "{what}: strides {item_stride}/{element_stride} make elements of {size} bytes overlap"
            )));
        }
        Ok(Layout {
            count,
            item_stride,
            element_stride,
        })
    }

    #[inline]
    fn offset(&self, item: usize, element: usize) -> usize {
        item * self.item_stride + element * self.element_stride
    }
}

fn scalar_size(t: mf_scalar_type, what: &str) -> Result<usize, FfiError> {
    match t {
        MF_SCALAR_FLOAT32 => Ok(4),
        MF_SCALAR_FLOAT64 => Ok(8),
        other => Err(FfiError::invalid(format!(
            "{what}.scalar_type {other} is neither MF_SCALAR_FLOAT32 nor MF_SCALAR_FLOAT64"
        ))),
    }
}

fn index_size(t: mf_index_type, what: &str) -> Result<usize, FfiError> {
    match t {
        MF_INDEX_UINT32 | MF_INDEX_INT32 => Ok(4),
        other => Err(FfiError::invalid(format!(
            "{what}.index_type {other} is neither MF_INDEX_UINT32 nor MF_INDEX_INT32"
        ))),
    }
}

/// Copies the points out of a view.
///
/// # Safety
/// The view must describe readable memory as documented.
pub(crate) unsafe fn read_points(view: &mf_points_view, what: &str) -> Result<Vec<Point3<f64>>, FfiError> {
    let size = scalar_size(view.scalar_type, what)?;
    let layout = Layout::new(
        what,
        view.data.is_null(),
        view.count,
        view.point_stride,
        view.coord_stride,
        size,
    )?;
    let base = view.data as *const u8;
    let mut out = Vec::with_capacity(layout.count);
    for i in 0..layout.count {
        let mut p = [0.0f64; 3];
        for (c, x) in p.iter_mut().enumerate() {
            // SAFETY: the caller guarantees the documented layout; Layout checked overflow.
            let at = unsafe { base.add(layout.offset(i, c)) };
            *x = unsafe {
                if size == 4 {
                    (at as *const f32).read_unaligned() as f64
                } else {
                    (at as *const f64).read_unaligned()
                }
            };
        }
        out.push(Point3::from(p));
    }
    Ok(out)
}

/// Writes points at the start of a buffer of at least `points.len()`
/// (NULL `data`: not wanted).
///
/// # Safety
/// The buffer must describe writable memory as documented.
pub(crate) unsafe fn write_points<'a>(
    buffer: &mf_points_buffer,
    points: impl ExactSizeIterator<Item = [f64; 3]> + 'a,
    what: &str,
) -> Result<(), FfiError> {
    let size = scalar_size(buffer.scalar_type, what)?;
    if buffer.data.is_null() {
        return Ok(());
    }
    if buffer.count < points.len() {
        return Err(too_small(
            &format!("{what}.count"),
            buffer.count,
            points.len(),
            "points",
        ));
    }
    let layout = Layout::new(
        what,
        buffer.data.is_null(),
        buffer.count,
        buffer.point_stride,
        buffer.coord_stride,
        size,
    )?;
    let base = buffer.data as *mut u8;
    for (i, p) in points.enumerate() {
        for (c, &x) in p.iter().enumerate() {
            // SAFETY: as in read_points.
            unsafe {
                let at = base.add(layout.offset(i, c));
                if size == 4 {
                    (at as *mut f32).write_unaligned(x as f32)
                } else {
                    (at as *mut f64).write_unaligned(x)
                }
            }
        }
    }
    Ok(())
}

/// Copies the triangles out of a view, rejecting negative indices.
///
/// # Safety
/// The view must describe readable memory as documented.
pub(crate) unsafe fn read_triangles(view: &mf_indices_view, what: &str) -> Result<Vec<[u32; 3]>, FfiError> {
    let size = index_size(view.index_type, what)?;
    let layout = Layout::new(
        what,
        view.data.is_null(),
        view.count,
        view.triangle_stride,
        view.index_stride,
        size,
    )?;
    let base = view.data as *const u8;
    let mut out = Vec::with_capacity(layout.count);
    for t in 0..layout.count {
        let mut tri = [0u32; 3];
        for (k, v) in tri.iter_mut().enumerate() {
            // SAFETY: as in read_points.
            let raw = unsafe { (base.add(layout.offset(t, k)) as *const u32).read_unaligned() };
            if view.index_type == MF_INDEX_INT32 && (raw as i32) < 0 {
                return Err(FfiError::new(
                    super::status::MF_ERROR_INVALID_MESH,
                    format!("triangle {t} has the negative vertex index {}", raw as i32),
                ));
            }
            *v = raw;
        }
        out.push(tri);
    }
    Ok(out)
}

/// Writes triangles at the start of a buffer of at least `triangles.len()`
/// (NULL `data`: not wanted).
///
/// # Safety
/// The buffer must describe writable memory as documented.
pub(crate) unsafe fn write_triangles(
    buffer: &mf_indices_buffer,
    triangles: &[[u32; 3]],
    what: &str,
) -> Result<(), FfiError> {
    let size = index_size(buffer.index_type, what)?;
    if buffer.data.is_null() {
        return Ok(());
    }
    if buffer.count < triangles.len() {
        return Err(too_small(
            &format!("{what}.count"),
            buffer.count,
            triangles.len(),
            "triangles",
        ));
    }
    if buffer.index_type == MF_INDEX_INT32 && triangles.iter().flatten().any(|&i| i > i32::MAX as u32) {
        return Err(FfiError::invalid(format!(
            "{what}: an index exceeds INT32_MAX; use MF_INDEX_UINT32"
        )));
    }
    let layout = Layout::new(
        what,
        buffer.data.is_null(),
        buffer.count,
        buffer.triangle_stride,
        buffer.index_stride,
        size,
    )?;
    let base = buffer.data as *mut u8;
    for (t, tri) in triangles.iter().enumerate() {
        for (k, &v) in tri.iter().enumerate() {
            // SAFETY: as in read_points.
            unsafe { (base.add(layout.offset(t, k)) as *mut u32).write_unaligned(v) };
        }
    }
    Ok(())
}

fn too_small(what: &str, capacity: usize, needed: usize, items: &str) -> FfiError {
    FfiError::new(
        MF_ERROR_BUFFER_TOO_SMALL,
        format!("{what}: room for {capacity} {items}, {needed} to write"),
    )
}

/// One output array of the caller, with its capacity in elements; NULL is an
/// output not wanted. A call with several arrays checks them all before it
/// writes any, so that a short one leaves every array untouched.
pub(crate) struct OutArray<'a, T> {
    ptr: *mut T,
    capacity: usize,
    name: &'a str,
}

impl<'a, T: Copy> OutArray<'a, T> {
    /// `name` names the argument in errors.
    pub(crate) fn new(ptr: *mut T, capacity: usize, name: &'a str) -> Self {
        OutArray { ptr, capacity, name }
    }

    /// `MF_ERROR_BUFFER_TOO_SMALL` when the array is there but cannot hold `n` values.
    pub(crate) fn check(&self, n: usize) -> Result<(), FfiError> {
        if !self.ptr.is_null() && self.capacity < n {
            return Err(too_small(self.name, self.capacity, n, "values"));
        }
        Ok(())
    }

    /// Writes `values` at the start of the array (nothing when NULL, never
    /// past the capacity). Call [`check`](Self::check) first.
    ///
    /// # Safety
    /// A non-NULL array must be writable for its capacity.
    pub(crate) unsafe fn write(&self, values: impl IntoIterator<Item = T>) {
        if self.ptr.is_null() {
            return;
        }
        for (i, v) in values.into_iter().take(self.capacity).enumerate() {
            // SAFETY: i < capacity, which the caller guarantees writable.
            unsafe { self.ptr.add(i).write(v) };
        }
    }

    /// [`check`](Self::check), then [`write`](Self::write): for an array
    /// that is its call's only output.
    ///
    /// # Safety
    /// As for `write`.
    pub(crate) unsafe fn fill(&self, values: &[T]) -> Result<(), FfiError> {
        self.check(values.len())?;
        unsafe { self.write(values.iter().copied()) };
        Ok(())
    }
}

/// Writes an array with one entry per element of the call's input (one per
/// query, so no capacity argument), unless it is NULL (not wanted).
///
/// # Safety
/// `out` NULL or writable for as many entries as `values` yields.
pub(crate) unsafe fn write_per_input<T>(out: *mut T, values: impl Iterator<Item = T>) {
    if out.is_null() {
        return;
    }
    for (i, v) in values.enumerate() {
        // SAFETY: the caller's array has one entry per input element.
        unsafe { out.add(i).write(v) };
    }
}

/// Sets a count output unless it is NULL (not wanted).
///
/// # Safety
/// `p` NULL or writable.
pub(crate) unsafe fn set_count(p: *mut usize, n: usize) {
    if !p.is_null() {
        unsafe { *p = n };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pcl_like_stride_and_column_major() {
        // PointXYZ: x y z padding, floats.
        let cloud: Vec<[f32; 4]> = vec![[1.0, 2.0, 3.0, 0.0], [4.0, 5.0, 6.0, 0.0]];
        let v = mf_points_view {
            data: cloud.as_ptr() as *const c_void,
            count: 2,
            point_stride: 16,
            coord_stride: 4,
            scalar_type: MF_SCALAR_FLOAT32,
        };
        let p = unsafe { read_points(&v, "v") }.unwrap();
        assert_eq!(p[1], Point3::new(4.0, 5.0, 6.0));
        // Column-major 2 x 3 doubles: x0 x1 y0 y1 z0 z1.
        let cm = [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0];
        let v = mf_points_view {
            data: cm.as_ptr() as *const c_void,
            count: 2,
            point_stride: 8,
            coord_stride: 16,
            scalar_type: MF_SCALAR_FLOAT64,
        };
        assert_eq!(unsafe { read_points(&v, "v") }.unwrap(), p);
    }

    #[test]
    fn bad_layouts_are_rejected() {
        let data = [0.0f64; 9];
        let base = mf_points_view {
            data: data.as_ptr() as *const c_void,
            count: 3,
            point_stride: 24,
            coord_stride: 8,
            scalar_type: MF_SCALAR_FLOAT64,
        };
        let cases = [
            mf_points_view {
                point_stride: 0,
                ..base
            },
            mf_points_view {
                coord_stride: 0,
                ..base
            },
            mf_points_view {
                point_stride: 16,
                ..base
            },
            mf_points_view { scalar_type: 7, ..base },
            mf_points_view {
                data: std::ptr::null(),
                ..base
            },
            mf_points_view {
                count: usize::MAX,
                ..base
            },
        ];
        for v in cases {
            assert!(unsafe { read_points(&v, "v") }.is_err(), "{v:?}");
        }
        let idx = [0i32, 1, -2];
        let t = mf_indices_view {
            data: idx.as_ptr() as *const c_void,
            count: 1,
            triangle_stride: 12,
            index_stride: 4,
            index_type: MF_INDEX_INT32,
        };
        let err = unsafe { read_triangles(&t, "t") }.unwrap_err();
        assert!(err.message.contains("negative vertex index -2"));
    }

    #[test]
    fn output_arrays_follow_one_rule() {
        let mut a = [0.0f64; 4];
        let out = OutArray::new(a.as_mut_ptr(), 4, "a");
        // Room for more than needed: the start is written.
        unsafe { out.fill(&[1.0, 2.0]) }.unwrap();
        assert_eq!(a, [1.0, 2.0, 0.0, 0.0]);
        // Too small: an error naming the array, nothing written.
        let short = OutArray::new(a.as_mut_ptr(), 1, "short");
        let e = unsafe { short.fill(&[9.0, 9.0]) }.unwrap_err();
        assert_eq!(e.status, MF_ERROR_BUFFER_TOO_SMALL);
        assert!(
            e.message.contains("short") && e.message.contains("room for 1"),
            "{}",
            e.message
        );
        assert_eq!(a[0], 1.0);
        // NULL: not wanted.
        unsafe { OutArray::<f64>::new(std::ptr::null_mut(), 0, "none").fill(&[1.0]) }.unwrap();
        // A larger points buffer takes the points at its start; NULL data is skipped.
        let mut p = [0.0f64; 9];
        let buffer = mf_points_buffer {
            data: p.as_mut_ptr() as *mut c_void,
            count: 3,
            point_stride: 24,
            coord_stride: 8,
            scalar_type: MF_SCALAR_FLOAT64,
        };
        unsafe { write_points(&buffer, [[1.0, 2.0, 3.0]].into_iter(), "b") }.unwrap();
        assert_eq!(p[..4], [1.0, 2.0, 3.0, 0.0]);
        let small = mf_points_buffer { count: 0, ..buffer };
        assert_eq!(
            unsafe { write_points(&small, [[1.0, 2.0, 3.0]].into_iter(), "b") }
                .unwrap_err()
                .status,
            MF_ERROR_BUFFER_TOO_SMALL
        );
        let none = mf_points_buffer {
            data: std::ptr::null_mut(),
            ..buffer
        };
        unsafe { write_points(&none, [[1.0, 2.0, 3.0]].into_iter(), "b") }.unwrap();
    }
}
