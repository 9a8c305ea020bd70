//! PLY (Stanford polygon file format): ASCII and binary, little and big
//! endian, any property order and scalar type, polygons triangulated.
//!
//! Vertex properties read: `x y z`, `nx ny nz`, `red green blue [alpha]`
//! (`uchar`, or floats in [0, 1]), texture coordinates as `u v`, `s t`,
//! `texture_u texture_v` or `texture_s texture_t`. Faces: the list property
//! `vertex_indices` (or `vertex_index`). Every other element and property is
//! skipped. Data is read as a stream, one record at a time.

use super::text::{LineReader, Tokens, parse_f64, parse_i64};
use super::{IoError, WriteOptions, push_fan, unit_to_u8, w};
use crate::mesh::TriMesh;
use nalgebra::{Point3, Vector3};
use std::io::{BufRead, Read, Write};

const FORMAT: &str = "PLY";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Decodes one value of this type from the front of `b`.
    fn decode(self, b: &[u8], big_endian: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => get!(i16, 2),
            Scalar::U16 => get!(u16, 2),
            Scalar::I32 => get!(i32, 4),
            Scalar::U32 => get!(u32, 4),
            Scalar::F32 => get!(f32, 4),
            Scalar::F64 => get!(f64, 8),
        }
    }
}

#[derive(Clone, Debug)]
enum Property {
    Scalar { name: String, ty: Scalar },
    List { name: String, count: Scalar, item: Scalar },
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar { name, .. } | Property::List { name, .. } => name,
        }
    }
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Encoding {
    Ascii,
    LittleEndian,
    BigEndian,
}

/// Where a vertex property's value goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    Position(usize),
    Normal(usize),
    Color(usize),
    Uv(usize),
    Skip,
}

fn vertex_slot(name: &str) -> Slot {
    match name {
        "x" => Slot::Position(0),
        "y" => Slot::Position(1),
        "z" => Slot::Position(2),
        "nx" => Slot::Normal(0),
        "ny" => Slot::Normal(1),
        "nz" => Slot::Normal(2),
        "red" | "diffuse_red" => Slot::Color(0),
        "green" | "diffuse_green" => Slot::Color(1),
        "blue" | "diffuse_blue" => Slot::Color(2),
        "alpha" => Slot::Color(3),
        "u" | "s" | "texture_u" | "texture_s" => Slot::Uv(0),
        "v" | "t" | "texture_v" | "texture_t" => Slot::Uv(1),
        _ => Slot::Skip,
    }
}

fn header_error(line: usize, message: impl Into<String>) -> IoError {
    IoError::malformed(FORMAT, format!("header line {line}"), message)
}

fn read_header<R: BufRead>(lines: &mut LineReader<R>) -> Result<(Encoding, Vec<Element>), IoError> {
    match lines.next_line()? {
        Some((_, l)) if l.trim() == "ply" => {}
        Some(_) => return Err(header_error(1, "the file does not start with 'ply'")),
        None => return Err(IoError::truncated(FORMAT, "empty file")),
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((n, line)) = lines.next_line()? else {
            return Err(IoError::truncated(FORMAT, "the header has no 'end_header'"));
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, version] => {
                if !version.starts_with('1') {
                    return Err(header_error(n, format!("unsupported PLY version {version}")));
                }
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::LittleEndian,
                    "binary_big_endian" => Encoding::BigEndian,
                    other => return Err(header_error(n, format!("unknown format '{other}'"))),
                });
            }
            ["element", name, count] => {
                let count = count
                    .parse::<usize>()
                    .map_err(|_| header_error(n, format!("element count '{count}' is not a count")))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let element = elements
                    .last_mut()
                    .ok_or_else(|| header_error(n, "property before any element"))?;
                let count = Scalar::parse(count).filter(|s| s.is_integer());
                let count = count.ok_or_else(|| header_error(n, "list counts must have an integer type"))?;
                let item = Scalar::parse(item).ok_or_else(|| header_error(n, format!("unknown type '{item}'")))?;
                element.properties.push(Property::List {
                    name: name.to_string(),
                    count,
                    item,
                });
            }
            ["property", ty, name] => {
                let element = elements
                    .last_mut()
                    .ok_or_else(|| header_error(n, "property before any element"))?;
                let ty = Scalar::parse(ty).ok_or_else(|| header_error(n, format!("unknown type '{ty}'")))?;
                element.properties.push(Property::Scalar {
                    name: name.to_string(),
                    ty,
                });
            }
            ["end_header"] => break,
            _ => return Err(header_error(n, format!("cannot read '{line}'"))),
        }
    }
    let encoding = encoding.ok_or_else(|| header_error(lines.line(), "the header has no 'format' line"))?;
    Ok((encoding, elements))
}

