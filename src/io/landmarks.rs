//! Landmark files: 3D points in a fixed order (iBUG 68 for faces), in the
//! units of the mesh they belong to. A missing landmark is a point whose
//! coordinates are NaN, so that the order, and with it each point's meaning,
//! is kept.
//!
//! | format | extension | content |
//! |---|---|---|
//! | plain text | any other | one `x y z` per line (commas allowed); `nan nan nan` for a missing point; `#` comments |
//! | MeshLab picked points | `.pp` | XML `<point x= y= z= name= active=/>`; an inactive point is missing |
//! | Bosphorus | `.lm3` | a count line, then a label line and an `x y z` line per landmark |
//! | BU-3DFE | `.bnd` | one `x y z` or `index x y z` per line |

use super::IoError;
use super::text::{LineReader, parse_f64, parse_i64};
use nalgebra::Point3;
use std::io::BufRead;
use std::path::Path;

/// Landmark points with optional labels (one per point when present).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Landmarks {
    pub points: Vec<Point3<f64>>,
    pub labels: Vec<String>,
}

impl Landmarks {
    /// Whether point `i` is present (all coordinates finite).
    pub fn is_present(&self, i: usize) -> bool {
        self.points[i].iter().all(|x| x.is_finite())
    }

    pub fn present_count(&self) -> usize {
        (0..self.points.len()).filter(|&i| self.is_present(i)).count()
    }
}

/// A landmark file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandmarkFormat {
    Text,
    PickedPoints,
    Bosphorus,
    Bu3dfe,
}

impl LandmarkFormat {
    pub fn from_path(path: &Path) -> LandmarkFormat {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("pp") => LandmarkFormat::PickedPoints,
            Some("lm3") => LandmarkFormat::Bosphorus,
            Some("bnd") => LandmarkFormat::Bu3dfe,
            _ => LandmarkFormat::Text,
        }
    }
}

