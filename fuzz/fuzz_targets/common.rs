//! What every mesh-reader target checks: reading never panics; what it
//! returns is a structurally valid mesh; the mesh writes and reads back
//! with its triangles; and the mesh operations answer it without panicking.

use morphface::io::{Format, WriteOptions, read_mesh_from, write_mesh_to};
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use morphface::mesh::repair::{RepairOptions, repair};
use morphface::mesh::{geometry, topology};
use std::io::Cursor;

pub fn check_mesh_reader(data: &[u8], format: Format) {
    let Ok(mesh) = read_mesh_from(Cursor::new(data), format) else {
        return;
    };
    mesh.validate_indices().expect("a reader returned indices out of range");
    assert!(mesh.vertex_count() > 0, "a reader returned a mesh without vertices");
    if format != Format::Wrl {
        for binary in [false, true] {
            let mut out = Vec::new();
            let options = WriteOptions {
                binary,
                single_precision: false,
            };
            write_mesh_to(&mut out, &mesh, format, options).expect("a mesh that was read can be written");
            let back = read_mesh_from(Cursor::new(&out), format).expect("a written mesh reads back");
            assert_eq!(
                back.triangles.len(),
                mesh.triangles.len(),
                "triangles lost in a round trip"
            );
            if format == Format::Ply {
                let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
                assert!(
                    back.positions
                        .iter()
                        .zip(&mesh.positions)
                        .all(|(p, q)| (0..3).all(|k| same(p[k], q[k]))),
                    "PLY positions changed in a round trip"
                );
            }
        }
    }
    let mut repaired = mesh.clone();
    if repair(&mut repaired, &RepairOptions::default()).is_ok() && repaired.validate().is_ok() {
        let _ = laplacian(&repaired, LaplacianKind::Uniform);
        let _ = laplacian(&repaired, LaplacianKind::Cotangent);
        let _ = topology::boundary_loops(&repaired);
        let _ = topology::connected_components(&repaired);
        let _ = geometry::vertex_normals(&repaired, geometry::NormalWeighting::Angle);
    }
}
