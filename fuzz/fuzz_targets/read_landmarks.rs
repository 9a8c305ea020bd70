#![no_main]
//! The landmark readers (text, MeshLab .pp, Bosphorus .lm3, BU-3DFE .bnd) on
//! arbitrary bytes; the first byte picks the format.

use morphface::io::landmarks::{LandmarkFormat, read_landmarks_from};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let format = [
        LandmarkFormat::Text,
        LandmarkFormat::PickedPoints,
        LandmarkFormat::Bosphorus,
        LandmarkFormat::Bu3dfe,
    ][which as usize % 4];
    if let Ok(l) = read_landmarks_from(std::io::Cursor::new(rest), format) {
        assert!(l.present_count() <= l.points.len());
        for i in 0..l.points.len() {
            assert_eq!(l.is_present(i), l.points[i].iter().all(|x| x.is_finite()));
        }
    }
});
