//! The C ABI.
pub mod version;
