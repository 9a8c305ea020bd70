//! Status codes, the thread-local last-error message, and the panic
//! boundary that every entry point runs inside.

use crate::io::IoError;
use crate::mesh::MeshError;
use std::cell::RefCell;
use std::ffi::{CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// The result of every fallible call: `MF_OK` (0) or one of the `MF_ERROR_*`
/// codes. A plain integer, never an enum, so that any value a caller passes
/// back is defined.
#[allow(non_camel_case_types)]
pub type mf_status = i32;

/// Success.
pub const MF_OK: mf_status = 0;
/// A required pointer argument was NULL.
pub const MF_ERROR_NULL_ARGUMENT: mf_status = 1;
/// An argument is out of its documented range: an unknown enum value, a bad
/// stride, a count that does not match, an option out of range.
pub const MF_ERROR_INVALID_ARGUMENT: mf_status = 2;
/// An output buffer is smaller than the result; query the size first.
pub const MF_ERROR_BUFFER_TOO_SMALL: mf_status = 3;
/// The mesh is not valid for the operation: empty, an index out of range,
/// a non-finite coordinate.
pub const MF_ERROR_INVALID_MESH: mf_status = 4;
/// The mesh has a degenerate (zero-area) triangle where the operation needs
/// a proper one (cotangent weights, deformation gradients); repair it first.
pub const MF_ERROR_DEGENERATE: mf_status = 5;
/// The operating system refused a file operation (missing file, permission).
pub const MF_ERROR_IO: mf_status = 6;
/// A file's content is malformed or truncated.
pub const MF_ERROR_PARSE: mf_status = 7;
/// A format, variant or feature that is not supported.
pub const MF_ERROR_UNSUPPORTED: mf_status = 8;
/// Registration was cancelled by the progress callback.
pub const MF_ERROR_CANCELLED: mf_status = 9;
/// No template vertex found a correspondence: the scan does not overlap the
/// aligned template, or the correspondence rules rejected every candidate
/// (the message gives the count per rule).
pub const MF_ERROR_NO_OVERLAP: mf_status = 10;
/// The registration diverged (non-finite vertices) or its linear system was
/// singular; the message says which. Also a model fit whose normal
/// equations were singular or whose coefficients were not finite.
pub const MF_ERROR_NOT_CONVERGED: mf_status = 11;
/// A bug inside the library (a caught panic). The library state is still
/// valid, the call had no effect; please report it with the message.
pub const MF_ERROR_INTERNAL: mf_status = 99;

/// An error as the C ABI reports it: a status and a message. Every error
/// of the library converts into one (`From`), which is how the entry points
/// choose their status, and how other bindings (the Python package) mirror
/// the same statuses.
#[derive(Debug)]
pub struct FfiError {
    pub status: mf_status,
    pub message: String,
}

impl FfiError {
    pub fn new(status: mf_status, message: impl Into<String>) -> Self {
        FfiError {
            status,
            message: message.into(),
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        FfiError::new(MF_ERROR_INVALID_ARGUMENT, message)
    }

    pub fn null(argument: &str) -> Self {
        FfiError::new(MF_ERROR_NULL_ARGUMENT, format!("argument '{argument}' is NULL"))
    }
}

impl From<MeshError> for FfiError {
    fn from(e: MeshError) -> Self {
        let status = match e {
            MeshError::DegenerateTriangle { .. } => MF_ERROR_DEGENERATE,
            _ => MF_ERROR_INVALID_MESH,
        };
        FfiError::new(status, e.to_string())
    }
}

impl From<IoError> for FfiError {
    fn from(e: IoError) -> Self {
        let status = match e.root() {
            IoError::Os { .. } => MF_ERROR_IO,
            IoError::Malformed { .. } | IoError::Truncated { .. } => MF_ERROR_PARSE,
            IoError::Unsupported(_) => MF_ERROR_UNSUPPORTED,
            IoError::InvalidMesh(m) => FfiError::from(m.clone()).status,
            IoError::InFile { .. } => MF_ERROR_INTERNAL, // root() never returns InFile
        };
        FfiError::new(status, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    // try_with: during thread teardown the slot may be gone; never panic here,
    // this runs outside the panic boundary.
    let _ = LAST_ERROR.try_with(|e| {
        if let Ok(mut slot) = e.try_borrow_mut() {
            *slot = c;
        }
    });
}

/// Runs the body of an entry point: converts its error into a status and
/// the thread's last-error message, and a panic into `MF_ERROR_INTERNAL`,
/// so that no panic ever unwinds into C.
pub(crate) fn boundary(body: impl FnOnce() -> Result<(), FfiError>) -> mf_status {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => {
            set_last_error("");
            MF_OK
        }
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.status
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            set_last_error(&format!("internal error (please report): {what}"));
            MF_ERROR_INTERNAL
        }
    }
}

/// The message of the last call made on this thread: empty after a success,
/// a description of the problem after a failure. The pointer stays valid
/// until the next morphface call on the same thread; never free it.
#[unsafe(no_mangle)]
pub extern "C" fn mf_last_error_message() -> *const c_char {
    LAST_ERROR
        .try_with(|e| e.try_borrow().map(|s| s.as_ptr()).unwrap_or(c"".as_ptr()))
        .unwrap_or(c"".as_ptr())
}

/// A static name for a status code (`"MF_ERROR_PARSE"`, …), or
/// `"MF_UNKNOWN_STATUS"`. Never NULL; never free it.
#[unsafe(no_mangle)]
pub extern "C" fn mf_status_name(status: mf_status) -> *const c_char {
    let s: &'static [u8] = match status {
        MF_OK => b"MF_OK\0",
        MF_ERROR_NULL_ARGUMENT => b"MF_ERROR_NULL_ARGUMENT\0",
        MF_ERROR_INVALID_ARGUMENT => b"MF_ERROR_INVALID_ARGUMENT\0",
        MF_ERROR_BUFFER_TOO_SMALL => b"MF_ERROR_BUFFER_TOO_SMALL\0",
        MF_ERROR_INVALID_MESH => b"MF_ERROR_INVALID_MESH\0",
        MF_ERROR_DEGENERATE => b"MF_ERROR_DEGENERATE\0",
        MF_ERROR_IO => b"MF_ERROR_IO\0",
        MF_ERROR_PARSE => b"MF_ERROR_PARSE\0",
        MF_ERROR_UNSUPPORTED => b"MF_ERROR_UNSUPPORTED\0",
        MF_ERROR_CANCELLED => b"MF_ERROR_CANCELLED\0",
        MF_ERROR_NO_OVERLAP => b"MF_ERROR_NO_OVERLAP\0",
        MF_ERROR_NOT_CONVERGED => b"MF_ERROR_NOT_CONVERGED\0",
        MF_ERROR_INTERNAL => b"MF_ERROR_INTERNAL\0",
        _ => b"MF_UNKNOWN_STATUS\0",
    };
    s.as_ptr() as *const c_char
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last() -> String {
        unsafe { CStr::from_ptr(mf_last_error_message()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn panics_become_internal_errors() {
        let status = boundary(|| panic!("boom"));
        assert_eq!(status, MF_ERROR_INTERNAL);
        assert!(last().contains("boom"));
        assert_eq!(boundary(|| Ok(())), MF_OK);
        assert_eq!(last(), "");
        assert_eq!(boundary(|| Err(FfiError::null("mesh"))), MF_ERROR_NULL_ARGUMENT);
        assert_eq!(last(), "argument 'mesh' is NULL");
    }
}
