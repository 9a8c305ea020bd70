//! Mesh handles: creation from caller buffers, file I/O, validation,
//! repair, geometry, topology and Laplacians.

use super::handle::{borrow, borrow_mut, destroy, give};
use super::status::{FfiError, MF_ERROR_INVALID_MESH, boundary, mf_status};
use super::versioned::{self, versioned};
use super::views::{
    OutArray, mf_indices_buffer, mf_indices_view, mf_points_buffer, mf_points_view, read_points, read_triangles,
    set_count, write_points, write_triangles,
};
use super::{c_path, out_ptr};
use crate::io::{WriteOptions, read_mesh, write_mesh};
use crate::mesh::TriMesh;
use crate::mesh::geometry::{self, NormalWeighting};
use crate::mesh::laplacian::{LaplacianKind, MassKind, laplacian, mass_diagonal};
use crate::mesh::repair::{RepairOptions, RepairReport, repair};
use crate::mesh::topology::{self, Edges};
use std::ffi::c_char;

/// A triangle mesh owned by the library. Create it with `mf_mesh_create`,
/// `mf_mesh_load` or `mf_mesh_clone`; free it with `mf_mesh_destroy`.
///
/// Thread safety: functions taking `const mf_mesh*` may run concurrently on
/// the same handle; a function taking `mf_mesh*` needs exclusive access.
#[allow(non_camel_case_types)]
pub struct mf_mesh {
    pub(crate) mesh: TriMesh,
}

/// Vertex normal weighting, see `mf_mesh_vertex_normals`.
#[allow(non_camel_case_types)]
pub type mf_normal_weighting = i32;
/// Unit face normals weighted by the corner angle (the default).
pub const MF_NORMALS_ANGLE: mf_normal_weighting = 0;
/// Unit face normals weighted by triangle area.
pub const MF_NORMALS_AREA: mf_normal_weighting = 1;
/// The plain sum of unit face normals.
pub const MF_NORMALS_UNIFORM: mf_normal_weighting = 2;

/// Which Laplacian, see `mf_mesh_laplacian`.
#[allow(non_camel_case_types)]
pub type mf_laplacian_kind = i32;
/// Graph Laplacian: weight 1 per edge.
pub const MF_LAPLACIAN_UNIFORM: mf_laplacian_kind = 0;
/// Cotangent Laplacian: ½(cot α + cot β) per edge, one term on boundary edges.
pub const MF_LAPLACIAN_COTANGENT: mf_laplacian_kind = 1;

/// Which lumped vertex area, see `mf_mesh_vertex_areas`.
#[allow(non_camel_case_types)]
pub type mf_area_kind = i32;
/// Mixed Voronoi areas (Meyer et al. 2003).
pub const MF_AREAS_VORONOI: mf_area_kind = 0;
/// A third of the incident triangle areas.
pub const MF_AREAS_BARYCENTRIC: mf_area_kind = 1;

/// Flags of `mf_mesh_save`.
pub const MF_SAVE_ASCII: u32 = 1;
/// Store PLY positions and normals as 32-bit floats.
pub const MF_SAVE_FLOAT32: u32 = 2;

/// Options of `mf_mesh_repair`. Initialise with `mf_repair_options_init`,
/// which also sets `struct_size`, then change fields.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_repair_options {
    /// `sizeof(mf_repair_options)` as the caller was compiled with.
    pub struct_size: u32,
    /// Merge vertices closer than this (mesh units); negative: merge none
    /// (the default); 0: merge exactly coincident vertices only.
    pub merge_distance: f64,
    /// Non-zero: remove triangles with a repeated vertex or zero area.
    pub remove_degenerate: i32,
    /// Non-zero: remove triangles repeating an earlier one's vertices.
    pub remove_duplicates: i32,
    /// Non-zero: detach triangles of non-manifold edges and split
    /// non-manifold vertices (the result suits half-edge libraries).
    pub split_non_manifold: i32,
    /// Non-zero: remove vertices no triangle uses.
    pub remove_unreferenced: i32,
}

