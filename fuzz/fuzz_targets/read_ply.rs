#![no_main]
//! The ply reader on arbitrary bytes.

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::check_mesh_reader(data, morphface::io::Format::Ply);
});
