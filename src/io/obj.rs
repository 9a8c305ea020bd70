//! Wavefront OBJ: `v` (with optional `r g b` colour), `vt`, `vn` and `f`
//! with `v`, `v/vt`, `v//vn` and `v/vt/vn` corners, negative (relative)
//! indices and polygons. Materials, groups, lines and points are ignored.

use super::text::{LineReader, parse_f64, parse_i64};
use super::{IoError, push_fan, unit_to_u8, w};
use crate::mesh::TriMesh;
use nalgebra::{Point3, Vector3};
use std::io::{BufRead, Write};

const FORMAT: &str = "OBJ";

/// Resolves a 1-based (or negative, relative) OBJ index against `count` items.
fn resolve(token: &str, count: usize, what: &str, line: usize) -> Result<usize, IoError> {
    let i = parse_i64(token, FORMAT, line)?;
    let resolved = if i > 0 { i - 1 } else { count as i64 + i };
    if i == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(IoError::malformed(
            FORMAT,
            format!("line {line}"),
            format!("{what} index {i} does not name one of the {count} {what}s defined before it"),
        ));
    }
    Ok(resolved as usize)
}

/// Reads an OBJ mesh from a stream.
pub fn read(reader: impl BufRead) -> Result<TriMesh, IoError> {
    let mut lines = LineReader::new(reader);
    let mut positions = Vec::new();
    let mut colors: Vec<[u8; 4]> = Vec::new();
    let mut tex: Vec<[f64; 2]> = Vec::new();
    let mut nrm: Vec<Vector3<f64>> = Vec::new();
    let mut corner_tex: Vec<(u32, usize)> = Vec::new();
    let mut corner_nrm: Vec<(u32, usize)> = Vec::new();
    let mut triangles = Vec::new();
    let mut polygon = Vec::new();
    while let Some((n, line)) = lines.next_line()? {
        let line = line.split('#').next().unwrap_or("");
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        let nums = |words: std::str::SplitWhitespace, want: usize| -> Result<Vec<f64>, IoError> {
            let v: Vec<f64> = words.map(|t| parse_f64(t, FORMAT, n)).collect::<Result<_, _>>()?;
            if v.len() < want {
                return Err(IoError::malformed(
                    FORMAT,
                    format!("line {n}"),
                    format!("'{tag}' needs {want} numbers"),
                ));
            }
            Ok(v)
        };
        match tag {
            "v" => {
                let v = nums(words, 3)?;
                positions.push(Point3::new(v[0], v[1], v[2]));
                if v.len() >= 6 {
                    colors.resize(positions.len() - 1, [255, 255, 255, 255]);
                    colors.push([unit_to_u8(v[3]), unit_to_u8(v[4]), unit_to_u8(v[5]), 255]);
                }
            }
            "vt" => {
                let v = nums(words, 1)?;
                tex.push([v[0], v.get(1).copied().unwrap_or(0.0)]);
            }
            "vn" => {
                let v = nums(words, 3)?;
                nrm.push(Vector3::new(v[0], v[1], v[2]));
            }
            "f" => {
                polygon.clear();
                for corner in words {
                    let mut parts = corner.split('/');
                    let v = resolve(parts.next().unwrap_or(""), positions.len(), "vertex", n)?;
                    polygon.push(v as u32);
                    if let Some(t) = parts.next().filter(|s| !s.is_empty()) {
                        corner_tex.push((v as u32, resolve(t, tex.len(), "texture coordinate", n)?));
                    }
                    if let Some(q) = parts.next().filter(|s| !s.is_empty()) {
                        corner_nrm.push((v as u32, resolve(q, nrm.len(), "normal", n)?));
                    }
                }
                if polygon.len() < 3 {
                    return Err(IoError::malformed(
                        FORMAT,
                        format!("line {n}"),
                        "a face needs at least 3 corners",
                    ));
                }
                push_fan(&polygon, &mut triangles);
            }
            _ => {} // vp, l, p, g, o, s, mtllib, usemtl, ...
        }
    }
    let count = positions.len();
    let mut mesh = TriMesh::new(positions, triangles);
    if !colors.is_empty() {
        colors.resize(count, [255, 255, 255, 255]);
        mesh.colors = Some(colors);
    }
    // First value seen at each vertex wins.
    fn per_vertex<T: Copy + Default>(count: usize, corners: &[(u32, usize)], values: &[T]) -> Option<Vec<T>> {
        if corners.is_empty() {
            return None;
        }
        let mut out = vec![T::default(); count];
        let mut set = vec![false; count];
        for &(v, i) in corners {
            if !set[v as usize] {
                set[v as usize] = true;
                out[v as usize] = values[i];
            }
        }
        Some(out)
    }
    mesh.uvs = per_vertex(count, &corner_tex, &tex);
    mesh.normals = per_vertex(count, &corner_nrm, &nrm);
    Ok(mesh)
}

/// Writes an OBJ mesh; numbers are written in their shortest exact decimal form.
pub fn write(out: &mut dyn Write, mesh: &TriMesh) -> Result<(), IoError> {
    w(writeln!(out, "# written by morphface {}", env!("CARGO_PKG_VERSION")))?;
    for (i, p) in mesh.positions.iter().enumerate() {
        match &mesh.colors {
            Some(c) => {
                let [r, g, b, _] = c[i].map(|x| x as f64 / 255.0);
                w(writeln!(out, "v {} {} {} {} {} {}", p.x, p.y, p.z, r, g, b))?
            }
            None => w(writeln!(out, "v {} {} {}", p.x, p.y, p.z))?,
        }
    }
    if let Some(t) = &mesh.uvs {
        for uv in t {
            w(writeln!(out, "vt {} {}", uv[0], uv[1]))?;
        }
    }
    if let Some(n) = &mesh.normals {
        for v in n {
            w(writeln!(out, "vn {} {} {}", v.x, v.y, v.z))?;
        }
    }
    let (t, n) = (mesh.uvs.is_some(), mesh.normals.is_some());
    for tri in &mesh.triangles {
        let c = tri.map(|i| {
            let i = i + 1;
            match (t, n) {
                (false, false) => format!("{i}"),
                (true, false) => format!("{i}/{i}"),
                (false, true) => format!("{i}//{i}"),
                (true, true) => format!("{i}/{i}/{i}"),
            }
        });
        w(writeln!(out, "f {} {} {}", c[0], c[1], c[2]))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_polygons_and_relative_indices() {
        let text = "mtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 # comment\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl skin\nf 1/1/1 2/2/1 3/3/1 4/4/1\nf -4//1 -2//1 -1//1\n";
        let m = read(text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        assert_eq!(m.uvs.as_ref().unwrap()[2], [1.0, 1.0]);
        assert_eq!(m.normals.as_ref().unwrap()[3], Vector3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn bad_indices_name_the_line() {
        let err = read("v 0 0 0\nv 1 0 0\nf 1 2 3\n".as_bytes()).unwrap_err();
        assert!(err.to_string().contains("line 3"), "{err}");
        let err = read("v 0 0 zero\n".as_bytes()).unwrap_err();
        assert!(err.to_string().contains("'zero' is not a number"), "{err}");
    }

    #[test]
    fn colours_round_trip() {
        let mut m = crate::mesh::test_meshes::octahedron();
        m.colors = Some((0..6).map(|i| [i * 50, 10, 255, 255]).collect());
        m.positions[1].x = 0.1 + 0.2;
        let mut buf = Vec::new();
        write(&mut buf, &m).unwrap();
        assert_eq!(read(&buf[..]).unwrap(), m);
    }
}