/// What `mf_mesh_repair` changed. Set `struct_size` to
/// `sizeof(mf_repair_report)` before the call; fields beyond it are not written.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_repair_report {
    pub struct_size: u32,
    pub vertices_in: usize,
    pub triangles_in: usize,
    pub vertices_out: usize,
    pub triangles_out: usize,
    pub non_finite_vertices_removed: usize,
    pub merged_vertices: usize,
    pub degenerate_triangles_removed: usize,
    pub duplicate_triangles_removed: usize,
    pub non_manifold_edges: usize,
    pub triangles_detached: usize,
    pub non_manifold_vertices_split: usize,
    pub vertices_added: usize,
    pub unreferenced_vertices_removed: usize,
}

impl From<&RepairReport> for mf_repair_report {
    fn from(r: &RepairReport) -> Self {
        mf_repair_report {
            struct_size: 0,
            vertices_in: r.vertices_in,
            triangles_in: r.triangles_in,
            vertices_out: r.vertices_out,
            triangles_out: r.triangles_out,
            non_finite_vertices_removed: r.non_finite_vertices_removed,
            merged_vertices: r.merged_vertices,
            degenerate_triangles_removed: r.degenerate_triangles_removed,
            duplicate_triangles_removed: r.duplicate_triangles_removed,
            non_manifold_edges: r.non_manifold_edges,
            triangles_detached: r.triangles_detached,
            non_manifold_vertices_split: r.non_manifold_vertices_split,
            vertices_added: r.vertices_added,
            unreferenced_vertices_removed: r.unreferenced_vertices_removed,
        }
    }
}

/// Connectivity counts of a mesh, see `mf_mesh_topology`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_topology_info {
    /// Set to `sizeof(mf_topology_info)` before the call.
    pub struct_size: u32,
    pub edges: usize,
    pub boundary_edges: usize,
    pub boundary_loops: usize,
    pub non_manifold_edges: usize,
    pub non_manifold_vertices: usize,
    pub unreferenced_vertices: usize,
    /// Connected components, counting each unreferenced vertex as one.
    pub components: usize,
    /// V - E + F over referenced vertices.
    pub euler_characteristic: i64,
}

versioned!(mf_repair_options, mf_repair_report, mf_topology_info);

fn normal_weighting(w: mf_normal_weighting) -> Result<NormalWeighting, FfiError> {
    match w {
        MF_NORMALS_ANGLE => Ok(NormalWeighting::Angle),
        MF_NORMALS_AREA => Ok(NormalWeighting::Area),
        MF_NORMALS_UNIFORM => Ok(NormalWeighting::Uniform),
        other => Err(FfiError::invalid(format!("unknown normal weighting {other}"))),
    }
}

fn laplacian_kind(k: mf_laplacian_kind) -> Result<LaplacianKind, FfiError> {
    match k {
        MF_LAPLACIAN_UNIFORM => Ok(LaplacianKind::Uniform),
        MF_LAPLACIAN_COTANGENT => Ok(LaplacianKind::Cotangent),
        other => Err(FfiError::invalid(format!("unknown Laplacian kind {other}"))),
    }
}

/// Creates a mesh from vertex positions and triangles, copying both. The
/// mesh is validated: at least one vertex and one triangle, every index
/// below the vertex count, every coordinate finite (`MF_ERROR_INVALID_MESH`
/// otherwise). On success `*out` owns a new handle; on failure `*out` is
/// left unchanged.
///
/// # Safety
/// The views must describe readable memory as documented in `mf_points_view`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_create(
    vertices: mf_points_view,
    triangles: mf_indices_view,
    out: *mut *mut mf_mesh,
) -> mf_status {
    boundary(|| {
        out_ptr(out, "out")?;
        let positions = unsafe { read_points(&vertices, "vertices") }?;
        let triangles = unsafe { read_triangles(&triangles, "triangles") }?;
        let mesh = TriMesh::new(positions, triangles);
        mesh.validate()?;
        give(out, mf_mesh { mesh })
    })
}