/// Produces the values of one element record, property by property.
trait ValueSource {
    fn scalar(&mut self, ty: Scalar, context: &Context) -> Result<f64, IoError>;
}

struct Context<'a> {
    element: &'a str,
    index: usize,
}

impl Context<'_> {
    fn at(&self) -> String {
        format!("{} {}", self.element, self.index)
    }
}

struct Binary<R> {
    reader: R,
    big_endian: bool,
}

impl<R: Read> ValueSource for Binary<R> {
    #[inline]
    fn scalar(&mut self, ty: Scalar, cx: &Context) -> Result<f64, IoError> {
        let mut buf = [0u8; 8];
        let bytes = &mut buf[..ty.size()];
        self.reader.read_exact(bytes).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => IoError::truncated(FORMAT, format!("in {}", cx.at())),
            _ => IoError::stream(e),
        })?;
        Ok(ty.decode(bytes, self.big_endian))
    }
}

struct Ascii<R> {
    tokens: Tokens<R>,
}

impl<R: BufRead> ValueSource for Ascii<R> {
    fn scalar(&mut self, ty: Scalar, cx: &Context) -> Result<f64, IoError> {
        let token = self.tokens.expect(FORMAT, &format!("in {}", cx.at()))?;
        let line = self.tokens.line();
        if ty.is_integer() {
            Ok(parse_i64(&token, FORMAT, line)? as f64)
        } else {
            parse_f64(&token, FORMAT, line)
        }
    }
}

/// Reads a PLY mesh from a stream.
pub fn read(reader: impl BufRead) -> Result<TriMesh, IoError> {
    let mut lines = LineReader::new(reader);
    let (encoding, elements) = read_header(&mut lines)?;
    let reader = lines.into_inner();
    match encoding {
        Encoding::Ascii => read_body(
            &elements,
            &mut Ascii {
                tokens: Tokens::new(LineReader::new(reader), false),
            },
        ),
        e => read_body(
            &elements,
            &mut Binary {
                reader,
                big_endian: e == Encoding::BigEndian,
            },
        ),
    }
}

