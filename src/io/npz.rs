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
    let os = |source: std::io::Error| IoError::Os {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(os)?;
    let malformed = |message: String| IoError::malformed("NPZ", path.display().to_string(), message);
    let mut archive = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| malformed(format!("not a zip archive: {e}")))?;
    let entry = archive
        .by_name(&format!("{name}.npy"))
        .map_err(|_| malformed(format!("no array named '{name}'")))?;
    let npy = npyz::NpyFile::new(std::io::BufReader::new(entry)).map_err(os)?;
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype();
    let descr = dtype.descr();
    let data: Vec<f64> = match descr.trim_matches('\'').trim_start_matches(['<', '>', '|', '=']) {
        "f4" => npy.into_vec::<f32>().map_err(os)?.into_iter().map(f64::from).collect(),
        "f8" => npy.into_vec::<f64>().map_err(os)?,
        "i4" => npy.into_vec::<i32>().map_err(os)?.into_iter().map(f64::from).collect(),
        "i8" => npy
            .into_vec::<i64>()
            .map_err(os)?
            .into_iter()
            .map(|x| x as f64)
            .collect(),
        "u4" => npy.into_vec::<u32>().map_err(os)?.into_iter().map(f64::from).collect(),
        other => return Err(unsupported(name, other)),
    };
    Ok(Array { shape, data })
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