/// Creates a mesh from a point cloud (a scan without triangles), so that it
/// registers like any scan: an organised cloud (`width * height ==
/// points.count`, row-major, NaN where a pixel has no depth, as PCL's
/// organised clouds) is triangulated on its grid, dropping triangles across
/// depth discontinuities; an unorganised one (`width == height == 0`, or a
/// grid one pixel high, PCL's convention) by a Delaunay triangulation of its
/// projection about a point inside it, dropping gaps and folds (the Rust
/// documentation of `mesh::cloud` has the details).
/// The mesh keeps every point, in order (points in no triangle and NaN ones
/// stay as unreferenced vertices: `mf_mesh_repair` drops them).
/// - `normals`: per-point normals (count 0: none), kept as vertex normals;
/// - `viewpoint`: the sensor position (3 doubles, the cloud's frame), or NULL
///   (the origin, PCL's convention); organised triangles face it;
/// - `max_edge_ratio`: an edge longer than this many typical point spacings
///   bridges a gap (0: the default, 4).
///
/// `MF_ERROR_INVALID_ARGUMENT` for a grid that does not match the count, a
/// normals view of another count or a ratio not above 1;
/// `MF_ERROR_INVALID_MESH` for fewer than 3 finite points or nothing
/// triangulable. `*out` owns a new handle on success.
///
/// # Safety
/// The views must describe readable memory as documented in
/// `mf_points_view`; `viewpoint` NULL or 3 readable doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_from_cloud(
    points: mf_points_view,
    normals: mf_points_view,
    width: usize,
    height: usize,
    viewpoint: *const f64,
    max_edge_ratio: f64,
    out: *mut *mut mf_mesh,
) -> mf_status {
    boundary(|| {
        use crate::mesh::cloud::{CloudOptions, PointCloud, triangulate};
        out_ptr(out, "out")?;
        let positions = unsafe { read_points(&points, "points") }?;
        let normals = if normals.count == 0 {
            None
        } else if normals.count != positions.len() {
            return Err(FfiError::invalid(format!(
                "normals has {} entries for {} points",
                normals.count,
                positions.len()
            )));
        } else {
            Some(
                unsafe { read_points(&normals, "normals") }?
                    .into_iter()
                    .map(|p| p.coords)
                    .collect(),
            )
        };
        let grid = match (width, height) {
            (0, 0) => None,
            (w, h) if w.checked_mul(h) == Some(positions.len()) => Some((w, h)),
            (w, h) => {
                return Err(FfiError::invalid(format!(
                    "an organised cloud of {w} x {h} needs {} points, but the view has {}",
                    w.saturating_mul(h),
                    positions.len()
                )));
            }
        };
        let viewpoint = if viewpoint.is_null() {
            None
        } else {
            // SAFETY: the caller guarantees 3 readable doubles.
            let v = unsafe { std::slice::from_raw_parts(viewpoint, 3) };
            Some(nalgebra::Point3::new(v[0], v[1], v[2]))
        };
        let options = CloudOptions {
            max_edge_ratio: cloud_edge_ratio(max_edge_ratio)?,
        };
        let cloud = PointCloud {
            positions,
            normals,
            colors: None,
            grid,
            viewpoint,
        };
        if let Some(v) = viewpoint
            && !v.iter().all(|x| x.is_finite())
        {
            return Err(FfiError::invalid(format!("the viewpoint {v:?} is not finite")));
        }
        let (mesh, _) = triangulate(&cloud, &options)?;
        give(out, mf_mesh { mesh })
    })
}

/// Frees a mesh. NULL is accepted and ignored.
///
/// # Safety
/// `mesh` must be NULL or a handle not yet destroyed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_destroy(mesh: *mut mf_mesh) {
    unsafe { destroy(mesh) }
}

