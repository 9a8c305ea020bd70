//! Reading VRML 2.0 (`.wrl`) `IndexedFaceSet` geometry, as BU-3DFE and
//! many scanners ship their scans.
//!
//! Every `IndexedFaceSet` in the file is read and the sets are concatenated.
//! Read: `coord Coordinate { point [...] }` (also through `DEF`/`USE`),
//! `coordIndex` (polygons separated by `-1`, fan-triangulated), per-vertex
//! `color` (when `colorPerVertex` is not `FALSE` and there is no
//! `colorIndex`), and `texCoord` with or without `texCoordIndex`. Transforms
//! are not applied: coordinates are returned as stored.

use super::text::{LineReader, Tokens, parse_f64, parse_i64};
use super::{IoError, push_fan, unit_to_u8};
use crate::mesh::TriMesh;
use nalgebra::Point3;
use std::collections::HashMap;
use std::io::BufRead;

const FORMAT: &str = "VRML";

struct Cursor {
    tokens: Vec<(String, usize)>,
    at: usize,
}

impl Cursor {
    fn peek(&self) -> Option<&str> {
        self.tokens.get(self.at).map(|(t, _)| t.as_str())
    }

    fn next(&mut self, context: &str) -> Result<(String, usize), IoError> {
        let t = self
            .tokens
            .get(self.at)
            .cloned()
            .ok_or_else(|| IoError::truncated(FORMAT, context.to_string()))?;
        self.at += 1;
        Ok(t)
    }

    fn expect(&mut self, want: &str, context: &str) -> Result<(), IoError> {
        let (t, line) = self.next(context)?;
        if t != want {
            return Err(IoError::malformed(
                FORMAT,
                format!("line {line}"),
                format!("expected '{want}' in {context}, found '{t}'"),
            ));
        }
        Ok(())
    }

    /// Skips a balanced `[...]` or `{...}` whose opening token was just read.
    fn skip_group(&mut self, open: &str) -> Result<(), IoError> {
        let close = if open == "[" { "]" } else { "}" };
        let mut depth = 1;
        while depth > 0 {
            let (t, _) = self.next("an unclosed bracket")?;
            if t == open {
                depth += 1;
            } else if t == close {
                depth -= 1;
            }
        }
        Ok(())
    }

    /// Skips one field value: `[...]`, a node (`[DEF name] Type {...}`, `USE name`) or one scalar.
    fn skip_value(&mut self) -> Result<(), IoError> {
        let (t, _) = self.next("a field value")?;
        match t.as_str() {
            "[" | "{" => self.skip_group(&t),
            "USE" => self.next("USE").map(|_| ()),
            "DEF" => {
                self.next("DEF")?;
                self.skip_value()
            }
            _ if self.peek() == Some("{") => {
                self.at += 1;
                self.skip_group("{")
            }
            _ => Ok(()),
        }
    }

    /// Reads `[ n n n ... ]` as numbers.
    fn numbers(&mut self, context: &str) -> Result<Vec<f64>, IoError> {
        self.expect("[", context)?;
        let mut out = Vec::new();
        loop {
            let (t, line) = self.next(context)?;
            if t == "]" {
                return Ok(out);
            }
            out.push(parse_f64(&t, FORMAT, line)?);
        }
    }

    fn integers(&mut self, context: &str) -> Result<Vec<i64>, IoError> {
        self.expect("[", context)?;
        let mut out = Vec::new();
        loop {
            let (t, line) = self.next(context)?;
            if t == "]" {
                return Ok(out);
            }
            out.push(parse_i64(&t, FORMAT, line)?);
        }
    }

