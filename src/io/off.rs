//! OFF (Geomview object file format) and its variants `COFF`, `NOFF`,
//! `CNOFF`, `STOFF`, `STCNOFF`: per vertex `x y z [nx ny nz] [r g b [a]]
//! [s t]`, per face `n i1 … in [colour]`. Colours are integers in 0-255 or,
//! when written with a decimal point, floats in [0, 1]. `#` starts a comment.

use super::text::{LineReader, parse_f64, parse_i64, to_index};
use super::{IoError, push_fan, unit_to_u8, w};
use crate::mesh::TriMesh;
use nalgebra::{Point3, Vector3};
use std::io::{BufRead, Write};

const FORMAT: &str = "OFF";

/// Non-empty, comment-free lines split into tokens.
fn next_tokens<R: BufRead>(lines: &mut LineReader<R>) -> Result<Option<Vec<String>>, IoError> {
    while let Some((_, line)) = lines.next_line()? {
        let body = line.split('#').next().unwrap_or("");
        let tokens: Vec<String> = body.split_whitespace().map(str::to_owned).collect();
        if !tokens.is_empty() {
            return Ok(Some(tokens));
        }
    }
    Ok(None)
}

/// Reads an OFF mesh from a stream.
pub fn read(reader: impl BufRead) -> Result<TriMesh, IoError> {
    let mut lines = LineReader::new(reader);
    let first = next_tokens(&mut lines)?.ok_or_else(|| IoError::truncated(FORMAT, "empty file"))?;
    let keyword = first[0].as_str();
    let Some(prefix) = keyword.strip_suffix("OFF") else {
        return Err(IoError::malformed(
            FORMAT,
            "line 1",
            format!("'{keyword}' is not an OFF keyword"),
        ));
    };
    let (texture, rest) = match prefix.strip_prefix("ST") {
        Some(r) => (true, r),
        None => (false, prefix),
    };
    let (color, rest) = match rest.strip_prefix('C') {
        Some(r) => (true, r),
        None => (false, rest),
    };
    let (normal, rest) = match rest.strip_prefix('N') {
        Some(r) => (true, r),
        None => (false, rest),
    };
    if !rest.is_empty() {
        return Err(IoError::Unsupported(format!(
            "OFF variant '{keyword}' (homogeneous or n-dimensional) is not supported"
        )));
    }
    let counts = if first.len() > 1 {
        first[1..].to_vec()
    } else {
        next_tokens(&mut lines)?.ok_or_else(|| IoError::truncated(FORMAT, "no vertex and face counts"))?
    };
    let line = lines.line();
    if counts.len() < 2 {
        return Err(IoError::malformed(
            FORMAT,
            format!("line {line}"),
            "expected vertex and face counts",
        ));
    }
    let count = |t: &str| -> Result<usize, IoError> {
        usize::try_from(parse_i64(t, FORMAT, line)?)
            .map_err(|_| IoError::malformed(FORMAT, format!("line {line}"), "negative count"))
    };
    let (nv, nf) = (count(&counts[0])?, count(&counts[1])?);
    let mut mesh = TriMesh::default();
    mesh.positions.reserve(nv.min(1 << 24));
    if normal {
        mesh.normals = Some(Vec::new());
    }
    if color {
        mesh.colors = Some(Vec::new());
    }
    if texture {
        mesh.uvs = Some(Vec::new());
    }
    for v in 0..nv {
        let t = next_tokens(&mut lines)?.ok_or_else(|| IoError::truncated(FORMAT, format!("vertex {v} of {nv}")))?;
        let n = lines.line();
        let num = |i: usize| -> Result<f64, IoError> {
            let tok = t
                .get(i)
                .ok_or_else(|| IoError::malformed(FORMAT, format!("line {n}"), "too few values for a vertex"))?;
            parse_f64(tok, FORMAT, n)
        };
        mesh.positions.push(Point3::new(num(0)?, num(1)?, num(2)?));
        let mut at = 3;
        if let Some(normals) = mesh.normals.as_mut() {
            normals.push(Vector3::new(num(at)?, num(at + 1)?, num(at + 2)?));
            at += 3;
        }
        let channels = t.len().saturating_sub(at + if texture { 2 } else { 0 });
        if let Some(colors) = mesh.colors.as_mut() {
            if !(3..=4).contains(&channels) {
                return Err(IoError::malformed(
                    FORMAT,
                    format!("line {n}"),
                    "a colour needs 3 or 4 values",
                ));
            }
            let float = t[at..at + channels].iter().any(|s| s.contains(['.', 'e', 'E']));
            let mut rgba = [255u8; 4];
            for c in 0..channels {
                let x = num(at + c)?;
                rgba[c] = if float {
                    unit_to_u8(x)
                } else {
                    x.clamp(0.0, 255.0) as u8
                };
            }
            colors.push(rgba);
            at += channels;
        }
        if let Some(uvs) = mesh.uvs.as_mut() {
            uvs.push([num(at)?, num(at + 1)?]);
        }
    }
    let mut polygon = Vec::new();
    for f in 0..nf {
        let t = next_tokens(&mut lines)?.ok_or_else(|| IoError::truncated(FORMAT, format!("face {f} of {nf}")))?;
        let n = lines.line();
        let k = count(&t[0]).map_err(|_| IoError::malformed(FORMAT, format!("line {n}"), "bad corner count"))?;
        if k < 3 || t.len() < 1 + k {
            return Err(IoError::malformed(
                FORMAT,
                format!("line {n}"),
                format!("a face of {k} corners needs at least 3 and that many indices"),
            ));
        }
        polygon.clear();
        for tok in &t[1..=k] {
            polygon.push(to_index(parse_i64(tok, FORMAT, n)?, FORMAT, n)?);
        }
        push_fan(&polygon, &mut mesh.triangles);
    }
    Ok(mesh)
}