/// Creates an independent copy of a mesh.
///
/// # Safety
/// `mesh` must be a valid handle or NULL.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_clone(mesh: *const mf_mesh, out: *mut *mut mf_mesh) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        give(out, mf_mesh { mesh: m.mesh.clone() })
    })
}

/// Loads a mesh file (PLY, OBJ, OFF, STL, VRML 2.0 `.wrl`, chosen by the
/// extension) without repairing it; vertex order is that of the file.
/// Indices are checked (`MF_ERROR_INVALID_MESH`); non-finite coordinates are
/// kept for `mf_mesh_repair` to remove. `MF_ERROR_IO` when the file cannot be
/// opened, `MF_ERROR_PARSE` when it is malformed or truncated.
///
/// # Safety
/// `path` must be a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_load(path: *const c_char, out: *mut *mut mf_mesh) -> mf_status {
    boundary(|| {
        out_ptr(out, "out")?;
        let path = unsafe { c_path(path, "path") }?;
        give(
            out,
            mf_mesh {
                mesh: read_mesh(&path)?,
            },
        )
    })
}

/// Loads a scan whatever it is: a mesh file as `mf_mesh_load` reads it, or a
/// point cloud (PCL's `.pcd`, ASCII or binary, organised or not; a PLY, OBJ
/// or OFF with vertices and no faces) triangulated as `mf_mesh_from_cloud`
/// does, with its `max_edge_ratio` (0: the default). Statuses as
/// `mf_mesh_load`, and `MF_ERROR_INVALID_MESH` for a cloud nothing
/// triangulates.
///
/// # Safety
/// `path` must be a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_scan_load(path: *const c_char, max_edge_ratio: f64, out: *mut *mut mf_mesh) -> mf_status {
    boundary(|| {
        use crate::mesh::cloud::CloudOptions;
        out_ptr(out, "out")?;
        let path = unsafe { c_path(path, "path") }?;
        let options = CloudOptions {
            max_edge_ratio: cloud_edge_ratio(max_edge_ratio)?,
        };
        let (mesh, _) = crate::io::read_scan(&path, &options)?;
        give(out, mf_mesh { mesh })
    })
}

/// `max_edge_ratio` of the C API: 0 is the default.
fn cloud_edge_ratio(r: f64) -> Result<f64, FfiError> {
    if r == 0.0 {
        Ok(crate::mesh::cloud::CloudOptions::default().max_edge_ratio)
    } else if r.is_finite() && r > 1.0 {
        Ok(r)
    } else {
        Err(FfiError::invalid(format!(
            "max_edge_ratio must be 0 (default) or a finite number above 1, got {r}"
        )))
    }
}

/// Saves a mesh (format from the extension: .ply, .obj, .off, .stl).
/// `flags`: `MF_SAVE_ASCII` for ASCII PLY/STL, `MF_SAVE_FLOAT32` for single
/// precision PLY. The file is written to a temporary name and renamed into
/// place, so a failure never leaves a partial file.
///
/// # Safety
/// `mesh` a valid handle, `path` a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_save(mesh: *const mf_mesh, path: *const c_char, flags: u32) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        let path = unsafe { c_path(path, "path") }?;
        if flags & !(MF_SAVE_ASCII | MF_SAVE_FLOAT32) != 0 {
            return Err(FfiError::invalid(format!("unknown save flags 0x{flags:x}")));
        }
        let options = WriteOptions {
            binary: flags & MF_SAVE_ASCII == 0,
            single_precision: flags & MF_SAVE_FLOAT32 != 0,
        };
        Ok(write_mesh(&path, &m.mesh, options)?)
    })
}

/// Vertex and triangle counts. Either output may be NULL.
///
/// # Safety
/// `mesh` a valid handle; outputs NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_get_counts(
    mesh: *const mf_mesh,
    vertices: *mut usize,
    triangles: *mut usize,
) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        unsafe {
            if !vertices.is_null() {
                *vertices = m.mesh.vertex_count();
            }
            if !triangles.is_null() {
                *triangles = m.mesh.triangle_count();
            }
        }
        Ok(())
    })
}

