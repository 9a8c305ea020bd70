//! PCL's point cloud format (`.pcd`, versions 0.5 to 0.7), as
//! `pcl::io::savePCDFile` writes it: `DATA ascii` or `DATA binary`.
//!
//! Read: `x y z` (required), `normal_x normal_y normal_z`, colour as `rgb` /
//! `rgba` (PCL packs `0xAARRGGBB` into a 4-byte float or unsigned field);
//! every other field (`curvature`, `intensity`, padding `_`) is skipped.
//! `WIDTH x HEIGHT` with `HEIGHT > 1` is an organised cloud (a depth image,
//! NaN where a pixel has no depth); `VIEWPOINT`'s translation is the sensor
//! position. `DATA binary_compressed` (LZF) is refused with a message: PCL's
//! `pcl_convert_pcd_ascii_binary` rewrites such a file as binary.

use super::IoError;
use super::text::LineReader;
use crate::mesh::cloud::PointCloud;
use nalgebra::{Point3, Vector3};
use std::io::BufRead;

const F: &str = "PCD";

/// One field of a point record.
struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

impl Field {
    /// Its first element as f64 (floats and integers of any size, little endian).
    fn value(&self, b: &[u8]) -> f64 {
        match (self.kind, self.size) {
            (b'F', 4) => f32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            (b'F', 8) => f64::from_le_bytes(b[..8].try_into().unwrap()),
            (b'U', 1) => b[0] as f64,
            (b'U', 2) => u16::from_le_bytes(b[..2].try_into().unwrap()) as f64,
            (b'U', 4) => u32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            (b'U', 8) => u64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            (b'I', 1) => b[0] as i8 as f64,
            (b'I', 2) => i16::from_le_bytes(b[..2].try_into().unwrap()) as f64,
            (b'I', 4) => i32::from_le_bytes(b[..4].try_into().unwrap()) as f64,
            (b'I', 8) => i64::from_le_bytes(b[..8].try_into().unwrap()) as f64,
            _ => unreachable!("checked in the header"),
        }
    }
}