    /// Reads a node value `[DEF name] Type { field [ ... ] }` (or `USE name`)
    /// and returns the numbers of its array field `field`.
    fn array_node(&mut self, field: &str, defs: &mut HashMap<String, Vec<f64>>) -> Result<Vec<f64>, IoError> {
        let (mut t, _) = self.next("a node")?;
        if t == "USE" {
            let (name, line) = self.next("USE")?;
            return defs.get(&name).cloned().ok_or_else(|| {
                IoError::malformed(
                    FORMAT,
                    format!("line {line}"),
                    format!("USE of undefined node '{name}'"),
                )
            });
        }
        let mut def = None;
        if t == "DEF" {
            def = Some(self.next("DEF")?.0);
            t = self.next("a node")?.0;
        }
        let _ = t; // the node type: Coordinate, Color, TextureCoordinate
        self.expect("{", "a node")?;
        let mut values = Vec::new();
        loop {
            let (name, _) = self.next("a node body")?;
            if name == "}" {
                break;
            }
            if name == field {
                values = self.numbers(field)?;
            } else {
                self.skip_value()?;
            }
        }
        if let Some(d) = def {
            defs.insert(d, values.clone());
        }
        Ok(values)
    }
}

/// Splits `-1`-separated polygons.
fn polygons(indices: &[i64]) -> Vec<&[i64]> {
    indices.split(|&i| i < 0).filter(|p| !p.is_empty()).collect()
}