/// Deprecated (until 1.0): the former name of `mf_mesh_get_counts`.
///
/// # Safety
/// As for `mf_mesh_get_counts`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_mesh_get_counts")]
pub unsafe extern "C" fn mf_mesh_counts(
    mesh: *const mf_mesh,
    vertices: *mut usize,
    triangles: *mut usize,
) -> mf_status {
    unsafe { mf_mesh_get_counts(mesh, vertices, triangles) }
}

/// Copies the vertex positions into `out` (`count` at least the vertex count).
///
/// # Safety
/// `mesh` a valid handle; `out` as documented in `mf_points_buffer`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_get_vertices(mesh: *const mf_mesh, out: mf_points_buffer) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        unsafe { write_points(&out, m.mesh.positions.iter().map(|p| [p.x, p.y, p.z]), "out") }
    })
}

/// Replaces the vertex positions (same count, finite) and keeps the
/// triangles: for deforming a mesh in place. On error the mesh is unchanged.
///
/// # Safety
/// `mesh` a valid handle; `vertices` as documented in `mf_points_view`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_set_vertices(mesh: *mut mf_mesh, vertices: mf_points_view) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow_mut(mesh, "mesh") }?;
        let p = unsafe { read_points(&vertices, "vertices") }?;
        if p.len() != m.mesh.vertex_count() {
            return Err(FfiError::invalid(format!(
                "vertices.count is {}, the mesh has {} vertices",
                p.len(),
                m.mesh.vertex_count()
            )));
        }
        if let Some((v, a)) = p
            .iter()
            .enumerate()
            .find_map(|(i, q)| (0..3).find(|&a| !q[a].is_finite()).map(|a| (i, a)))
        {
            return Err(FfiError::new(
                MF_ERROR_INVALID_MESH,
                format!("vertex {v} has a non-finite coordinate on axis {a}"),
            ));
        }
        m.mesh.positions = p;
        Ok(())
    })
}

/// The vertex colours, 4 bytes (R, G, B, A) per vertex, into `out`
/// (`count` bytes, at least 4 × the vertex count; NULL: only ask). `has`
/// (may be NULL) gets 1 when the mesh has colours (a coloured scan, an OBJ
/// texture, a registration of either, a model instance with colour), else
/// 0, and nothing is written.
///
/// # Safety
/// `mesh` a valid handle; `out` NULL or writable for `count` bytes; `has` NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_get_colors(
    mesh: *const mf_mesh,
    out: *mut u8,
    count: usize,
    has: *mut u32,
) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        let colours = m.mesh.colors.as_deref();
        if !has.is_null() {
            unsafe { *has = u32::from(colours.is_some()) };
        }
        if let Some(c) = colours {
            let out = OutArray::new(out, count, "out");
            out.check(4 * c.len())?;
            unsafe { out.write(c.iter().flatten().copied()) };
        }
        Ok(())
    })
}

/// Sets the vertex colours from `rgba`, 4 bytes per vertex (`count`: the
/// vertex count), or removes them (`rgba` NULL and `count` 0). On error the
/// mesh is unchanged.
///
/// # Safety
/// `mesh` a valid handle; `rgba` readable for `4 count` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_set_colors(mesh: *mut mf_mesh, rgba: *const u8, count: usize) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow_mut(mesh, "mesh") }?;
        if rgba.is_null() && count == 0 {
            m.mesh.colors = None;
            return Ok(());
        }
        if rgba.is_null() {
            return Err(FfiError::null("rgba"));
        }
        if count != m.mesh.vertex_count() {
            return Err(FfiError::invalid(format!(
                "count is {count}, the mesh has {} vertices",
                m.mesh.vertex_count()
            )));
        }
        let bytes = unsafe { std::slice::from_raw_parts(rgba, 4 * count) };
        m.mesh.colors = Some(bytes.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect());
        Ok(())
    })
}