fn read_body(elements: &[Element], src: &mut impl ValueSource) -> Result<TriMesh, IoError> {
    let mut mesh = TriMesh::default();
    let mut polygon: Vec<u32> = Vec::new();
    for element in elements {
        // Never trust a count for an allocation: the data may be shorter.
        let reserve = element.count.min(1 << 24);
        let is_vertex = element.name == "vertex";
        let is_face = element.name == "face";
        let slots: Vec<Slot> = element
            .properties
            .iter()
            .map(|p| if is_vertex { vertex_slot(p.name()) } else { Slot::Skip })
            .collect();
        let has = |f: fn(Slot) -> bool| slots.iter().any(|&s| f(s));
        if is_vertex {
            if !(0..3).all(|a| slots.contains(&Slot::Position(a))) {
                return Err(IoError::malformed(
                    FORMAT,
                    "header",
                    "the vertex element lacks x, y or z",
                ));
            }
            mesh.positions.reserve(reserve);
            if has(|s| matches!(s, Slot::Normal(_))) {
                mesh.normals = Some(Vec::with_capacity(reserve));
            }
            if has(|s| matches!(s, Slot::Color(_))) {
                mesh.colors = Some(Vec::with_capacity(reserve));
            }
            if has(|s| matches!(s, Slot::Uv(_))) {
                mesh.uvs = Some(Vec::with_capacity(reserve));
            }
        }
        let face_list =
            if is_face {
                let found = element.properties.iter().position(
                    |p| matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index"),
                );
                Some(found.ok_or_else(|| {
                    IoError::malformed(FORMAT, "header", "the face element has no vertex_indices list")
                })?)
            } else {
                None
            };
        if is_face {
            mesh.triangles.reserve(reserve);
        }
        for index in 0..element.count {
            let cx = Context {
                element: &element.name,
                index,
            };
            let mut p = [0.0; 3];
            let mut nrm = [0.0; 3];
            let mut rgba = [0.0, 0.0, 0.0, 255.0];
            let mut uv = [0.0; 2];
            let mut float_color = false;
            for (k, prop) in element.properties.iter().enumerate() {
                match prop {
                    Property::Scalar { ty, .. } => {
                        let v = src.scalar(*ty, &cx)?;
                        match slots[k] {
                            Slot::Position(a) => p[a] = v,
                            Slot::Normal(a) => nrm[a] = v,
                            Slot::Color(a) => {
                                rgba[a] = v;
                                float_color |= !ty.is_integer();
                            }
                            Slot::Uv(a) => uv[a] = v,
                            Slot::Skip => {}
                        }
                    }
                    Property::List { count, item, .. } => {
                        let len = src.scalar(*count, &cx)?;
                        if len < 0.0 {
                            return Err(IoError::malformed(
                                FORMAT,
                                cx.at(),
                                format!("negative list length {len}"),
                            ));
                        }
                        let is_indices = face_list == Some(k);
                        if is_indices && !item.is_integer() {
                            return Err(IoError::malformed(
                                FORMAT,
                                "header",
                                "vertex indices must have an integer type",
                            ));
                        }
                        polygon.clear();
                        for _ in 0..len as usize {
                            let v = src.scalar(*item, &cx)?;
                            if is_indices {
                                if !(0.0..=u32::MAX as f64).contains(&v) {
                                    return Err(IoError::malformed(
                                        FORMAT,
                                        cx.at(),
                                        format!("vertex index {v} is out of range"),
                                    ));
                                }
                                polygon.push(v as u32);
                            }
                        }
                        if is_indices {
                            push_fan(&polygon, &mut mesh.triangles);
                        }
                    }
                }
            }
            if is_vertex {
                mesh.positions.push(Point3::from(p));
                if let Some(n) = mesh.normals.as_mut() {
                    n.push(Vector3::from(nrm));
                }
                if let Some(c) = mesh.colors.as_mut() {
                    let to_u8 = |x: f64| {
                        if float_color {
                            unit_to_u8(x)
                        } else {
                            x.clamp(0.0, 255.0) as u8
                        }
                    };
                    if float_color && rgba[3] == 255.0 {
                        rgba[3] = 1.0;
                    }
                    c.push(rgba.map(to_u8));
                }
                if let Some(t) = mesh.uvs.as_mut() {
                    t.push(uv);
                }
            }
        }
    }
    Ok(mesh)
}

