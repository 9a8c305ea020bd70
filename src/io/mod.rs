//! Reading and writing meshes and landmarks.
//!
//! | format | read | write | attributes kept |
//! |---|---|---|---|
//! | PLY (ASCII, binary little/big endian) | yes | yes | normals, colours, texture coordinates |
//! | OBJ (`v`/`vt`/`vn`/`f`; of materials, the `map_Kd` texture) | yes | yes | normals, colours (`v x y z r g b`, or the texture image sampled at each vertex: [`texture`]), texture coordinates |
//! | OFF (`OFF`, `COFF`, `NOFF`, `STOFF` …) | yes | yes | normals, colours, texture coordinates |
//! | STL (ASCII and binary) | yes | yes | none (binary STL is single precision) |
//! | VRML 2.0 `IndexedFaceSet` (`.wrl`) | yes | no | colours, texture coordinates |
//! | PCD (PCL; ASCII, binary), point clouds only | [`read_scan`] | [`pcd::write`] | normals, colours, the organised grid, the viewpoint |
//!
//! [`read_scan`] reads a scan whatever it is: a mesh as [`read_mesh`] does,
//! a point cloud (a `.pcd`, or a mesh file with vertices and no faces)
//! triangulated by [`crate::mesh::cloud::triangulate`].
//!
//! Polygons are triangulated as fans from their first corner. Per-corner
//! attributes (OBJ `vt`/`vn`, VRML `texCoordIndex`) become per-vertex
//! attributes; where one vertex has several values (a texture seam) the first
//! one read is kept, so the vertex order of the file is always preserved.
//! Readers check indices but accept non-finite coordinates (scanners write NaN
//! for missing samples; [`crate::mesh::repair::repair`] removes them).
//!
//! Writers go through a temporary file in the destination folder that is
//! renamed into place when complete, so a failed or interrupted write never
//! leaves a truncated file behind.

pub mod landmarks;
pub mod npz;
pub mod obj;
pub mod off;
pub mod pcd;
pub mod ply;
pub mod stl;
mod text;
pub mod texture;
pub mod wrl;

use crate::mesh::{MeshError, TriMesh};
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// A mesh file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Ply,
    Obj,
    Off,
    Stl,
    Wrl,
}

impl Format {
    /// The format named by a file's extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => Format::Ply,
            "obj" => Format::Obj,
            "off" => Format::Off,
            "stl" => Format::Stl,
            "wrl" | "vrml" => Format::Wrl,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Format::Ply => "PLY",
            Format::Obj => "OBJ",
            Format::Off => "OFF",
            Format::Stl => "STL",
            Format::Wrl => "VRML",
        }
    }
}

/// Why a file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {source}")]
    Os { path: PathBuf, source: std::io::Error },
    #[error("{format} data is malformed at {at}: {message}")]
    Malformed {
        format: &'static str,
        at: String,
        message: String,
    },
    #[error("{format} data ends early ({context})")]
    Truncated { format: &'static str, context: String },
    #[error("{0}")]
    Unsupported(String),
    #[error("the file's content is not a valid mesh: {0}")]
    InvalidMesh(#[from] MeshError),
    #[error("{path}: {source}")]
    InFile { path: PathBuf, source: Box<IoError> },
}

impl IoError {
    /// The error without the file it happened in.
    pub fn root(&self) -> &IoError {
        match self {
            IoError::InFile { source, .. } => source.root(),
            other => other,
        }
    }

    fn in_file(self, path: &Path) -> IoError {
        match self {
            e @ (IoError::Os { .. } | IoError::InFile { .. }) => e,
            e => IoError::InFile {
                path: path.to_path_buf(),
                source: Box::new(e),
            },
        }
    }

    pub(crate) fn malformed(format: &'static str, at: impl Into<String>, message: impl Into<String>) -> Self {
        IoError::Malformed {
            format,
            at: at.into(),
            message: message.into(),
        }
    }

    pub(crate) fn truncated(format: &'static str, context: impl Into<String>) -> Self {
        IoError::Truncated {
            format,
            context: context.into(),
        }
    }

    /// An I/O error from a stream whose file name is not known here.
    pub fn stream(source: std::io::Error) -> Self {
        IoError::Os {
            path: PathBuf::from("<stream>"),
            source,
        }
    }
}

/// How meshes are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// Binary PLY/STL (the default) or ASCII. OBJ and OFF are always text.
    pub binary: bool,
    /// Store positions and normals as 32-bit floats (PLY only) rather than
    /// 64-bit: half the size, about 7 significant digits.
    pub single_precision: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            binary: true,
            single_precision: false,
        }
    }
}

