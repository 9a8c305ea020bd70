//! NumPy `.npz` archives, as the ICT face model ships: the arrays that make a
//! face template (`neutral`, `triangles`, `landmarks_multipie68`).

use super::IoError;
use crate::mesh::TriMesh;
use nalgebra::Point3;
use std::path::Path;

/// An array read from an archive, converted to `f64`, with its shape.
pub struct Array {
    pub shape: Vec<u64>,
    pub data: Vec<f64>,
}

fn unsupported(name: &str, dtype: &str) -> IoError {
    IoError::Unsupported(format!(
        "npz array '{name}' has dtype {dtype}; expected a float or integer array"
    ))
}

/// Reads array `name` of an `.npz` archive as `f64` (from any float or
/// integer dtype).
pub fn read_array(path: &Path, name: &str) -> Result<Array, IoError> {
    let file = std::fs::File::open(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })?;
    read_array_from(std::io::BufReader::new(file), name).map_err(|e| IoError::InFile {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// Reads array `name` from an `.npz` archive in any seekable reader (a file, or bytes in memory).
pub fn read_array_from(reader: impl std::io::Read + std::io::Seek, name: &str) -> Result<Array, IoError> {
    let malformed = |message: String| IoError::malformed("NPZ", name.to_string(), message);
    let mut archive = zip::ZipArchive::new(reader).map_err(|e| malformed(format!("not a zip archive: {e}")))?;
    let entry = archive
        .by_name(&format!("{name}.npy"))
        .map_err(|_| malformed("no such array in the archive".into()))?;
    let npy = npyz::NpyFile::new(std::io::BufReader::new(entry)).map_err(IoError::stream)?;
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype();
    let descr = dtype.descr();
    let e = IoError::stream;
    let data: Vec<f64> = match descr.trim_matches('\'').trim_start_matches(['<', '>', '|', '=']) {
        "f4" => npy.into_vec::<f32>().map_err(e)?.into_iter().map(f64::from).collect(),
        "f8" => npy.into_vec::<f64>().map_err(e)?,
        "i2" => npy.into_vec::<i16>().map_err(e)?.into_iter().map(f64::from).collect(),
        "i4" => npy.into_vec::<i32>().map_err(e)?.into_iter().map(f64::from).collect(),
        "i8" => npy
            .into_vec::<i64>()
            .map_err(e)?
            .into_iter()
            .map(|x| x as f64)
            .collect(),
        "u4" => npy.into_vec::<u32>().map_err(e)?.into_iter().map(f64::from).collect(),
        other => return Err(unsupported(name, other)),
    };
    Ok(Array { shape, data })
}

/// Whether the `.npz` archive at `path` holds array `name` (optional arrays
/// of newer writers).
pub fn has_array(path: &Path, name: &str) -> Result<bool, IoError> {
    let file = std::fs::File::open(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })?;
    let archive = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| IoError::malformed("NPZ", path.display().to_string(), format!("not a zip archive: {e}")))?;
    let entry = format!("{name}.npy");
    Ok(archive.index_for_name(&entry).is_some())
}