/// Reads a PCD file's cloud.
pub fn read(reader: impl BufRead) -> Result<PointCloud, IoError> {
    let mut lines = LineReader::new(reader);
    let mut keys: Vec<(String, Vec<String>, usize)> = Vec::new();
    let data = loop {
        let Some((n, line)) = lines.next_line()? else {
            return Err(IoError::truncated(F, "the header has no DATA line"));
        };
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or("").to_ascii_uppercase();
        let values: Vec<String> = words.map(str::to_string).collect();
        if key == "DATA" {
            break values.first().map(|v| v.to_ascii_lowercase()).unwrap_or_default();
        }
        keys.push((key, values, n));
    };
    let get = |key: &str| keys.iter().find(|(k, _, _)| k == key);
    let malformed = |n: usize, m: String| IoError::malformed(F, format!("line {n}"), m);
    let number = |key: &str| -> Result<Option<usize>, IoError> {
        match get(key) {
            None => Ok(None),
            Some((_, v, n)) => v
                .first()
                .and_then(|s| s.parse::<usize>().ok())
                .map(Some)
                .ok_or_else(|| malformed(*n, format!("{key} needs a non-negative integer, got {v:?}"))),
        }
    };
    let (_, names, fields_line) = get("FIELDS")
        .or_else(|| get("COLUMNS"))
        .ok_or_else(|| IoError::malformed(F, "header", "no FIELDS line"))?;
    let list = |key: &str, default: Option<&str>| -> Result<Vec<String>, IoError> {
        match (get(key), default) {
            (Some((_, v, n)), _) if v.len() != names.len() => Err(malformed(
                *n,
                format!("{key} has {} entries for {} fields", v.len(), names.len()),
            )),
            (Some((_, v, _)), _) => Ok(v.clone()),
            (None, Some(d)) => Ok(vec![d.to_string(); names.len()]),
            (None, None) => Err(IoError::malformed(F, "header", format!("no {key} line"))),
        }
    };
    let (sizes, types, counts) = (list("SIZE", None)?, list("TYPE", None)?, list("COUNT", Some("1"))?);
    let mut fields = Vec::with_capacity(names.len());
    for k in 0..names.len() {
        let size: usize = sizes[k].parse().unwrap_or(0);
        let kind = types[k].to_ascii_uppercase().bytes().next().unwrap_or(b'?');
        let count: usize = counts[k].parse().unwrap_or(0);
        let valid = match kind {
            b'F' => matches!(size, 4 | 8),
            b'U' | b'I' => matches!(size, 1 | 2 | 4 | 8),
            _ => false,
        };
        if !valid || count == 0 || count > 1 << 16 {
            return Err(malformed(
                *fields_line,
                format!(
                    "field '{}' has SIZE {} TYPE {} COUNT {}: expected F 4/8 or U/I 1/2/4/8, COUNT >= 1",
                    names[k], sizes[k], types[k], counts[k]
                ),
            ));
        }
        fields.push(Field {
            name: names[k].clone(),
            size,
            kind,
            count,
        });
    }
    let width = number("WIDTH")?;
    let height = number("HEIGHT")?.unwrap_or(1);
    let points = match (number("POINTS")?, width) {
        (Some(p), _) => p,
        (None, Some(w)) => w.saturating_mul(height),
        (None, None) => return Err(IoError::malformed(F, "header", "neither POINTS nor WIDTH")),
    };
    let grid = match width {
        Some(w) if height > 1 => {
            if w.checked_mul(height) != Some(points) {
                return Err(IoError::malformed(
                    F,
                    "header",
                    format!("WIDTH {w} x HEIGHT {height} is not POINTS {points}"),
                ));
            }
            Some((w, height))
        }
        _ => None,
    };
    let viewpoint = match get("VIEWPOINT") {
        Some((_, v, n)) => {
            let t: Vec<f64> = v.iter().take(3).filter_map(|s| s.parse().ok()).collect();
            if t.len() != 3 || !t.iter().all(|x| x.is_finite()) {
                return Err(malformed(
                    *n,
                    format!("VIEWPOINT needs tx ty tz qw qx qy qz, got {v:?}"),
                ));
            }
            Some(Point3::new(t[0], t[1], t[2]))
        }
        None => None,
    };
    let column = |name: &str| fields.iter().position(|f| f.name == name);
    let (Some(ix), Some(iy), Some(iz)) = (column("x"), column("y"), column("z")) else {
        return Err(malformed(*fields_line, format!("the fields {names:?} lack x, y or z")));
    };
    let normal_columns = match (column("normal_x"), column("normal_y"), column("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let colour_column = column("rgb")
        .or_else(|| column("rgba"))
        .filter(|&c| fields[c].size == 4);
    // Each field's offset in a binary record, and the record's size.
    let mut offsets = Vec::with_capacity(fields.len());
    let mut record = 0usize;
    for f in &fields {
        offsets.push(record);
        record += f.size * f.count;
    }
    // Bounded before allocating: a header may claim any count.
    const MAX_POINTS: usize = 1 << 28;
    if points > MAX_POINTS {
        return Err(IoError::malformed(
            F,
            "header",
            format!("{points} points is more than {MAX_POINTS}"),
        ));
    }
    let mut positions = Vec::with_capacity(points.min(1 << 20));
    let mut normals = normal_columns.map(|_| Vec::with_capacity(points.min(1 << 20)));
    let mut colours = colour_column.map(|_| Vec::with_capacity(points.min(1 << 20)));
    let mut push = |value: &dyn Fn(usize) -> f64, colour_bits: Option<u32>| {
        positions.push(Point3::new(value(ix), value(iy), value(iz)));
        if let (Some(n), Some([a, b, c])) = (normals.as_mut(), normal_columns) {
            n.push(Vector3::new(value(a), value(b), value(c)));
        }
        if let (Some(out), Some(bits)) = (colours.as_mut(), colour_bits) {
            out.push([(bits >> 16) as u8, (bits >> 8) as u8, bits as u8, 255]);
        }
    };
    match data.as_str() {
        "ascii" => {
            // Token positions of each field's first element.
            let mut starts = Vec::with_capacity(fields.len());
            let mut t = 0;
            for f in &fields {
                starts.push(t);
                t += f.count;
            }
            let tokens_per_point = t;
            for i in 0..points {
                let Some((n, line)) = lines.next_line()? else {
                    return Err(IoError::truncated(F, format!("{i} of {points} points")));
                };
                let tokens: Vec<&str> = line.split_whitespace().collect();
                if tokens.len() < tokens_per_point {
                    return Err(malformed(
                        n,
                        format!("{} values for {tokens_per_point} field elements", tokens.len()),
                    ));
                }
                let mut parsed = vec![0.0; fields.len()];
                for (k, f) in fields.iter().enumerate() {
                    if [Some(ix), Some(iy), Some(iz)].contains(&Some(k))
                        || normal_columns.is_some_and(|c| c.contains(&k))
                    {
                        let s = tokens[starts[k]];
                        parsed[k] = s
                            .parse::<f64>()
                            .map_err(|_| malformed(n, format!("'{s}' is not a number (field {})", f.name)))?;
                    }
                }
                // PCL writes a packed rgb float as its integer bits' float value.
                let bits = colour_column.map(|c| {
                    let s = tokens[starts[c]];
                    s.parse::<u32>()
                        .ok()
                        .or_else(|| s.parse::<f32>().ok().map(f32::to_bits))
                        .unwrap_or(0)
                });
                push(&|k| parsed[k], bits);
            }
        }
        "binary" => {
            let mut reader = lines.into_inner();
            let mut buf = vec![0u8; record];
            for i in 0..points {
                reader
                    .read_exact(&mut buf)
                    .map_err(|_| IoError::truncated(F, format!("{i} of {points} binary points")))?;
                let bits =
                    colour_column.map(|c| u32::from_le_bytes(buf[offsets[c]..offsets[c] + 4].try_into().unwrap()));
                push(&|k| fields[k].value(&buf[offsets[k]..]), bits);
            }
        }
        "binary_compressed" => {
            return Err(IoError::Unsupported(
                "PCD DATA binary_compressed (LZF) is not read; rewrite the file as binary (PCL: \
                 pcl_convert_pcd_ascii_binary in.pcd out.pcd 1)"
                    .into(),
            ));
        }
        other => {
            return Err(IoError::malformed(
                F,
                "header",
                format!("DATA '{other}': expected ascii, binary or binary_compressed"),
            ));
        }
    }
    Ok(PointCloud {
        positions,
        normals,
        colors: colours,
        grid,
        viewpoint,
    })
}

/// Writes `cloud` as a binary PCD (`x y z` as F 4, plus `normal_*` and `rgb`
/// when present), atomically, for PCL and tests.
pub fn write(path: impl AsRef<std::path::Path>, cloud: &PointCloud, binary: bool) -> Result<(), IoError> {
    cloud.validate()?;
    super::write_atomically(path.as_ref(), |w| {
        let n = cloud.positions.len();
        let (width, height) = cloud.grid.unwrap_or((n, 1));
        let mut fields = vec!["x", "y", "z"];
        if cloud.normals.is_some() {
            fields.extend(["normal_x", "normal_y", "normal_z"]);
        }
        if cloud.colors.is_some() {
            fields.push("rgb");
        }
        let k = fields.len();
        let v = cloud.viewpoint.unwrap_or_else(Point3::origin);
        let header = format!(
            "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\n\
             WIDTH {width}\nHEIGHT {height}\nVIEWPOINT {} {} {} 1 0 0 0\nPOINTS {n}\nDATA {}\n",
            fields.join(" "),
            vec!["4"; k].join(" "),
            (0..k)
                .map(|i| if fields[i] == "rgb" { "U" } else { "F" })
                .collect::<Vec<_>>()
                .join(" "),
            vec!["1"; k].join(" "),
            v.x,
            v.y,
            v.z,
            if binary { "binary" } else { "ascii" }
        );
        super::w(w.write_all(header.as_bytes()))?;
        for i in 0..n {
            let p = cloud.positions[i];
            let mut values = vec![p.x as f32, p.y as f32, p.z as f32];
            if let Some(normals) = &cloud.normals {
                values.extend(normals[i].iter().map(|x| *x as f32));
            }
            let rgb = cloud.colors.as_ref().map(|c| {
                let [r, g, b, a] = c[i];
                (a as u32) << 24 | (r as u32) << 16 | (g as u32) << 8 | b as u32
            });
            if binary {
                for x in &values {
                    super::w(w.write_all(&x.to_le_bytes()))?;
                }
                if let Some(bits) = rgb {
                    super::w(w.write_all(&bits.to_le_bytes()))?;
                }
            } else {
                let mut line: Vec<String> = values.iter().map(|x| x.to_string()).collect();
                if let Some(bits) = rgb {
                    line.push(bits.to_string());
                }
                super::w(writeln!(w, "{}", line.join(" ")))?;
            }
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> PointCloud {
        PointCloud {
            positions: vec![
                Point3::new(1.0, 2.0, 3.0),
                Point3::new(f64::NAN, f64::NAN, f64::NAN),
                Point3::new(-1.5, 0.25, 4.0),
                Point3::new(0.0, 0.0, 5.0),
            ],
            normals: Some(vec![Vector3::z(); 4]),
            colors: Some(vec![[255, 128, 0, 255], [0, 0, 0, 255], [1, 2, 3, 255], [9, 9, 9, 255]]),
            grid: Some((2, 2)),
            viewpoint: Some(Point3::new(0.0, 0.0, -1.0)),
        }
    }

    #[test]
    fn ascii_and_binary_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        for binary in [false, true] {
            let path = dir.path().join(format!("c{binary}.pcd"));
            write(&path, &cloud(), binary).unwrap();
            let back = read(std::io::BufReader::new(std::fs::File::open(&path).unwrap())).unwrap();
            let c = cloud();
            assert_eq!(back.grid, Some((2, 2)));
            assert_eq!(back.viewpoint, c.viewpoint);
            assert_eq!(back.colors, c.colors);
            assert_eq!(back.normals, c.normals);
            assert!(back.positions[1].x.is_nan());
            assert_eq!(back.positions[2], c.positions[2]);
        }
    }

    #[test]
    fn pcl_headers_with_padding_and_packed_float_colour() {
        // As PCL writes PointXYZRGB (padding field, rgb as a float's bits) and PointNormal.
        let rgb = f32::from_bits(0x00ff8000);
        let text = format!(
            "# .PCD v.7\nVERSION .7\nFIELDS x y z _ rgb\nSIZE 4 4 4 1 4\nTYPE F F F U F\nCOUNT 1 1 1 4 1\n\
             WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 0 0 0 0 {rgb:e}\nnan nan nan 0 0 0 0 {rgb:e}\n"
        );
        let c = read(text.as_bytes()).unwrap();
        assert_eq!(c.positions.len(), 2);
        assert_eq!(c.grid, None);
        assert_eq!(c.colors.unwrap()[0], [255, 128, 0, 255]);
        let mut bin =
            b"VERSION 0.7\nFIELDS x y z curvature\nSIZE 8 8 8 4\nTYPE F F F F\nWIDTH 1\nPOINTS 1\nDATA binary\n"
                .to_vec();
        for x in [0.5f64, 1.5, 2.5] {
            bin.extend(x.to_le_bytes());
        }
        bin.extend(1f32.to_le_bytes());
        let c = read(&bin[..]).unwrap();
        assert_eq!(c.positions, vec![Point3::new(0.5, 1.5, 2.5)]);
    }

    #[test]
    fn malformed_files_are_named_errors() {
        let cases: &[(&[u8], &str)] = &[
            (
                b"VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n",
                "lack x, y or z",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n",
                "SIZE has 2 entries",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n",
                "1 of 2 points",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 two 3\n",
                "'two' is not a number",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA binary\n\0\0\0\0",
                "of 3 binary points",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n",
                "binary_compressed",
            ),
            (
                b"FIELDS x y z\nSIZE 3 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n",
                "SIZE 3",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 2\nPOINTS 5\nDATA ascii\n",
                "is not POINTS",
            ),
            (
                b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 999999999999\nDATA binary\n",
                "more than",
            ),
            (b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\n", "no DATA"),
        ];
        for (bytes, expected) in cases {
            let e = read(*bytes).unwrap_err().to_string();
            assert!(e.contains(expected), "{e} (expected '{expected}')");
        }
    }
}