fn open(path: &Path) -> Result<BufReader<File>, IoError> {
    let file = File::open(path).map_err(|source| IoError::Os {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(BufReader::with_capacity(1 << 20, file))
}

fn format_of(path: &Path) -> Result<Format, IoError> {
    Format::from_path(path).ok_or_else(|| {
        IoError::Unsupported(format!(
            "{}: unknown mesh file extension (expected .ply, .obj, .off, .stl or .wrl)",
            path.display()
        ))
    })
}

/// Reads a mesh, choosing the format from the file extension. An OBJ with
/// texture coordinates and no vertex colours whose material names a
/// texture image gets vertex colours sampled from it ([`texture`]); an
/// image that is missing (scans are often shared without theirs) leaves the
/// mesh without colour, one that cannot be decoded is an error.
pub fn read_mesh(path: impl AsRef<Path>) -> Result<TriMesh, IoError> {
    let path = path.as_ref();
    let format = format_of(path)?;
    let mut mesh = read_mesh_from(open(path)?, format).map_err(|e| e.in_file(path))?;
    if format == Format::Obj
        && mesh.uvs.is_some()
        && mesh.colors.is_none()
        && let Some(image) = texture::obj_texture_path(path)
    {
        texture::bake_texture(&mut mesh, &texture::read_texture(&image)?);
    }
    Ok(mesh)
}

/// Reads a mesh of the given format from a buffered stream.
pub fn read_mesh_from(reader: impl BufRead, format: Format) -> Result<TriMesh, IoError> {
    let mesh = match format {
        Format::Ply => ply::read(reader)?,
        Format::Obj => obj::read(reader)?,
        Format::Off => off::read(reader)?,
        Format::Stl => stl::read(reader)?,
        Format::Wrl => wrl::read(reader)?,
    };
    mesh.validate_indices()?;
    // A file without a single vertex is a failed export or a cut file, never
    // a useful mesh (a point cloud has vertices and no triangles, and is read).
    if mesh.positions.is_empty() {
        return Err(MeshError::Empty {
            vertices: 0,
            triangles: mesh.triangles.len(),
        }
        .into());
    }
    Ok(mesh)
}

/// Reads a scan: a mesh file as [`read_mesh`] does, or a point cloud (`.pcd`,
/// or a mesh file with vertices and no faces) triangulated into one with
/// `options` (see [`crate::mesh::cloud`]; the report says what it did).
pub fn read_scan(
    path: impl AsRef<Path>,
    options: &crate::mesh::cloud::CloudOptions,
) -> Result<(TriMesh, Option<crate::mesh::cloud::CloudReport>), IoError> {
    use crate::mesh::cloud::{PointCloud, triangulate};
    let path = path.as_ref();
    let is_pcd = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("pcd"));
    let cloud = if is_pcd {
        pcd::read(open(path)?).map_err(|e| e.in_file(path))?
    } else {
        let mesh = read_mesh(path)?;
        if !mesh.triangles.is_empty() {
            return Ok((mesh, None));
        }
        PointCloud::from_mesh_vertices(&mesh)
    };
    let (mesh, report) = triangulate(&cloud, options).map_err(|e| IoError::from(e).in_file(path))?;
    Ok((mesh, Some(report)))
}

/// Writes a mesh, choosing the format from the file extension; atomic (see
/// the module documentation).
pub fn write_mesh(path: impl AsRef<Path>, mesh: &TriMesh, options: WriteOptions) -> Result<(), IoError> {
    let path = path.as_ref();
    let format = format_of(path)?;
    mesh.validate_indices().map_err(|e| IoError::from(e).in_file(path))?;
    write_atomically(path, |w| write_mesh_to(w, mesh, format, options)).map_err(|e| e.in_file(path))
}

/// Writes a mesh in the given format to a stream.
pub fn write_mesh_to(
    writer: &mut dyn Write,
    mesh: &TriMesh,
    format: Format,
    options: WriteOptions,
) -> Result<(), IoError> {
    match format {
        Format::Ply => ply::write(writer, mesh, options),
        Format::Obj => obj::write(writer, mesh),
        Format::Off => off::write(writer, mesh),
        Format::Stl => stl::write(writer, mesh, options),
        Format::Wrl => Err(IoError::Unsupported(
            "writing VRML is not supported; write PLY or OBJ".into(),
        )),
    }
}

/// Runs `body` on a buffered temporary file next to `path` and renames it
/// over `path` only if everything, including the final flush and sync,
/// succeeded. On failure the temporary file is removed.
pub fn write_atomically(path: &Path, body: impl FnOnce(&mut dyn Write) -> Result<(), IoError>) -> Result<(), IoError> {
    let os = |source| IoError::Os {
        path: path.to_path_buf(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| IoError::Unsupported(format!("{} is not a file path", path.display())))?;
    let tmp = dir.join(format!(".{}.{}.tmp", name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let file = File::create(&tmp).map_err(os)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        body(&mut w)?;
        let file = w.into_inner().map_err(|e| os(e.into_error()))?;
        file.sync_all().map_err(os)?;
        std::fs::rename(&tmp, path).map_err(os)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Maps the `std::io` errors of a writer.
pub(crate) fn w(result: std::io::Result<()>) -> Result<(), IoError> {
    result.map_err(IoError::stream)
}

/// Triangulates a polygon as a fan from its first corner, appending to `out`.
pub(crate) fn push_fan(polygon: &[u32], out: &mut Vec<[u32; 3]>) {
    for k in 1..polygon.len().saturating_sub(1) {
        out.push([polygon[0], polygon[k], polygon[k + 1]]);
    }
}

/// Turns a colour channel given as a float in [0, 1] into 8 bits.
pub(crate) fn unit_to_u8(x: f64) -> u8 {
    (x.clamp(0.0, 1.0) * 255.0).round() as u8
}