/// Copies the triangles into `out` (`count` at least the triangle count).
///
/// # Safety
/// `mesh` a valid handle; `out` as documented in `mf_indices_buffer`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_get_triangles(mesh: *const mf_mesh, out: mf_indices_buffer) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(mesh, "mesh") }?;
        unsafe { write_triangles(&out, &m.mesh.triangles, "out") }
    })
}

/// Checks a mesh: `MF_OK`, or `MF_ERROR_INVALID_MESH` with a message naming
/// the first problem (empty, index out of range, non-finite coordinate).
///
/// # Safety
/// `mesh` a valid handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_validate(mesh: *const mf_mesh) -> mf_status {
    boundary(|| Ok(unsafe { borrow(mesh, "mesh") }?.mesh.validate()?))
}

/// The defaults: no merging; degenerate, duplicate and unreferenced
/// elements removed; non-manifold configurations split.
fn repair_defaults() -> mf_repair_options {
    let d = RepairOptions::default();
    mf_repair_options {
        struct_size: std::mem::size_of::<mf_repair_options>() as u32,
        merge_distance: -1.0,
        remove_degenerate: d.remove_degenerate as i32,
        remove_duplicates: d.remove_duplicates as i32,
        split_non_manifold: d.split_non_manifold as i32,
        remove_unreferenced: d.remove_unreferenced as i32,
    }
}

/// Initialises `options` (`struct_size`: `sizeof(mf_repair_options)` of
/// the caller's header) with the defaults: no merging; degenerate,
/// duplicate and unreferenced elements removed; non-manifold
/// configurations split.
///
/// # Safety
/// `options` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_repair_options_init(options: *mut mf_repair_options, struct_size: u32) -> mf_status {
    boundary(|| unsafe { versioned::init(options, struct_size, repair_defaults()) })
}

/// Deprecated (until 1.0): `mf_repair_options_init(options, sizeof *options)`,
/// which works with the caller's size of the structure.
///
/// # Safety
/// `options` NULL or writable for this version's `sizeof(mf_repair_options)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_repair_options_init(options, sizeof *options)")]
pub unsafe extern "C" fn mf_repair_options_default(options: *mut mf_repair_options) -> mf_status {
    unsafe { mf_repair_options_init(options, std::mem::size_of::<mf_repair_options>() as u32) }
}

/// Repairs a mesh in place (see `mf_repair_options`); vertices with a
/// non-finite coordinate are always removed. `options` NULL means defaults;
/// `report` may be NULL. On error the mesh is unchanged.
///
/// # Safety
/// `mesh` a valid handle; `options` NULL or initialised; `report` NULL or
/// with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_repair(
    mesh: *mut mf_mesh,
    options: *const mf_repair_options,
    report: *mut mf_repair_report,
) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow_mut(mesh, "mesh") }?;
        let opts = if options.is_null() {
            RepairOptions::default()
        } else {
            let o = unsafe { versioned::read(options, repair_defaults()) }?;
            if o.merge_distance.is_nan() {
                return Err(FfiError::invalid("options.merge_distance is NaN"));
            }
            RepairOptions {
                merge_distance: (o.merge_distance >= 0.0).then_some(o.merge_distance),
                remove_degenerate: o.remove_degenerate != 0,
                remove_duplicates: o.remove_duplicates != 0,
                split_non_manifold: o.split_non_manifold != 0,
                remove_unreferenced: o.remove_unreferenced != 0,
            }
        };
        let mut work = m.mesh.clone();
        let r: RepairReport = repair(&mut work, &opts)?;
        if !report.is_null() {
            let value = mf_repair_report::from(&r);
            unsafe { versioned::write(report, value) }?;
        }
        m.mesh = work;
        Ok(())
    })
}

/// Unit vertex normals into `out` (`count` at least the vertex count). Vertices without
/// a proper incident triangle get (0, 0, 0). The mesh must be valid.
///
/// # Safety
/// `mesh` a valid handle; `out` as documented in `mf_points_buffer`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_vertex_normals(
    mesh: *const mf_mesh,
    weighting: mf_normal_weighting,
    out: mf_points_buffer,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let w = normal_weighting(weighting)?;
        m.validate()?;
        let n = geometry::vertex_normals(m, w);
        unsafe { write_points(&out, n.iter().map(|v| [v.x, v.y, v.z]), "out") }
    })
}

