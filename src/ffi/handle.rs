//! Handles: the opaque objects (`mf_mesh*`, `mf_model*`, `mf_fit*`,
//! `mf_template*`, `mf_registration*`, `mf_surface_index*`,
//! `mf_point_index*`) a C caller owns.
//!
//! Every entry point creates, borrows and frees them through these four
//! functions, so one rule holds for all of them: a handle is a `Box` handed
//! to the caller only when the call succeeds, borrowed for the length of one
//! call, and freed by its `*_destroy`, which accepts NULL and keeps a panic
//! in a destructor from unwinding into C. (Generic functions rather than a
//! macro: cbindgen reads the `extern "C"` items as written, so each
//! `*_destroy` stays a visible one-line function.)

use super::status::FfiError;

/// Hands `value` to the caller as a new handle through `out`.
pub(crate) fn give<T>(out: *mut *mut T, value: T) -> Result<(), FfiError> {
    if out.is_null() {
        return Err(FfiError::null("out"));
    }
    // SAFETY: `out` is non-NULL and, by every entry point's contract, writable.
    unsafe { *out = Box::into_raw(Box::new(value)) };
    Ok(())
}

/// Borrows a handle for one call, or names the argument that was NULL.
///
/// # Safety
/// `p` must be NULL or a live handle of this type.
pub(crate) unsafe fn borrow<'a, T>(p: *const T, name: &str) -> Result<&'a T, FfiError> {
    unsafe { p.as_ref() }.ok_or_else(|| FfiError::null(name))
}

/// Borrows a handle mutably for one call, or names the argument that was NULL.
///
/// # Safety
/// `p` must be NULL or a live handle of this type not otherwise borrowed.
pub(crate) unsafe fn borrow_mut<'a, T>(p: *mut T, name: &str) -> Result<&'a mut T, FfiError> {
    unsafe { p.as_mut() }.ok_or_else(|| FfiError::null(name))
}

/// Frees a handle the caller gives back; NULL is accepted.
///
/// # Safety
/// `p` must be NULL or a live handle from [`give`] of this type, not used again.
pub(crate) unsafe fn destroy<T>(p: *mut T) {
    if !p.is_null() {
        // A destructor that panics (a bug) must not unwind into C; the memory
        // it held is then leaked, which is all that can be done.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| drop(unsafe { Box::from_raw(p) })));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ffi::status::MF_ERROR_NULL_ARGUMENT;

    #[test]
    fn give_borrow_destroy() {
        let mut out: *mut Vec<u8> = std::ptr::null_mut();
        give(&mut out, vec![1, 2, 3]).unwrap();
        assert_eq!(unsafe { borrow(out, "v") }.unwrap(), &[1, 2, 3]);
        unsafe { borrow_mut(out, "v") }.unwrap().push(4);
        assert_eq!(unsafe { borrow(out, "v") }.unwrap().len(), 4);
        unsafe { destroy(out) };
        unsafe { destroy::<Vec<u8>>(std::ptr::null_mut()) };
    }

    #[test]
    fn null_arguments_are_named() {
        let e = give::<u8>(std::ptr::null_mut(), 1).unwrap_err();
        assert_eq!(e.status, MF_ERROR_NULL_ARGUMENT);
        let e = unsafe { borrow::<u8>(std::ptr::null(), "mesh") }.unwrap_err();
        assert!(e.message.contains("mesh"), "{}", e.message);
    }
}