/// Writes an OFF mesh, with the variant keyword the attributes need
/// (colours as integers 0-255).
pub fn write(out: &mut dyn Write, mesh: &TriMesh) -> Result<(), IoError> {
    let keyword = format!(
        "{}{}{}OFF",
        if mesh.uvs.is_some() { "ST" } else { "" },
        if mesh.colors.is_some() { "C" } else { "" },
        if mesh.normals.is_some() { "N" } else { "" }
    );
    w(writeln!(
        out,
        "{keyword}\n{} {} 0",
        mesh.positions.len(),
        mesh.triangles.len()
    ))?;
    for (i, p) in mesh.positions.iter().enumerate() {
        let mut line = format!("{} {} {}", p.x, p.y, p.z);
        if let Some(n) = &mesh.normals {
            line += &format!(" {} {} {}", n[i].x, n[i].y, n[i].z);
        }
        if let Some(c) = &mesh.colors {
            line += &format!(" {} {} {} {}", c[i][0], c[i][1], c[i][2], c[i][3]);
        }
        if let Some(t) = &mesh.uvs {
            line += &format!(" {} {}", t[i][0], t[i][1]);
        }
        w(writeln!(out, "{line}"))?;
    }
    for t in &mesh.triangles {
        w(writeln!(out, "3 {} {} {}", t[0], t[1], t[2]))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_and_comments() {
        let text = "# a square\nCOFF 4 1 0\n0 0 0 255 0 0\n1 0 0 0 255 0 255\n1 1 0 0.5 0.5 0.5 1.0\n0 1 0 1 2 3\n4 0 1 2 3 9 9 9\n";
        let m = read(text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        let c = m.colors.unwrap();
        assert_eq!(c[0], [255, 0, 0, 255]);
        assert_eq!(c[2], [128, 128, 128, 255]);
        assert_eq!(c[3], [1, 2, 3, 255]);
    }

    #[test]
    fn round_trip_with_all_attributes() {
        let mut m = crate::mesh::test_meshes::octahedron();
        m.normals = Some(m.positions.iter().map(|p| p.coords).collect());
        m.colors = Some((0..6).map(|i| [i, 2 * i, 3 * i, 200]).collect());
        m.uvs = Some((0..6).map(|i| [i as f64 / 7.0, 0.25]).collect());
        let mut buf = Vec::new();
        write(&mut buf, &m).unwrap();
        assert!(buf.starts_with(b"STCNOFF"));
        assert_eq!(read(&buf[..]).unwrap(), m);
    }

    #[test]
    fn short_file_is_truncated() {
        let err = read("OFF\n3 1 0\n0 0 0\n1 0 0\n".as_bytes()).unwrap_err();
        assert!(matches!(err, IoError::Truncated { .. }), "{err}");
    }
}
