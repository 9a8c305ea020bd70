//! Structures that grow between versions without breaking callers built
//! against an older or a newer header.
//!
//! Every versioned structure starts with `uint32_t struct_size`, the size of
//! the structure as the caller's header declares it. Fields are only ever
//! added at the end, so a caller's structure is a prefix of this library's
//! (an older caller) or this library's is a prefix of the caller's (a newer
//! caller). The rules, those of the Linux kernel's `copy_struct_from_user`
//! and libgit2's `*_options_init`:
//!
//! - `*_init(s, sizeof *s)` writes exactly the caller's size: this
//!   library's defaults for the fields it knows, zeros for the rest.
//! - An input structure is read as the caller's prefix, the fields it lacks
//!   taking their defaults. A longer one is accepted when the fields this
//!   library does not know are zero (unset), and refused otherwise.
//! - An output structure gets the fields that fit the caller's size; fields
//!   this library does not know are zeroed.

use super::status::FfiError;

/// The bytes of `struct_size` itself: the smallest structure there is.
const HEADER: usize = std::mem::size_of::<u32>();

/// No structure of this API will ever be this large: a larger
/// `struct_size` is an uninitialised one, refused before any byte past this
/// library's fields is touched.
const LARGEST: usize = 4096;

/// Checks a caller's `struct_size`.
fn check_size(name: &str, size: usize, how: &str) -> Result<(), FfiError> {
    if (HEADER..=LARGEST).contains(&size) {
        Ok(())
    } else {
        Err(FfiError::invalid(format!("{name}.struct_size is {size}: {how}")))
    }
}

/// A C structure whose first field is `uint32_t struct_size`.
///
/// # Safety
/// The implementing type must be `#[repr(C)]` with a `u32` first field, and
/// every bit pattern of its fields must be a valid value (numbers, raw and
/// optional function pointers).
pub unsafe trait Versioned: Copy {
    /// The C name, for messages.
    const NAME: &'static str;
}

/// Writes `value` (the library's defaults) into the caller's structure of
/// `size` bytes, zero-filling what lies beyond this library's fields, and
/// sets its `struct_size` to `size`.
///
/// # Safety
/// `out` NULL or writable for `size` bytes.
pub(crate) unsafe fn init<T: Versioned>(out: *mut T, size: u32, value: T) -> Result<(), FfiError> {
    if out.is_null() {
        return Err(FfiError::null(T::NAME));
    }
    let size = size as usize;
    check_size(T::NAME, size, &format!("pass sizeof({})", T::NAME))?;
    // SAFETY: the caller guarantees `size` writable bytes.
    unsafe { copy_prefix(out, value, size) };
    Ok(())
}

/// Reads the caller's structure, its missing fields from `defaults`.
///
/// # Safety
/// `input` non-NULL and readable for its `struct_size` bytes.
pub(crate) unsafe fn read<T: Versioned>(input: *const T, defaults: T) -> Result<T, FfiError> {
    if input.is_null() {
        return Err(FfiError::null(T::NAME));
    }
    // SAFETY: `struct_size` is the first field, always present.
    let size = unsafe { (input as *const u32).read() } as usize;
    let ours = std::mem::size_of::<T>();
    check_size(T::NAME, size, "initialise the structure with its *_init function")?;
    if size > ours {
        // SAFETY: the caller guarantees `size` readable bytes.
        let tail = unsafe { std::slice::from_raw_parts((input as *const u8).add(ours), size - ours) };
        if tail.iter().any(|&b| b != 0) {
            return Err(FfiError::invalid(format!(
                "{} is {size} bytes with fields set that this library ({ours} bytes, version {}) does not know: \
                 link a newer morphface or leave them zero",
                T::NAME,
                env!("CARGO_PKG_VERSION")
            )));
        }
    }
    let mut value = defaults;
    let n = size.min(ours);
    // SAFETY: both regions hold at least n bytes; every bit pattern of T's fields is valid.
    unsafe { std::ptr::copy_nonoverlapping(input as *const u8, &mut value as *mut T as *mut u8, n) };
    Ok(value)
}

