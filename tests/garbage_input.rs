//! Every reader, fed random bytes and real files with bytes changed, cut or
//! inserted, returns a value or an error: never a panic, never a hang. (A
//! property test in the manner of a fuzzer, bounded to run in CI; seeds are
//! real files of every format.)

mod common;

use morphface::io::landmarks::{LandmarkFormat, read_landmarks_from};
use morphface::io::{Format, read_mesh_from};
use proptest::prelude::*;
use std::sync::OnceLock;

/// Seeds: small real files of every format (meshes written from the template).
fn seeds() -> &'static Vec<(Format, Vec<u8>)> {
    static SEEDS: OnceLock<Vec<(Format, Vec<u8>)>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let nricp = common::bundled_data_dir().join("scans/nricp/faceSource.ply");
        let mesh = morphface::io::read_mesh(&nricp).unwrap();
        let mut out = vec![(Format::Ply, std::fs::read(&nricp).unwrap())];
        for (format, ext, binary) in [
            (Format::Ply, "ply", true),
            (Format::Ply, "ply", false),
            (Format::Obj, "obj", false),
            (Format::Off, "off", false),
            (Format::Stl, "stl", true),
            (Format::Stl, "stl", false),
        ] {
            let p = dir.path().join(format!("m_{binary}.{ext}"));
            morphface::io::write_mesh(&p, &mesh, morphface::io::WriteOptions { binary, single_precision: false }).unwrap();
            out.push((format, std::fs::read(&p).unwrap()));
        }
        let wrl = b"#VRML V2.0 utf8\nShape { geometry IndexedFaceSet { coord Coordinate { point [ 0 0 0, 1 0 0, 0 1 0 ] } coordIndex [ 0 1 2 -1 ] } }\n";
        out.push((Format::Wrl, wrl.to_vec()));
        out
    })
}

#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Cut(usize),
    Insert(usize, Vec<u8>),
    Truncate(usize),
}

fn apply(bytes: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for e in edits {
        let n = b.len().max(1);
        match e {
            Edit::Set(i, v) if !b.is_empty() => b[i % n] = *v,
            Edit::Cut(i) if !b.is_empty() => {
                b.remove(i % n);
            }
            Edit::Insert(i, v) => {
                let at = i % (b.len() + 1);
                b.splice(at..at, v.iter().copied());
            }
            Edit::Truncate(i) => b.truncate(i % n),
            _ => {}
        }
    }
    b
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, v)| Edit::Set(i, v)),
        any::<usize>().prop_map(Edit::Cut),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16)).prop_map(|(i, v)| Edit::Insert(i, v)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, ..ProptestConfig::default() })]

    #[test]
    fn mesh_readers_survive_edited_files(seed in 0usize..8, edits in prop::collection::vec(edit(), 1..6)) {
        let (format, bytes) = &seeds()[seed % seeds().len()];
        let data = apply(bytes, &edits);
        // Whatever comes back, a mesh that reads is valid enough to index.
        if let Ok(m) = read_mesh_from(std::io::Cursor::new(&data), *format) {
            prop_assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < m.vertex_count()));
        }
    }

    #[test]
    fn mesh_readers_survive_random_bytes(data in prop::collection::vec(any::<u8>(), 0..512), format in 0usize..5) {
        let f = [Format::Ply, Format::Obj, Format::Off, Format::Stl, Format::Wrl][format];
        let _ = read_mesh_from(std::io::Cursor::new(&data), f);
        let mut header = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
        header.extend_from_slice(&data);
        let _ = read_mesh_from(std::io::Cursor::new(&header), Format::Ply);
    }

    #[test]
    fn landmark_and_npz_readers_survive_garbage(data in prop::collection::vec(any::<u8>(), 0..512), format in 0usize..4) {
        let f = [LandmarkFormat::Text, LandmarkFormat::PickedPoints, LandmarkFormat::Bosphorus, LandmarkFormat::Bu3dfe][format];
        let _ = read_landmarks_from(std::io::Cursor::new(&data), f);
        let _ = morphface::io::npz::read_array_from(std::io::Cursor::new(&data), "mean");
    }
}
