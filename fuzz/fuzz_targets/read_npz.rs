#![no_main]
//! The .npz loaders (native model, registration prior, ICT model and its
//! template) on arbitrary bytes, through a file as callers use them.

use std::io::Write;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("morphface-fuzz-{}.npz", std::process::id()));
    std::fs::File::create(&path)
        .and_then(|mut f| f.write_all(data))
        .expect("temporary file");
    if let Ok(m) = morphface::model::morphable::MorphableModel::load(&path) {
        // A model that loads can generate its mean face.
        let c = m.random_coefficients(1);
        let _ = m.instance(&c);
    }
    let _ = morphface::model::prior::ShapePrior::load(&path);
    let _ = morphface::model::ict::IctModel::load(&path);
    if let Ok((mesh, landmarks)) = morphface::io::npz::read_ict_template(&path) {
        mesh.validate_indices()
            .expect("the template reader returned indices out of range");
        assert!(landmarks.iter().all(|&v| (v as usize) < mesh.vertex_count()));
    }
});