/// Checks an output structure's `struct_size` before any work is done, so
/// that a bad one fails the call with nothing written (NULL passes: an
/// output the caller skips).
///
/// # Safety
/// `out` NULL or pointing to at least its `struct_size` field.
pub(crate) unsafe fn check_output<T: Versioned>(out: *const T) -> Result<(), FfiError> {
    if out.is_null() {
        return Ok(());
    }
    // SAFETY: `struct_size` is the first field, always present.
    let size = unsafe { (out as *const u32).read() } as usize;
    check_size(T::NAME, size, &format!("set it to sizeof({})", T::NAME))
}

/// The all-zero value: NULL pointers, zero counts (every structure's
/// "nothing given").
pub(crate) fn zeroed<T: Versioned>() -> T {
    // SAFETY: the trait's contract: every bit pattern of T's fields is valid.
    unsafe { std::mem::zeroed() }
}

/// Writes `value` into the caller's output structure, as much as its
/// `struct_size` holds; its `struct_size` is kept.
///
/// # Safety
/// `out` non-NULL and writable for its `struct_size` bytes.
pub(crate) unsafe fn write<T: Versioned>(out: *mut T, value: T) -> Result<(), FfiError> {
    if out.is_null() {
        return Err(FfiError::null(T::NAME));
    }
    // SAFETY: `struct_size` is the first field, always present.
    let size = unsafe { (out as *const u32).read() } as usize;
    check_size(T::NAME, size, &format!("set it to sizeof({})", T::NAME))?;
    // SAFETY: the caller guarantees `size` writable bytes.
    unsafe { copy_prefix(out, value, size) };
    Ok(())
}

/// Copies the first `size` bytes of `value` (zeros past its end) to `out`,
/// then stores `size` in its `struct_size`.
///
/// # Safety
/// `out` writable for `size` bytes, `size` >= 4.
unsafe fn copy_prefix<T: Versioned>(out: *mut T, value: T, size: usize) {
    let ours = std::mem::size_of::<T>();
    let n = size.min(ours);
    let bytes = out as *mut u8;
    // SAFETY: the caller guarantees `size` writable bytes; n <= size.
    unsafe {
        std::ptr::copy_nonoverlapping(&value as *const T as *const u8, bytes, n);
        if size > ours {
            std::ptr::write_bytes(bytes.add(ours), 0, size - ours);
        }
        (bytes as *mut u32).write_unaligned(size as u32);
    }
}

/// Marks C structures as versioned.
macro_rules! versioned {
    ($($t:ty),* $(,)?) => {
        $(
            // SAFETY: a #[repr(C)] structure of numbers and pointers whose first field is `u32 struct_size`.
            unsafe impl $crate::ffi::versioned::Versioned for $t {
                const NAME: &'static str = stringify!($t);
            }
        )*
    };
}
pub(crate) use versioned;

#[cfg(test)]
mod tests {
    use super::*;

    #[repr(C)]
    #[derive(Clone, Copy, Debug, PartialEq)]
    struct Demo {
        struct_size: u32,
        a: f64,
        b: f64,
    }
    versioned!(Demo);

    const DEFAULTS: Demo = Demo {
        struct_size: std::mem::size_of::<Demo>() as u32,
        a: 1.0,
        b: 2.0,
    };

    /// A caller's buffer, 8-aligned, `GARBAGE` everywhere.
    fn buffer() -> Vec<u64> {
        vec![0xABAB_ABAB_ABAB_ABAB; 16]
    }