/// Unit face normals (right-hand rule) into `out` (`count` at least the triangle count);
/// (0, 0, 0) for degenerate triangles.
///
/// # Safety
/// `mesh` a valid handle; `out` as documented in `mf_points_buffer`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_face_normals(mesh: *const mf_mesh, out: mf_points_buffer) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate()?;
        let n = geometry::face_normals(m);
        unsafe { write_points(&out, n.iter().map(|v| [v.x, v.y, v.z]), "out") }
    })
}

/// Triangle areas (squared mesh units) into `out[count]`, `count` at least the triangle count.
///
/// # Safety
/// `mesh` a valid handle; `out` writable for `count` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_face_areas(mesh: *const mf_mesh, out: *mut f64, count: usize) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate()?;
        unsafe { OutArray::new(out, count, "out").fill(&geometry::face_areas(m)) }
    })
}

/// Lumped vertex areas (the diagonal of the mass matrix) into `out[count]`,
/// `count` at least the vertex count.
///
/// # Safety
/// `mesh` a valid handle; `out` writable for `count` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_vertex_areas(
    mesh: *const mf_mesh,
    kind: mf_area_kind,
    out: *mut f64,
    count: usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let kind = match kind {
            MF_AREAS_VORONOI => MassKind::Voronoi,
            MF_AREAS_BARYCENTRIC => MassKind::Barycentric,
            other => return Err(FfiError::invalid(format!("unknown area kind {other}"))),
        };
        m.validate()?;
        unsafe { OutArray::new(out, count, "out").fill(&mass_diagonal(m, kind)?) }
    })
}

/// Axis-aligned bounding box of the vertices into `min[3]` and `max[3]`.
///
/// # Safety
/// `mesh` a valid handle; `min`, `max` NULL (not wanted) or writable for 3 doubles each.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_bounding_box(mesh: *const mf_mesh, min: *mut f64, max: *mut f64) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate()?;
        let (lo, hi) = geometry::bounding_box(m).expect("a valid mesh has vertices");
        unsafe {
            OutArray::new(min, 3, "min").write(lo.coords.iter().copied());
            OutArray::new(max, 3, "max").write(hi.coords.iter().copied());
        }
        Ok(())
    })
}

/// Mean length of the undirected edges, in mesh units.
///
/// # Safety
/// `mesh` a valid handle; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_mean_edge_length(mesh: *const mf_mesh, out: *mut f64) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate()?;
        let value = geometry::mean_edge_length(m, &Edges::new(m));
        let out = out_ptr(out, "out")?;
        unsafe { *out = value };
        Ok(())
    })
}

/// Connectivity counts (see `mf_topology_info`). Works on any mesh with
/// valid indices, manifold or not.
///
/// # Safety
/// `mesh` a valid handle; `out` writable with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_topology(mesh: *const mf_mesh, out: *mut mf_topology_info) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        out_ptr(out, "out")?;
        m.validate_indices()?;
        let edges = Edges::new(m);
        let info = mf_topology_info {
            struct_size: 0,
            edges: edges.len(),
            boundary_edges: edges.boundary_edges().len(),
            boundary_loops: topology::boundary_loops(m).len(),
            non_manifold_edges: edges.non_manifold_edges().len(),
            non_manifold_vertices: topology::non_manifold_vertices(m).len(),
            unreferenced_vertices: topology::unreferenced_vertices(m).len(),
            components: topology::connected_components(m).count(),
            euler_characteristic: topology::euler_characteristic(m, &edges),
        };
        unsafe { versioned::write(out, info) }
    })
}