/// An array to write into an `.npz` archive.
pub enum NpyData<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
    I16(&'a [i16]),
    I64(&'a [i64]),
    /// Fixed-width unicode strings (`<U{longest}`), as NumPy stores `str` arrays.
    Str(&'a [String]),
}

/// Writes arrays (name, shape, data) as a deflate-compressed `.npz` archive
/// that NumPy's `np.load` reads.
pub fn write_npz(path: &Path, arrays: &[(&str, Vec<u64>, NpyData)]) -> Result<(), IoError> {
    super::write_atomically(path, |out| {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut zip = zip::ZipWriter::new(&mut buf);
            let options = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
            for (name, shape, data) in arrays {
                let (descr, bytes): (String, Vec<u8>) = match data {
                    NpyData::F64(d) => ("<f8".into(), d.iter().flat_map(|x| x.to_le_bytes()).collect()),
                    NpyData::Str(d) => {
                        let width = d.iter().map(|s| s.chars().count()).max().unwrap_or(0).max(1);
                        let mut bytes = Vec::with_capacity(4 * width * d.len());
                        for s in d.iter() {
                            let chars: Vec<char> = s.chars().collect();
                            for i in 0..width {
                                let c = chars.get(i).map_or(0, |&c| c as u32);
                                bytes.extend_from_slice(&c.to_le_bytes());
                            }
                        }
                        (format!("<U{width}"), bytes)
                    }
                    NpyData::F32(d) => ("<f4".into(), d.iter().flat_map(|x| x.to_le_bytes()).collect()),
                    NpyData::I16(d) => ("<i2".into(), d.iter().flat_map(|x| x.to_le_bytes()).collect()),
                    NpyData::I64(d) => ("<i8".into(), d.iter().flat_map(|x| x.to_le_bytes()).collect()),
                };
                let dims: Vec<String> = shape.iter().map(u64::to_string).collect();
                let shape_text = if dims.len() == 1 {
                    format!("({},)", dims[0])
                } else {
                    format!("({})", dims.join(", "))
                };
                let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
                while (10 + header.len() + 1) % 64 != 0 {
                    header.push(' ');
                }
                header.push('\n');
                let mut npy = b"\x93NUMPY\x01\x00".to_vec();
                npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
                npy.extend_from_slice(header.as_bytes());
                npy.extend_from_slice(&bytes);
                let zerr = |e: zip::result::ZipError| IoError::Unsupported(format!("writing the archive: {e}"));
                zip.start_file(format!("{name}.npy"), options).map_err(zerr)?;
                std::io::Write::write_all(&mut zip, &npy).map_err(IoError::stream)?;
            }
            zip.finish()
                .map_err(|e| IoError::Unsupported(format!("writing the archive: {e}")))?;
        }
        out.write_all(buf.get_ref()).map_err(IoError::stream)
    })
}

/// Reads a 1-D array of fixed-width unicode strings (`<U16` and the like).
pub fn read_strings(path: &Path, name: &str) -> Result<Vec<String>, IoError> {
    use std::io::Read;
    let os = |source: std::io::Error| IoError::Os {
        path: path.to_path_buf(),
        source,
    };
    let malformed = |message: String| IoError::malformed("NPZ", format!("{}:{name}", path.display()), message);
    let file = std::fs::File::open(path).map_err(os)?;
    let mut archive = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| malformed(format!("not a zip archive: {e}")))?;
    let mut entry = archive
        .by_name(&format!("{name}.npy"))
        .map_err(|_| malformed("no such array".into()))?;
    let mut bytes = Vec::new();
    entry.read_to_end(&mut bytes).map_err(os)?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(malformed("not a .npy array".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ if bytes.len() >= 12 => (u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize, 12),
        _ => return Err(malformed("truncated header".into())),
    };
    let header = std::str::from_utf8(
        bytes
            .get(start..start + header_len)
            .ok_or_else(|| malformed("truncated header".into()))?,
    )
    .map_err(|_| malformed("header is not text".into()))?;
    let descr = header
        .split("'descr':")
        .nth(1)
        .and_then(|r| r.split('\'').nth(1))
        .unwrap_or("");
    let width: usize = descr
        .strip_prefix("<U")
        .and_then(|w| w.parse().ok())
        .ok_or_else(|| malformed(format!("dtype {descr} is not a little-endian unicode string")))?;
    let data = &bytes[start + header_len..];
    Ok(data
        .chunks_exact(4 * width)
        .map(|chunk| {
            chunk
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                .take_while(|&c| c != 0)
                .filter_map(char::from_u32)
                .collect()
        })
        .collect())
}

fn indices(array: &Array, name: &str, bound: usize) -> Result<Vec<u32>, IoError> {
    array
        .data
        .iter()
        .map(|&x| {
            if x >= 0.0 && x < bound as f64 && x.fract() == 0.0 {
                Ok(x as u32)
            } else {
                Err(IoError::malformed(
                    "NPZ",
                    name.to_string(),
                    format!("index {x} is not one of the {bound} vertices"),
                ))
            }
        })
        .collect()
}

/// Reads a face template from an ICT-style archive: the mesh from
/// `neutral` (n × 3) and `triangles` (f × 3), and the landmark vertex indices
/// from `landmarks_multipie68`. Units are those of the archive (the ICT
/// model is in centimetres).
pub fn read_ict_template(path: impl AsRef<Path>) -> Result<(TriMesh, Vec<u32>), IoError> {
    let path = path.as_ref();
    let neutral = read_array(path, "neutral")?;
    let triangles = read_array(path, "triangles")?;
    let landmarks = read_array(path, "landmarks_multipie68")?;
    let shape_error = |name: &str| IoError::malformed("NPZ", name.to_string(), "expected an array of shape (k, 3)");
    if neutral.shape.len() != 2 || neutral.shape[1] != 3 {
        return Err(shape_error("neutral"));
    }
    if triangles.shape.len() != 2 || triangles.shape[1] != 3 {
        return Err(shape_error("triangles"));
    }
    let positions: Vec<Point3<f64>> = neutral
        .data
        .chunks_exact(3)
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let n = positions.len();
    let tri = indices(&triangles, "triangles", n)?;
    let mesh = TriMesh::new(positions, tri.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect());
    Ok((mesh, indices(&landmarks, "landmarks_multipie68", n)?))
}