    #[test]
    fn init_writes_exactly_the_callers_size() {
        let mut buf = buffer();
        let p = buf.as_mut_ptr() as *mut Demo;
        // An older caller: struct_size and `a` only (16 bytes).
        unsafe { init(p, 16, DEFAULTS) }.unwrap();
        let bytes: &[u8] = unsafe { std::slice::from_raw_parts(buf.as_ptr() as *const u8, 128) };
        assert_eq!(u32::from_ne_bytes(bytes[..4].try_into().unwrap()), 16);
        assert_eq!(f64::from_ne_bytes(bytes[8..16].try_into().unwrap()), 1.0);
        assert!(bytes[16..].iter().all(|&b| b == 0xAB));
        // A newer caller: 40 bytes, the unknown tail zeroed, nothing after it.
        let mut buf = buffer();
        unsafe { init(buf.as_mut_ptr() as *mut Demo, 40, DEFAULTS) }.unwrap();
        let bytes: &[u8] = unsafe { std::slice::from_raw_parts(buf.as_ptr() as *const u8, 128) };
        assert!(bytes[24..40].iter().all(|&b| b == 0));
        assert!(bytes[40..].iter().all(|&b| b == 0xAB));
        assert!(unsafe { init(buf.as_mut_ptr() as *mut Demo, 3, DEFAULTS) }.is_err());
        assert!(unsafe { init(std::ptr::null_mut::<Demo>(), 24, DEFAULTS) }.is_err());
    }

    #[test]
    fn read_takes_the_prefix_and_defaults_the_rest() {
        let mut buf = buffer();
        let p = buf.as_mut_ptr() as *mut Demo;
        unsafe {
            (p as *mut u32).write(16);
            (*p).a = 5.0;
        }
        let got = unsafe { read(p as *const Demo, DEFAULTS) }.unwrap();
        assert_eq!(
            (got.a, got.b),
            (5.0, 2.0),
            "b comes from the defaults, not the garbage after the prefix"
        );
        // Longer with a zero tail: accepted; with a set field: refused by name.
        buf[3] = 0;
        buf[4] = 0;
        unsafe { (p as *mut u32).write(40) };
        unsafe { (*p).b = 7.0 };
        let got = unsafe { read(p as *const Demo, DEFAULTS) }.unwrap();
        assert_eq!((got.a, got.b), (5.0, 7.0));
        buf[4] = 1;
        let e = unsafe { read(buf.as_ptr() as *const Demo, DEFAULTS) }.unwrap_err();
        assert!(format!("{e:?}").contains("Demo"), "{e:?}");
        // Unset and absurd sizes are refused before anything else is read.
        for size in [0u32, 2, 1 << 20] {
            unsafe { (buf.as_mut_ptr() as *mut u32).write(size) };
            assert!(
                unsafe { read(buf.as_ptr() as *const Demo, DEFAULTS) }.is_err(),
                "size {size}"
            );
        }
    }

    #[test]
    fn write_fills_what_fits_and_keeps_struct_size() {
        let value = Demo {
            struct_size: 0,
            a: 3.0,
            b: 4.0,
        };
        let mut buf = buffer();
        unsafe { (buf.as_mut_ptr() as *mut u32).write(16) };
        unsafe { write(buf.as_mut_ptr() as *mut Demo, value) }.unwrap();
        let bytes: &[u8] = unsafe { std::slice::from_raw_parts(buf.as_ptr() as *const u8, 128) };
        assert_eq!(u32::from_ne_bytes(bytes[..4].try_into().unwrap()), 16);
        assert_eq!(f64::from_ne_bytes(bytes[8..16].try_into().unwrap()), 3.0);
        assert!(bytes[16..].iter().all(|&b| b == 0xAB));
        assert!(unsafe { check_output(buf.as_ptr() as *const Demo) }.is_ok());
        unsafe { (buf.as_mut_ptr() as *mut u32).write(0) };
        assert!(unsafe { check_output(buf.as_ptr() as *const Demo) }.is_err());
        assert!(unsafe { check_output(std::ptr::null::<Demo>()) }.is_ok());
    }
}
