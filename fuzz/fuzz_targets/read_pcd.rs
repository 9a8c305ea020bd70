#![no_main]
//! The PCD reader on arbitrary bytes, and the triangulation of what it reads.

use morphface::mesh::cloud::{CloudOptions, triangulate};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(cloud) = morphface::io::pcd::read(data) else {
        return;
    };
    if let Some((w, h)) = cloud.grid {
        assert_eq!(w * h, cloud.positions.len(), "a grid that does not match the points");
    }
    if let Ok((mesh, report)) = triangulate(&cloud, &CloudOptions::default()) {
        mesh.validate_indices().expect("triangulation indices out of range");
        assert_eq!(mesh.vertex_count(), cloud.positions.len(), "the triangulation keeps every point");
        assert_eq!(report.triangles, mesh.triangle_count());
        assert!(mesh.triangles.iter().flatten().all(|&v| mesh.positions[v as usize].iter().all(|x| x.is_finite())));
    }
});
