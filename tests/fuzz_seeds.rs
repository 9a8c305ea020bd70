//! Writes the fuzzers' seed corpora (fuzz/seeds/<target>/) from the real
//! data in ../shared/data: a patch of about 120 triangles cut from every
//! real scan, written in every mesh format; the real landmark files in every
//! landmark format; a small native model, registration prior and ICT-style
//! archive cut from the ICT model. Small enough to commit; regenerate with
//! `cargo test --release --test fuzz_seeds -- --ignored`.

mod common;

use morphface::io::{self, Format, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::mesh::topology::{Edges, triangle_neighbors};
use morphface::model::build::{BuildOptions, TrainingFace, build_model};
use morphface::model::ict::IctModel;
use morphface::model::prior::ShapePrior;
use nalgebra::Point3;
use std::path::{Path, PathBuf};

fn seeds_dir(target: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds").join(target);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// About `count` triangles grown breadth-first from the middle triangle, with
/// their vertices renumbered in order of first use.
fn patch(mesh: &TriMesh, count: usize) -> (TriMesh, Vec<u32>) {
    let neighbours = triangle_neighbors(mesh, &Edges::new(mesh));
    let mut taken = vec![false; mesh.triangle_count()];
    let mut order = vec![mesh.triangle_count() / 2];
    taken[order[0]] = true;
    let mut next = 0;
    while next < order.len() && order.len() < count {
        for &g in &neighbours[order[next]] {
            if g != u32::MAX && !taken[g as usize] && order.len() < count {
                taken[g as usize] = true;
                order.push(g as usize);
            }
        }
        next += 1;
    }
    let mut map = vec![u32::MAX; mesh.vertex_count()];
    let mut kept = Vec::new();
    let triangles = order
        .iter()
        .map(|&t| {
            mesh.triangles[t].map(|v| {
                if map[v as usize] == u32::MAX {
                    map[v as usize] = kept.len() as u32;
                    kept.push(v);
                }
                map[v as usize]
            })
        })
        .collect();
    let positions = kept.iter().map(|&v| mesh.positions[v as usize]).collect();
    (TriMesh::new(positions, triangles), kept)
}

#[test]
#[ignore = "writes the committed seed corpora; run by hand"]
fn write_fuzz_seeds() {
    let data = common::bundled_data_dir();
    for (name, path) in common::real_scans() {
        let mesh = io::read_mesh(&path).unwrap();
        let (p, _) = patch(&mesh, 120);
        for (target, ext, binary, single) in [
            ("read_ply", "ascii.ply", false, false),
            ("read_ply", "binary64.ply", true, false),
            ("read_ply", "binary32.ply", true, true),
            ("read_obj", "obj", false, false),
            ("read_off", "off", false, false),
            ("read_stl", "ascii.stl", false, false),
            ("read_stl", "binary.stl", true, false),
        ] {
            let mut bytes = Vec::new();
            let format = Format::from_path(Path::new(&format!("x.{ext}"))).unwrap();
            io::write_mesh_to(
                &mut bytes,
                &p,
                format,
                WriteOptions {
                    binary,
                    single_precision: single,
                },
            )
            .unwrap();
            std::fs::write(seeds_dir(target).join(format!("{name}.{ext}")), bytes).unwrap();
        }
        std::fs::write(seeds_dir("read_wrl").join(format!("{name}.wrl")), common::vrml_text(&p)).unwrap();
        // The patch's vertices as PCL clouds, unorganised and as an 8-wide grid.
        let mut cloud = morphface::mesh::cloud::PointCloud::from_mesh_vertices(&p);
        for (ext, binary) in [("ascii.pcd", false), ("binary.pcd", true)] {
            let file = seeds_dir("read_pcd").join(format!("{name}.{ext}"));
            io::pcd::write(&file, &cloud, binary).unwrap();
        }
        let rows = cloud.positions.len() / 8;
        cloud.positions.truncate(rows * 8);
        cloud.normals = cloud.normals.map(|mut n| {
            n.truncate(rows * 8);
            n
        });
        cloud.colors = cloud.colors.map(|mut c| {
            c.truncate(rows * 8);
            c
        });
        cloud.grid = Some((8, rows));
        io::pcd::write(seeds_dir("read_pcd").join(format!("{name}.grid.pcd")), &cloud, true).unwrap();
    }
    // The C API target decodes a points view and a triangles view: real
    // patches scaled into its plausible-coordinate range (a byte b is
    // (b as i8) / 4), packed layouts.
    for (name, path) in common::real_scans() {
        let (p, _) = patch(&io::read_mesh(&path).unwrap(), 60);
        if p.vertex_count() > 48 {
            continue;
        }
        let c = p.positions.iter().fold(nalgebra::Vector3::zeros(), |a, q| a + q.coords) / p.vertex_count() as f64;
        let r = p.positions.iter().map(|q| (q.coords - c).amax()).fold(0.0, f64::max);
        let mut bytes = vec![1u8, p.vertex_count() as u8, 0, 1];
        for q in &p.positions {
            bytes.extend((q.coords - c).iter().map(|x| ((x / r * 120.0).round() as i8) as u8));
        }
        bytes.extend([0u8, p.triangle_count() as u8, 0, 1]);
        bytes.extend(p.triangles.iter().flatten().map(|&v| v as u8));
        std::fs::write(seeds_dir("c_api_buffers").join(name), bytes).unwrap();
    }
    // Real landmark files, as they are and in the other landmark formats
    // (the target's first byte picks the format: 0 text, 1 .pp, 2 .lm3, 3 .bnd).
    for (name, file) in [
        ("james", "scans/james/james_landmarks_ibug68.txt"),
        ("flame", "scans/flame-demo/scan_landmarks_ibug51.txt"),
    ] {
        let text = std::fs::read(data.join(file)).unwrap();
        let points = io::landmarks::read_landmarks(data.join(file)).unwrap().points;
        let mut pp = String::from("<!DOCTYPE PickedPoints>\n<PickedPoints>\n");
        let mut lm3 = format!("{} landmarks:\n", points.len());
        let mut bnd = String::new();
        for (i, q) in points.iter().enumerate() {
            pp.push_str(&format!(
                "<point x=\"{}\" y=\"{}\" z=\"{}\" name=\"{i}\" active=\"1\"/>\n",
                q.x, q.y, q.z
            ));
            lm3.push_str(&format!("Landmark {i}\n{} {} {}\n", q.x, q.y, q.z));
            bnd.push_str(&format!("{} {} {} {}\n", i + 1, q.x, q.y, q.z));
        }
        pp.push_str("</PickedPoints>\n");
        for (k, ext, body) in [
            (0u8, "txt", text),
            (1, "pp", pp.into_bytes()),
            (2, "lm3", lm3.into_bytes()),
            (3, "bnd", bnd.into_bytes()),
        ] {
            let mut bytes = vec![k];
            bytes.extend(body);
            std::fs::write(seeds_dir("read_landmarks").join(format!("{name}.{ext}")), bytes).unwrap();
        }
    }
    // The .npz loaders: models and an ICT-style archive over a 60-triangle patch of the ICT face.
    let ict = common::ict_model();
    let (small, kept) = patch(&ict.neutral, 60);
    let cut = |mode: &Vec<f32>| -> Vec<f32> {
        kept.iter()
            .flat_map(|&v| (0..3).map(move |k| mode[3 * v as usize + k]))
            .collect()
    };
    let tiny = IctModel {
        neutral: small.clone(),
        landmarks: vec![0, 1, 2],
        identity: ict.identity.iter().take(3).map(cut).collect(),
        expressions: ict.expressions.iter().take(2).map(cut).collect(),
        expression_names: ict.expression_names.iter().take(2).cloned().collect(),
    };
    let dir = seeds_dir("read_npz");
    let positions: Vec<f64> = small.positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let triangles: Vec<i64> = small.triangles.iter().flatten().map(|&v| v as i64).collect();
    let flat = |m: &[Vec<f32>]| -> Vec<f64> { m.iter().flatten().map(|&x| x as f64).collect() };
    let (identity, expressions) = (flat(&tiny.identity), flat(&tiny.expressions));
    let n = small.vertex_count() as u64;
    use io::npz::NpyData;
    io::npz::write_npz(
        &dir.join("ict_style.npz"),
        &[
            ("neutral", vec![n, 3], NpyData::F64(&positions)),
            (
                "triangles",
                vec![small.triangle_count() as u64, 3],
                NpyData::I64(&triangles),
            ),
            ("landmarks_multipie68", vec![3], NpyData::I64(&[0, 1, 2])),
            ("identity_modes", vec![3, n, 3], NpyData::F64(&identity)),
            ("expression_shapes", vec![2, n, 3], NpyData::F64(&expressions)),
            ("expression_names", vec![2], NpyData::Str(&tiny.expression_names)),
        ],
    )
    .unwrap();
    ShapePrior::from_ict(&tiny, 3).save(dir.join("prior.npz"), 0.0).unwrap();
    let faces: Vec<TrainingFace> = ["a", "b", "c"]
        .iter()
        .flat_map(|id| {
            ["neutral", "happy"].map(|e| TrainingFace {
                identity: id.to_string(),
                expression: e.to_string(),
            })
        })
        .collect();
    let loader = |i: usize| -> Result<Vec<Point3<f64>>, morphface::model::morphable::ModelError> {
        let (person, expr) = (i / 2, i % 2);
        Ok(small
            .positions
            .iter()
            .enumerate()
            .map(|(v, p)| {
                let d = 0.01 * ((v * (person + 2) + 3 * expr) % 7) as f64;
                p + nalgebra::Vector3::new(d, -d * person as f64, d * expr as f64)
            })
            .collect())
    };
    let (model, _) = build_model(
        &faces,
        &loader,
        small.triangles.clone(),
        vec![0, 1, 2],
        &BuildOptions::default(),
    )
    .unwrap();
    model.save(dir.join("model.npz")).unwrap();
}