/// Reads landmarks, choosing the format from the extension.
pub fn read_landmarks(path: impl AsRef<Path>) -> Result<Landmarks, IoError> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })?;
    read_landmarks_from(std::io::BufReader::new(file), LandmarkFormat::from_path(path)).map_err(|e| IoError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// Reads landmarks of the given format from a stream.
pub fn read_landmarks_from(reader: impl BufRead, format: LandmarkFormat) -> Result<Landmarks, IoError> {
    let landmarks = match format {
        LandmarkFormat::Text => read_columns(reader, "landmark text", false)?,
        LandmarkFormat::Bu3dfe => read_columns(reader, "BND", true)?,
        LandmarkFormat::PickedPoints => read_pp(reader)?,
        LandmarkFormat::Bosphorus => read_lm3(reader)?,
    };
    if landmarks.points.is_empty() {
        return Err(IoError::malformed("landmark", "file", "no landmark points found"));
    }
    Ok(landmarks)
}

fn read_columns(reader: impl BufRead, format: &'static str, allow_index: bool) -> Result<Landmarks, IoError> {
    let mut lines = LineReader::new(reader);
    let mut points = Vec::new();
    while let Some((n, line)) = lines.next_line()? {
        let body = line.split('#').next().unwrap_or("");
        let words: Vec<&str> = body.split([' ', '\t', ',', ';']).filter(|w| !w.is_empty()).collect();
        let xyz = match words.len() {
            0 => continue,
            3 => &words[..],
            4 if allow_index => &words[1..],
            k => {
                return Err(IoError::malformed(
                    format,
                    format!("line {n}"),
                    format!("expected 3 coordinates, found {k} values"),
                ));
            }
        };
        points.push(Point3::new(
            parse_f64(xyz[0], format, n)?,
            parse_f64(xyz[1], format, n)?,
            parse_f64(xyz[2], format, n)?,
        ));
    }
    Ok(Landmarks {
        points,
        labels: Vec::new(),
    })
}

fn read_pp(mut reader: impl BufRead) -> Result<Landmarks, IoError> {
    let mut text = String::new();
    reader.read_to_string(&mut text).map_err(IoError::stream)?;
    // MeshLab writes `<!DOCTYPE PickedPoints>`.
    let options = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(&text, options)
        .map_err(|e| IoError::malformed("PP", format!("{}", e.pos()), e.to_string()))?;
    let mut out = Landmarks::default();
    for node in doc.descendants().filter(|n| n.has_tag_name("point")) {
        let coord = |a: &str| -> Result<f64, IoError> {
            let v = node.attribute(a).ok_or_else(|| {
                IoError::malformed(
                    "PP",
                    format!("point {}", out.points.len()),
                    format!("missing attribute '{a}'"),
                )
            })?;
            parse_f64(v, "PP", doc.text_pos_at(node.range().start).row as usize)
        };
        let mut p = Point3::new(coord("x")?, coord("y")?, coord("z")?);
        if node.attribute("active") == Some("0") {
            p = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        }
        out.points.push(p);
        out.labels.push(node.attribute("name").unwrap_or("").to_string());
    }
    Ok(out)
}

fn read_lm3(reader: impl BufRead) -> Result<Landmarks, IoError> {
    let mut lines = LineReader::new(reader);
    let mut out = Landmarks::default();
    let mut label: Option<String> = None;
    while let Some((n, line)) = lines.next_line()? {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.ends_with("landmarks:") {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let numeric = words.len() == 3 && words.iter().all(|w| w.parse::<f64>().is_ok());
        if numeric {
            let Some(name) = label.take() else {
                return Err(IoError::malformed(
                    "LM3",
                    format!("line {n}"),
                    "coordinates without a label line before them",
                ));
            };
            out.points.push(Point3::new(
                parse_f64(words[0], "LM3", n)?,
                parse_f64(words[1], "LM3", n)?,
                parse_f64(words[2], "LM3", n)?,
            ));
            out.labels.push(name);
        } else {
            if let Some(prev) = label.replace(line.to_string()) {
                return Err(IoError::malformed(
                    "LM3",
                    format!("line {n}"),
                    format!("label '{prev}' has no coordinates"),
                ));
            }
        }
    }
    if let Some(name) = label {
        return Err(IoError::truncated("LM3", format!("label '{name}' has no coordinates")));
    }
    Ok(out)
}

/// Writes landmarks as plain text, one `x y z` per line (`nan nan nan` for missing points).
pub fn write_landmarks_text(path: impl AsRef<Path>, points: &[Point3<f64>]) -> Result<(), IoError> {
    super::write_atomically(path.as_ref(), |out| {
        for p in points {
            super::w(writeln!(out, "{} {} {}", p.x, p.y, p.z))?;
        }
        Ok(())
    })
}

/// Reads vertex indices, one non-negative integer per line (`#` comments
/// allowed): a template's landmark vertices or a list of observed vertices.
pub fn read_vertex_indices(path: impl AsRef<Path>) -> Result<Vec<u32>, IoError> {
    let path = path.as_ref();
    let file = std::fs::File::open(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })?;
    let mut lines = LineReader::new(std::io::BufReader::new(file));
    let mut out = Vec::new();
    let wrap = |e: IoError| IoError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    };
    while let Some((n, line)) = lines.next_line().map_err(wrap)? {
        let body = line.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let v = parse_i64(body, "index list", n).map_err(wrap)?;
        out.push(super::text::to_index(v, "index list", n).map_err(wrap)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_with_missing_points() {
        let l = read_landmarks_from("1 2 3\n\n# c\nnan nan nan\n4,5,6\n".as_bytes(), LandmarkFormat::Text).unwrap();
        assert_eq!(l.points.len(), 3);
        assert!(!l.is_present(1));
        assert_eq!(l.present_count(), 2);
        let err = read_landmarks_from("1 2\n".as_bytes(), LandmarkFormat::Text).unwrap_err();
        assert!(err.to_string().contains("line 1"), "{err}");
    }

    #[test]
    fn meshlab_picked_points() {
        let xml = r#"<!DOCTYPE PickedPoints><PickedPoints><DocumentData><DataFileName name="a.ply"/></DocumentData>
<point x="1.5" y="-2" z="3" active="1" name="nose"/><point x="0" y="0" z="0" active="0" name="chin"/></PickedPoints>"#;
        let l = read_landmarks_from(xml.as_bytes(), LandmarkFormat::PickedPoints).unwrap();
        assert_eq!(l.points[0], Point3::new(1.5, -2.0, 3.0));
        assert!(!l.is_present(1));
        assert_eq!(l.labels, vec!["nose", "chin"]);
    }

    #[test]
    fn bosphorus_lm3() {
        let text =
            "# 3D landmark coordinates\n2 landmarks:\nOuter left eyebrow\n-48.9 33.2 -40.4\nNose tip\n0.1 -2.5 10\n";
        let l = read_landmarks_from(text.as_bytes(), LandmarkFormat::Bosphorus).unwrap();
        assert_eq!(l.labels[1], "Nose tip");
        assert_eq!(l.points[1], Point3::new(0.1, -2.5, 10.0));
        let bad = "2 landmarks:\nA\nB\n1 2 3\n";
        assert!(read_landmarks_from(bad.as_bytes(), LandmarkFormat::Bosphorus).is_err());
    }

    #[test]
    fn bu3dfe_bnd_with_or_without_index() {
        let l = read_landmarks_from("1 10.0 20.0 30.0\n2 11 21 31\n".as_bytes(), LandmarkFormat::Bu3dfe).unwrap();
        assert_eq!(l.points[1], Point3::new(11.0, 21.0, 31.0));
        let l = read_landmarks_from("10 20 30\n".as_bytes(), LandmarkFormat::Bu3dfe).unwrap();
        assert_eq!(l.points[0], Point3::new(10.0, 20.0, 30.0));
    }
}
