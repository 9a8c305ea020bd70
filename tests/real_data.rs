//! The mesh core on the real meshes in `../shared/data`: loading, repair
//! reports, topology and round trips through every writer.

mod common;

use morphface::io::{Format, WriteOptions, read_mesh, read_mesh_from, write_mesh_to};
use morphface::mesh::repair::{RepairOptions, repair};
use morphface::mesh::topology::{Edges, boundary_loops, connected_components, non_manifold_vertices};
use morphface::mesh::{geometry, laplacian};

#[test]
fn ict_template_is_a_clean_open_surface() {
    let Some(ict) = common::ict_npz() else { return };
    let (mesh, landmarks) = morphface::io::npz::read_ict_template(ict).unwrap();
    assert_eq!((mesh.vertex_count(), mesh.triangle_count()), (9409, 18461));
    assert_eq!(landmarks.len(), 68);
    mesh.validate().unwrap();
    let edges = Edges::new(&mesh);
    assert!(edges.non_manifold_edges().is_empty());
    assert!(non_manifold_vertices(&mesh).is_empty());
    let loops = boundary_loops(&mesh);
    // Neck, back cut, two eye holes, the mouth: several open boundaries.
    assert!(loops.len() >= 4, "{} loops", loops.len());
    assert_eq!(geometry::guess_units(&mesh), geometry::UnitGuess::Centimetres);
    let mut copy = mesh.clone();
    let report = repair(&mut copy, &RepairOptions::default()).unwrap();
    assert!(report.is_clean(), "{}", serde_json::to_string(&report).unwrap());
}

#[test]
fn real_scans_load_with_a_repair_report() {
    for (name, path) in common::real_scans() {
        let mut mesh = read_mesh(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let before = (mesh.vertex_count(), mesh.triangle_count());
        let report = repair(&mut mesh, &RepairOptions::default()).unwrap();
        mesh.validate().unwrap();
        assert!(Edges::new(&mesh).non_manifold_edges().is_empty(), "{name}");
        assert!(non_manifold_vertices(&mesh).is_empty(), "{name}");
        // A repaired mesh is stable under a second repair.
        let again = repair(&mut mesh.clone(), &RepairOptions::default()).unwrap();
        assert!(again.is_clean(), "{name}: {}", serde_json::to_string(&again).unwrap());
        match name {
            "flame-demo" => {
                assert_eq!(before, (47653, 94445));
                let json = serde_json::to_string(&report).unwrap();
                assert_eq!(report.unreferenced_vertices_removed, 62, "{json}");
                assert_eq!(report.non_manifold_edges, 11, "{json}");
                assert_eq!(report.duplicate_triangles_removed, 4, "{json}");
            }
            "james" => assert_eq!(before, (6393, 12228)),
            _ => {}
        }
        println!("{name}: {}", serde_json::to_string(&report).unwrap());
        assert!(connected_components(&mesh).count() >= 1);
    }
}

#[test]
fn every_writer_round_trips_real_meshes() {
    // The ICT mesh in double precision when present, else the bundled template.
    let ict = match common::ict_npz() {
        Some(p) => morphface::io::npz::read_ict_template(p).unwrap().0,
        None => morphface::io::read_mesh(common::bundled_data_dir().join("template/ict_neutral.ply")).unwrap(),
    };
    let mut meshes = vec![("ict", ict)];
    for (name, path) in common::real_scans().into_iter().take(2) {
        let mut m = read_mesh(&path).unwrap();
        repair(&mut m, &RepairOptions::default()).unwrap();
        meshes.push((name, m));
    }
    for (name, mesh) in &meshes {
        for (format, binary) in [
            (Format::Ply, true),
            (Format::Ply, false),
            (Format::Obj, false),
            (Format::Off, false),
            (Format::Stl, true),
            (Format::Stl, false),
        ] {
            let mut buf = Vec::new();
            write_mesh_to(
                &mut buf,
                mesh,
                format,
                WriteOptions {
                    binary,
                    single_precision: false,
                },
            )
            .unwrap();
            let back = read_mesh_from(&buf[..], format).unwrap();
            if format == Format::Stl {
                // A triangle soup: same triangles, welded vertices, single precision if binary.
                assert_eq!(back.triangle_count(), mesh.triangle_count(), "{name} {format:?}");
                let tol = if binary { 1e-6 } else { 0.0 };
                for t in 0..mesh.triangle_count() {
                    for (a, b) in back.triangle_points(t).iter().zip(mesh.triangle_points(t).iter()) {
                        assert!((a - b).norm() <= tol * (1.0 + b.coords.norm()), "{name} {format:?}");
                    }
                }
            } else {
                assert_eq!(&back, mesh, "{name} {format:?} binary={binary}");
            }
        }
    }
}

#[test]
fn laplacians_of_real_meshes_have_zero_row_sums() {
    for (name, path) in common::real_scans() {
        let mut mesh = read_mesh(&path).unwrap();
        repair(&mut mesh, &RepairOptions::default()).unwrap();
        let l = laplacian::laplacian(&mesh, laplacian::LaplacianKind::Cotangent).unwrap();
        for (i, row) in l.outer_iterator().enumerate() {
            let scale: f64 = row.data().iter().map(|v| v.abs()).sum::<f64>().max(1e-300);
            let sum: f64 = row.data().iter().sum();
            assert!(sum.abs() <= 1e-12 * scale, "{name} row {i}: {sum}");
        }
        let mass = laplacian::mass_diagonal(&mesh, laplacian::MassKind::Voronoi).unwrap();
        let area: f64 = geometry::face_areas(&mesh).iter().sum();
        assert!((mass.iter().sum::<f64>() - area).abs() < 1e-9 * area, "{name}");
    }
}