/// Writes a PLY mesh. Positions, normals and texture coordinates are
/// `double` (or `float` with `single_precision`), colours `uchar` RGBA,
/// faces `list uchar int vertex_indices`.
pub fn write(out: &mut dyn Write, mesh: &TriMesh, options: WriteOptions) -> Result<(), IoError> {
    if mesh.positions.len() > i32::MAX as usize {
        return Err(IoError::Unsupported(
            "PLY output holds at most 2^31 - 1 vertices".into(),
        ));
    }
    let real = if options.single_precision { "float" } else { "double" };
    let format = if options.binary {
        "binary_little_endian"
    } else {
        "ascii"
    };
    let mut header = format!(
        "ply\nformat {format} 1.0\ncomment written by morphface {}\nelement vertex {}\n",
        env!("CARGO_PKG_VERSION"),
        mesh.positions.len()
    );
    for axis in ["x", "y", "z"] {
        header += &format!("property {real} {axis}\n");
    }
    if mesh.normals.is_some() {
        for axis in ["nx", "ny", "nz"] {
            header += &format!("property {real} {axis}\n");
        }
    }
    if mesh.colors.is_some() {
        for c in ["red", "green", "blue", "alpha"] {
            header += &format!("property uchar {c}\n");
        }
    }
    if mesh.uvs.is_some() {
        header += &format!("property {real} texture_u\nproperty {real} texture_v\n");
    }
    header += &format!(
        "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.triangles.len()
    );
    w(out.write_all(header.as_bytes()))?;

    let mut record: Vec<u8> = Vec::with_capacity(128);
    for v in 0..mesh.positions.len() {
        record.clear();
        let mut reals: Vec<f64> = mesh.positions[v].coords.iter().copied().collect();
        if let Some(n) = &mesh.normals {
            reals.extend(n[v].iter());
        }
        let color = mesh.colors.as_ref().map(|c| c[v]);
        let uv = mesh.uvs.as_ref().map(|t| t[v]);
        if options.binary {
            let put = |x: f64, rec: &mut Vec<u8>| {
                if options.single_precision {
                    rec.extend_from_slice(&(x as f32).to_le_bytes());
                } else {
                    rec.extend_from_slice(&x.to_le_bytes());
                }
            };
            for &x in &reals {
                put(x, &mut record);
            }
            if let Some(c) = color {
                record.extend_from_slice(&c);
            }
            if let Some(t) = uv {
                put(t[0], &mut record);
                put(t[1], &mut record);
            }
        } else {
            let mut fields: Vec<String> = reals
                .iter()
                .map(|&x| {
                    if options.single_precision {
                        (x as f32).to_string()
                    } else {
                        x.to_string()
                    }
                })
                .collect();
            if let Some(c) = color {
                fields.extend(c.iter().map(|x| x.to_string()));
            }
            if let Some(t) = uv {
                fields.extend(t.iter().map(|&x| {
                    if options.single_precision {
                        (x as f32).to_string()
                    } else {
                        x.to_string()
                    }
                }));
            }
            record.extend_from_slice(fields.join(" ").as_bytes());
            record.push(b'\n');
        }
        w(out.write_all(&record))?;
    }
    for t in &mesh.triangles {
        if options.binary {
            let mut rec = [0u8; 13];
            rec[0] = 3;
            for k in 0..3 {
                rec[1 + 4 * k..5 + 4 * k].copy_from_slice(&(t[k] as i32).to_le_bytes());
            }
            w(out.write_all(&rec))?;
        } else {
            w(writeln!(out, "3 {} {} {}", t[0], t[1], t[2]))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header_and(body: &[u8], header: &str) -> Vec<u8> {
        let mut v = header.as_bytes().to_vec();
        v.extend_from_slice(body);
        v
    }

    #[test]
    fn big_endian_with_odd_property_order_and_quads() {
        let header = "ply\r\nformat binary_big_endian 1.0\r\nelement vertex 4\r\nproperty uchar red\r\nproperty float z\r\nproperty double x\r\nproperty short junk\r\nproperty float y\r\nelement face 1\r\nproperty int flags\r\nproperty list ushort uint vertex_indices\r\nelement edge 1\r\nproperty list uchar int vertex_indices\r\nend_header\r\n";
        let mut body = Vec::new();
        for (i, (x, y, z)) in [(0.0, 0.0, 0.5), (1.0, 0.0, 0.5), (1.0, 1.0, 0.5), (0.0, 1.0, 0.5)]
            .into_iter()
            .enumerate()
        {
            body.push(10 * i as u8);
            body.extend_from_slice(&(z as f32).to_be_bytes());
            body.extend_from_slice(&f64::to_be_bytes(x));
            body.extend_from_slice(&7i16.to_be_bytes());
            body.extend_from_slice(&(y as f32).to_be_bytes());
        }
        body.extend_from_slice(&99i32.to_be_bytes());
        body.extend_from_slice(&4u16.to_be_bytes());
        for i in [0u32, 1, 2, 3] {
            body.extend_from_slice(&i.to_be_bytes());
        }
        body.extend_from_slice(&[2, 0, 0, 0, 0, 0, 0, 0, 1]);
        let m = read(&header_and(&body, header)[..]).unwrap();
        assert_eq!(m.positions[2], Point3::new(1.0, 1.0, 0.5));
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.colors.unwrap()[3], [30, 0, 0, 255]);
    }

    #[test]
    fn ascii_round_trip_keeps_attributes() {
        let mut m = crate::mesh::test_meshes::octahedron();
        m.normals = Some(m.positions.iter().map(|p| p.coords * 0.5).collect());
        m.colors = Some((0..6).map(|i| [i * 40, 3, 200, 255 - i]).collect());
        m.uvs = Some((0..6).map(|i| [0.1 * i as f64, 1.0 / 3.0]).collect());
        for binary in [false, true] {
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
            assert_eq!(read(&buf[..]).unwrap(), m);
        }
    }

    #[test]
    fn truncated_and_malformed_files_are_errors() {
        let mut buf = Vec::new();
        write(
            &mut buf,
            &crate::mesh::test_meshes::octahedron(),
            WriteOptions::default(),
        )
        .unwrap();
        let err = read(&buf[..buf.len() - 5]).unwrap_err();
        assert!(matches!(err, IoError::Truncated { .. }), "{err}");
        assert!(err.to_string().contains("face 7"), "{err}");
        let err = read(&b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n"[..]).unwrap_err();
        assert!(err.to_string().contains("lacks x, y or z"), "{err}");
        let err = read(&b"plx\n"[..]).unwrap_err();
        assert!(err.to_string().contains("does not start with 'ply'"));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(read(&huge[..]), Err(IoError::Truncated { .. })));
    }
}