/// Connected component of every vertex into `labels[count]` (`count` at
/// least the vertex count; component 0 is the largest by triangle count), and the
/// number of components into `*component_count` (may be NULL).
///
/// # Safety
/// `mesh` a valid handle; `labels` writable for `count` values.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_components(
    mesh: *const mf_mesh,
    labels: *mut u32,
    count: usize,
    component_count: *mut usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate_indices()?;
        let c = topology::connected_components(m);
        unsafe { OutArray::new(labels, count, "labels").fill(&c.vertex_component) }?;
        unsafe { set_count(component_count, c.count()) };
        Ok(())
    })
}

/// Ordered boundary loops, in two steps. First call with `loop_offsets` and
/// `vertices` NULL: `*loop_count` and `*vertex_count` receive the sizes.
/// Then call with `loop_offsets` of `loop_count + 1` entries and `vertices`
/// of `vertex_count` entries: loop `i` is
/// `vertices[loop_offsets[i] .. loop_offsets[i + 1]]`, walked in the
/// direction of its triangles' edges, starting at its smallest vertex; loops
/// sorted by that vertex.
///
/// # Safety
/// `mesh` a valid handle; buffers NULL or writable for their capacities.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_boundary_loops(
    mesh: *const mf_mesh,
    loop_offsets: *mut usize,
    offsets_capacity: usize,
    vertices: *mut u32,
    vertices_capacity: usize,
    loop_count: *mut usize,
    vertex_count: *mut usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        m.validate_indices()?;
        let loops = topology::boundary_loops(m);
        let mut offsets = vec![0usize];
        let mut flat = Vec::new();
        for l in &loops {
            flat.extend_from_slice(l);
            offsets.push(flat.len());
        }
        unsafe {
            set_count(loop_count, loops.len());
            set_count(vertex_count, flat.len());
        }
        let offsets_out = OutArray::new(loop_offsets, offsets_capacity, "loop_offsets");
        let vertices_out = OutArray::new(vertices, vertices_capacity, "vertices");
        offsets_out.check(offsets.len())?;
        vertices_out.check(flat.len())?;
        unsafe {
            offsets_out.write(offsets);
            vertices_out.write(flat);
        }
        Ok(())
    })
}

/// A Laplacian in CSR form, in two steps. First call with the three arrays
/// NULL: `*rows` and `*nnz` receive the sizes. Then call with `row_offsets`
/// of `rows + 1` entries and `columns`, `values` of `nnz` entries each. Row
/// `i` holds columns `columns[row_offsets[i] .. row_offsets[i + 1]]`, sorted,
/// the diagonal included. Sign convention: off-diagonal entries are the
/// positive edge weights, the diagonal is minus their sum (rows sum to 0).
/// The mesh is used as it is (no repair); the cotangent kind fails with
/// `MF_ERROR_DEGENERATE` on a zero-area triangle.
///
/// # Safety
/// `mesh` a valid handle; arrays NULL or writable for their capacities.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_laplacian(
    mesh: *const mf_mesh,
    kind: mf_laplacian_kind,
    row_offsets: *mut usize,
    row_offsets_capacity: usize,
    columns: *mut u32,
    values: *mut f64,
    nnz_capacity: usize,
    rows: *mut usize,
    nnz: *mut usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let kind = laplacian_kind(kind)?;
        m.validate()?;
        let l = laplacian(m, kind)?;
        unsafe {
            set_count(rows, l.rows());
            set_count(nnz, l.nnz());
        }
        let offsets_out = OutArray::new(row_offsets, row_offsets_capacity, "row_offsets");
        let columns_out = OutArray::new(columns, nnz_capacity, "columns");
        let values_out = OutArray::new(values, nnz_capacity, "values");
        offsets_out.check(l.rows() + 1)?;
        columns_out.check(l.nnz())?;
        values_out.check(l.nnz())?;
        unsafe {
            offsets_out.write(l.indptr().raw_storage().iter().copied());
            columns_out.write(l.indices().iter().map(|&c| c as u32));
            values_out.write(l.data().iter().copied());
        }
        Ok(())
    })
}
