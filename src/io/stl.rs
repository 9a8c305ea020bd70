//! STL, ASCII and binary. STL stores a triangle soup: vertices with
//! bit-identical coordinates are merged on reading (in order of first
//! appearance) so that the mesh has connectivity. Binary STL stores single
//! precision; facet normals are recomputed on writing and ignored on reading.

use super::text::parse_f64;
use super::{IoError, WriteOptions, w};
use crate::mesh::TriMesh;
use crate::mesh::geometry::face_normals;
use nalgebra::Point3;
use std::collections::HashMap;
use std::io::{BufRead, Write};

const FORMAT: &str = "STL";

struct Welder {
    index: HashMap<[u64; 3], u32>,
    mesh: TriMesh,
}

impl Welder {
    fn vertex(&mut self, p: [f64; 3]) -> u32 {
        let key = p.map(|x| (x + 0.0).to_bits());
        let positions = &mut self.mesh.positions;
        *self.index.entry(key).or_insert_with(|| {
            positions.push(Point3::from(p));
            (positions.len() - 1) as u32
        })
    }
}

/// Reads an STL mesh (ASCII or binary, detected from the content).
pub fn read(mut reader: impl BufRead) -> Result<TriMesh, IoError> {
    let mut data = Vec::new();
    reader.read_to_end(&mut data).map_err(IoError::stream)?;
    let mut welder = Welder {
        index: HashMap::new(),
        mesh: TriMesh::default(),
    };
    if data.len() >= 84 {
        let count = u32::from_le_bytes(data[80..84].try_into().unwrap()) as usize;
        if data.len() == 84 + 50 * count {
            welder.mesh.triangles.reserve(count);
            for t in 0..count {
                let rec = &data[84 + 50 * t..84 + 50 * (t + 1)];
                let corner = |k: usize| {
                    let at = |a: usize| {
                        let o = 12 + 12 * k + 4 * a;
                        f32::from_le_bytes(rec[o..o + 4].try_into().unwrap()) as f64
                    };
                    [at(0), at(1), at(2)]
                };
                let tri = [
                    welder.vertex(corner(0)),
                    welder.vertex(corner(1)),
                    welder.vertex(corner(2)),
                ];
                welder.mesh.triangles.push(tri);
            }
            return Ok(welder.mesh);
        }
    }
    let text = std::str::from_utf8(&data).map_err(|_| {
        IoError::malformed(
            FORMAT,
            "start",
            "neither a binary STL (size does not match the triangle count) nor ASCII text",
        )
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(IoError::malformed(
            FORMAT,
            "line 1",
            "an ASCII STL must start with 'solid'",
        ));
    }
    let mut corners: Vec<u32> = Vec::with_capacity(3);
    // Inside a `solid` ... `endsolid` block (files may hold several solids).
    let mut open = false;
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["solid", ..] => open = true,
            ["endsolid", ..] => open = false,
            ["vertex", x, y, z] => {
                let p = [
                    parse_f64(x, FORMAT, n)?,
                    parse_f64(y, FORMAT, n)?,
                    parse_f64(z, FORMAT, n)?,
                ];
                corners.push(welder.vertex(p));
            }
            ["vertex", ..] => {
                return Err(IoError::malformed(
                    FORMAT,
                    format!("line {n}"),
                    "a vertex needs 3 numbers",
                ));
            }
            ["endloop"] => {
                if corners.len() < 3 {
                    return Err(IoError::malformed(
                        FORMAT,
                        format!("line {n}"),
                        "a facet needs 3 vertices",
                    ));
                }
                super::push_fan(&corners, &mut welder.mesh.triangles);
                corners.clear();
            }
            _ => {}
        }
    }
    if !corners.is_empty() {
        return Err(IoError::truncated(FORMAT, "the last facet has no 'endloop'"));
    }
    if open {
        return Err(IoError::truncated(FORMAT, "the solid has no 'endsolid' line"));
    }
    Ok(welder.mesh)
}

/// Writes an STL mesh, binary (single precision) or ASCII.
pub fn write(out: &mut dyn Write, mesh: &TriMesh, options: WriteOptions) -> Result<(), IoError> {
    let normals = face_normals(mesh);
    if options.binary {
        let count = u32::try_from(mesh.triangles.len())
            .map_err(|_| IoError::Unsupported("binary STL holds at most 2^32 - 1 triangles".into()))?;
        let mut header = [0u8; 80];
        let tag = b"binary STL written by morphface";
        header[..tag.len()].copy_from_slice(tag);
        w(out.write_all(&header))?;
        w(out.write_all(&count.to_le_bytes()))?;
        for (t, n) in normals.iter().enumerate() {
            let mut rec = [0u8; 50];
            let p = mesh.triangle_points(t);
            let values = [
                n.x, n.y, n.z, p[0].x, p[0].y, p[0].z, p[1].x, p[1].y, p[1].z, p[2].x, p[2].y, p[2].z,
            ];
            for (i, v) in values.iter().enumerate() {
                rec[4 * i..4 * i + 4].copy_from_slice(&(*v as f32).to_le_bytes());
            }
            w(out.write_all(&rec))?;
        }
    } else {
        w(writeln!(out, "solid morphface"))?;
        for (t, n) in normals.iter().enumerate() {
            w(writeln!(out, "facet normal {} {} {}\n outer loop", n.x, n.y, n.z))?;
            for p in mesh.triangle_points(t) {
                w(writeln!(out, "  vertex {} {} {}", p.x, p.y, p.z))?;
            }
            w(writeln!(out, " endloop\nendfacet"))?;
        }
        w(writeln!(out, "endsolid morphface"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_encodings_round_trip_connectivity() {
        let m = crate::mesh::test_meshes::grid(3, |x, y| 0.25 * x - 0.5 * y);
        for binary in [true, false] {
            let mut buf = Vec::new();
            write(
                &mut buf,
                &m,
                WriteOptions {
                    binary,
                    single_precision: false,
                },
            )
            .unwrap();
            let r = read(&buf[..]).unwrap();
            // The grid's vertex order is also the order of first appearance
            // up to a permutation: compare triangle by triangle.
            assert_eq!(r.triangle_count(), m.triangle_count());
            assert_eq!(r.vertex_count(), m.vertex_count());
            for t in 0..m.triangle_count() {
                for (a, b) in r.triangle_points(t).iter().zip(m.triangle_points(t).iter()) {
                    assert!((a - b).norm() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn garbage_is_rejected() {
        assert!(read(&b"hello world"[..]).is_err());
        let err = read(&b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"[..]).unwrap_err();
        assert!(matches!(err, IoError::Truncated { .. }));
    }
}