/// Reads the `IndexedFaceSet`s of a VRML 2.0 file.
pub fn read(reader: impl BufRead) -> Result<TriMesh, IoError> {
    let mut lines = LineReader::new(reader);
    let first = lines.next_line()?.map(|(_, l)| l.to_string()).unwrap_or_default();
    if first.starts_with("#VRML V1.0") {
        return Err(IoError::Unsupported(
            "VRML 1.0 files are not supported; only VRML 2.0 IndexedFaceSet".into(),
        ));
    }
    if !first.starts_with("#VRML") {
        return Err(IoError::malformed(
            FORMAT,
            "line 1",
            "the file does not start with '#VRML V2.0'",
        ));
    }
    let mut tokens = Tokens::new(lines, true);
    let mut all = Vec::new();
    while let Some(t) = tokens.next()? {
        all.push((t, tokens.line()));
    }
    let mut c = Cursor { tokens: all, at: 0 };
    let mut defs: HashMap<String, Vec<f64>> = HashMap::new();
    let mut mesh = TriMesh::default();
    let mut colors: Vec<[u8; 4]> = Vec::new();
    let mut uvs: Vec<[f64; 2]> = Vec::new();
    let (mut any_color, mut any_uv) = (false, false);
    while let Some(t) = c.peek() {
        if t != "IndexedFaceSet" {
            c.at += 1;
            continue;
        }
        c.at += 1;
        c.expect("{", "IndexedFaceSet")?;
        let (mut points, mut color, mut tex) = (Vec::new(), Vec::new(), Vec::new());
        let (mut coord_index, mut tex_index, mut color_index) = (Vec::new(), Vec::new(), Vec::new());
        let mut per_vertex = true;
        loop {
            let (field, line) = c.next("IndexedFaceSet")?;
            match field.as_str() {
                "}" => break,
                "coord" => points = c.array_node("point", &mut defs)?,
                "color" => color = c.array_node("color", &mut defs)?,
                "texCoord" => tex = c.array_node("point", &mut defs)?,
                "coordIndex" => coord_index = c.integers("coordIndex")?,
                "texCoordIndex" => tex_index = c.integers("texCoordIndex")?,
                "colorIndex" => color_index = c.integers("colorIndex")?,
                "colorPerVertex" => per_vertex = c.next("colorPerVertex")?.0 != "FALSE",
                _ => c.skip_value().map_err(|_| {
                    IoError::malformed(FORMAT, format!("line {line}"), format!("cannot skip field '{field}'"))
                })?,
            }
        }
        if points.len() % 3 != 0 {
            return Err(IoError::malformed(
                FORMAT,
                "Coordinate",
                "the point count is not a multiple of 3",
            ));
        }
        let base = mesh.positions.len();
        let count = points.len() / 3;
        mesh.positions
            .extend(points.chunks_exact(3).map(|p| Point3::new(p[0], p[1], p[2])));
        let mut polygon = Vec::new();
        for poly in polygons(&coord_index) {
            polygon.clear();
            for &i in poly {
                if i as usize >= count {
                    return Err(IoError::malformed(
                        FORMAT,
                        "coordIndex",
                        format!("index {i} is beyond the {count} points"),
                    ));
                }
                polygon.push((base + i as usize) as u32);
            }
            if polygon.len() >= 3 {
                push_fan(&polygon, &mut mesh.triangles);
            }
        }
        // Colours per vertex, in coordinate order.
        colors.resize(base, [255; 4]);
        if per_vertex && color_index.is_empty() && color.len() == 3 * count {
            any_color = true;
            colors.extend(
                color
                    .chunks_exact(3)
                    .map(|c| [unit_to_u8(c[0]), unit_to_u8(c[1]), unit_to_u8(c[2]), 255]),
            );
        } else {
            colors.resize(base + count, [255; 4]);
        }
        // Texture coordinates: per corner through texCoordIndex, else per vertex.
        uvs.resize(base + count, [0.0, 0.0]);
        let tex_count = tex.len() / 2;
        if tex_count > 0 {
            any_uv = true;
            let corners = if tex_index.is_empty() { &coord_index } else { &tex_index };
            let mut set = vec![false; count];
            for (&v, &t) in coord_index.iter().zip(corners.iter()) {
                if v >= 0 && t >= 0 && (v as usize) < count && (t as usize) < tex_count && !set[v as usize] {
                    set[v as usize] = true;
                    uvs[base + v as usize] = [tex[2 * t as usize], tex[2 * t as usize + 1]];
                }
            }
        }
    }
    if mesh.positions.is_empty() {
        return Err(IoError::malformed(
            FORMAT,
            "file",
            "no IndexedFaceSet with points was found",
        ));
    }
    if any_color {
        mesh.colors = Some(colors);
    }
    if any_uv {
        mesh.uvs = Some(uvs);
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = "#VRML V2.0 utf8\n# a scan\nTransform { children [ Shape {\n appearance Appearance { texture ImageTexture { url \"face.bmp\" } }\n geometry IndexedFaceSet {\n  solid FALSE creaseAngle 0.5\n  coord DEF pts Coordinate { point [ 0 0 0, 1 0 0,\n 1 1 0, 0 1 0 ] }\n  texCoord TextureCoordinate { point [ 0 0, 1 0, 1 1, 0 1 ] }\n  coordIndex [ 0, 1, 2, 3, -1 ]\n  texCoordIndex [ 3 2 1 0 -1 ]\n  normal Normal { vector [ 0 0 1 ] }\n } } ] }\nShape { geometry IndexedFaceSet { coord USE pts coordIndex [ 0 2 1 -1 ] } }\n";

    #[test]
    fn reads_scan_like_file() {
        let m = read(SQUARE.as_bytes()).unwrap();
        assert_eq!(m.vertex_count(), 8);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [4, 6, 5]]);
        assert_eq!(m.uvs.as_ref().unwrap()[0], [0.0, 1.0]);
        assert_eq!(m.positions[6], Point3::new(1.0, 1.0, 0.0));
    }

    #[test]
    fn rejects_vrml1_and_broken_indices() {
        assert!(matches!(
            read("#VRML V1.0 ascii\n".as_bytes()),
            Err(IoError::Unsupported(_))
        ));
        let bad = SQUARE.replace("0, 1, 2, 3, -1", "0, 1, 7, -1");
        let err = read(bad.as_bytes()).unwrap_err();
        assert!(err.to_string().contains("index 7"), "{err}");
        let cut = &SQUARE[..SQUARE.len() / 2];
        assert!(matches!(read(cut.as_bytes()), Err(IoError::Truncated { .. })));
    }
}
