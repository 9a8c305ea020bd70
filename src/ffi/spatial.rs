//! Closest points on surfaces, nearest points of point sets, correspondence
//! rules, and evaluation of barycentric locations.

use super::handle::{borrow, destroy, give};
use super::mesh::mf_mesh;
use super::out_ptr;
use super::status::{FfiError, boundary, mf_status};
use super::versioned::{self, versioned};
use super::views::{mf_points_buffer, mf_points_view, read_points, write_per_input, write_points};
use crate::mesh::geometry::{NormalWeighting, mean_edge_length, vertex_normals};
use crate::mesh::topology::Edges;
use crate::spatial::correspondence::{self, CorrespondenceRules, DistanceLimit, RobustWeight, Status, Target};
use crate::spatial::{Feature, PointIndex, SurfaceIndex};
use nalgebra::Point3;

/// An exact closest-point index over a mesh (a bounding-volume hierarchy),
/// independent of the mesh it was built from. Read-only after creation:
/// queries may run concurrently from any number of threads.
#[allow(non_camel_case_types)]
pub struct mf_surface_index {
    pub(crate) index: SurfaceIndex,
}

/// A kd-tree over points. Read-only after creation, shareable across threads.
#[allow(non_camel_case_types)]
pub struct mf_point_index {
    pub(crate) index: PointIndex,
}

/// The feature a closest point lies on (`mf_closest_points_out.features`).
#[allow(non_camel_case_types)]
pub type mf_feature = i32;
/// No closest point (non-finite query, or none within the distance limit).
pub const MF_FEATURE_NONE: mf_feature = 0;
/// Inside a triangle.
pub const MF_FEATURE_FACE: mf_feature = 1;
/// On an edge.
pub const MF_FEATURE_EDGE: mf_feature = 2;
/// On a vertex.
pub const MF_FEATURE_VERTEX: mf_feature = 3;

/// Where `mf_surface_index_closest_points` writes its results. Every pointer
/// may be NULL (that result is not written); each non-NULL array has one
/// entry per query (`barycentric`: three). Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_closest_points_out {
    pub struct_size: u32,
    /// Closest points (`data` NULL: not written; else `count` = query count).
    pub points: mf_points_buffer,
    /// Distances in mesh units; +infinity where there is no closest point.
    pub distances: *mut f64,
    /// Triangle index in the mesh as given; `UINT32_MAX` where none.
    pub triangles: *mut u32,
    /// Barycentric coordinates in that triangle, 3 per query.
    pub barycentric: *mut f64,
    /// `MF_FEATURE_*` per query.
    pub features: *mut mf_feature,
    /// 1 where the closest point lies on a boundary edge or vertex of the mesh, else 0.
    pub on_boundary: *mut u8,
}

/// Builds a closest-point index over `mesh` (valid, finite; degenerate
/// triangles allowed). The index copies what it needs.
///
/// # Safety
/// `mesh` a valid handle; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_surface_index_create(mesh: *const mf_mesh, out: *mut *mut mf_surface_index) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let out = out_ptr(out, "out")?;
        let index = SurfaceIndex::new(m)?;
        give(out, mf_surface_index { index })
    })
}

/// Frees a surface index (NULL accepted).
///
/// # Safety
/// `index` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_surface_index_destroy(index: *mut mf_surface_index) {
    unsafe { destroy(index) }
}

/// The exact closest surface point of every query, computed in parallel.
/// `max_distance`: only points within it are found (`INFINITY`: no limit;
/// it prunes the search, so a tight limit is faster); must be positive.
///
/// # Safety
/// Handles valid; `queries` and the arrays of `out` as documented.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_surface_index_closest_points(
    index: *const mf_surface_index,
    queries: mf_points_view,
    max_distance: f64,
    out: *const mf_closest_points_out,
) -> mf_status {
    boundary(|| {
        let s = &unsafe { borrow(index, "index") }?.index;
        unsafe { borrow(out, "out") }?;
        let o = &unsafe { versioned::read(out, versioned::zeroed()) }?;
        if max_distance.is_nan() || max_distance <= 0.0 {
            return Err(FfiError::invalid(format!(
                "max_distance must be positive (INFINITY for no limit), got {max_distance}"
            )));
        }
        let q = unsafe { read_points(&queries, "queries") }?;
        let hits = s.closest_points(&q, max_distance);
        if !o.points.data.is_null() {
            let pts = hits
                .iter()
                .map(|h| h.map_or([f64::NAN; 3], |h| [h.point.x, h.point.y, h.point.z]));
            unsafe { write_points(&o.points, pts.collect::<Vec<_>>().into_iter(), "out.points") }?;
        }
        unsafe {
            write_per_input(
                o.distances,
                hits.iter().map(|h| h.map_or(f64::INFINITY, |h| h.distance)),
            );
            write_per_input(o.triangles, hits.iter().map(|h| h.map_or(u32::MAX, |h| h.triangle)));
            write_per_input(
                o.barycentric,
                hits.iter().flat_map(|h| h.map_or([f64::NAN; 3], |h| h.barycentric)),
            );
            write_per_input(
                o.features,
                hits.iter().map(|h| match h.map(|h| h.feature) {
                    None => MF_FEATURE_NONE,
                    Some(Feature::Face) => MF_FEATURE_FACE,
                    Some(Feature::Edge(..)) => MF_FEATURE_EDGE,
                    Some(Feature::Vertex(_)) => MF_FEATURE_VERTEX,
                }),
            );
            write_per_input(
                o.on_boundary,
                hits.iter().map(|h| h.is_some_and(|h| s.is_on_boundary(&h)) as u8),
            );
        }
        Ok(())
    })
}

/// Builds a kd-tree over `points` (at least one, all finite).
///
/// # Safety
/// `points` as documented in `mf_points_view`; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_point_index_create(points: mf_points_view, out: *mut *mut mf_point_index) -> mf_status {
    boundary(|| {
        let out = out_ptr(out, "out")?;
        let p = unsafe { read_points(&points, "points") }?;
        let index = PointIndex::new(&p)?;
        give(out, mf_point_index { index })
    })
}

/// Frees a point index (NULL accepted).
///
/// # Safety
/// `index` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_point_index_destroy(index: *mut mf_point_index) {
    unsafe { destroy(index) }
}

/// The `k` nearest indexed points of every query, closest first:
/// `indices[q * k + j]` and `distances[q * k + j]` (either may be NULL).
/// Fewer than `k` points in the index: the rest is `UINT32_MAX` / infinity;
/// a non-finite query gets only those.
///
/// # Safety
/// `index` valid; arrays writable for `queries.count * k` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_point_index_nearest(
    index: *const mf_point_index,
    queries: mf_points_view,
    k: usize,
    indices: *mut u32,
    distances: *mut f64,
) -> mf_status {
    boundary(|| {
        let s = &unsafe { borrow(index, "index") }?.index;
        if k == 0 {
            return Err(FfiError::invalid("k must be at least 1"));
        }
        let q = unsafe { read_points(&queries, "queries") }?;
        q.len()
            .checked_mul(k)
            .ok_or_else(|| FfiError::invalid("queries.count * k overflows"))?;
        let rows: Vec<Vec<(u32, f64)>> = crate::parallel::install(|| {
            use rayon::prelude::*;
            q.par_iter()
                .map(|p| {
                    let mut r = if p.iter().all(|x| x.is_finite()) {
                        s.k_nearest(p, k)
                    } else {
                        Vec::new()
                    };
                    r.resize(k, (u32::MAX, f64::INFINITY));
                    r
                })
                .collect()
        });
        unsafe {
            write_per_input(indices, rows.iter().flatten().map(|r| r.0));
            write_per_input(distances, rows.iter().flatten().map(|r| r.1));
        }
        Ok(())
    })
}

/// Unit normals of the indexed points as a cloud (PCA of the `k` nearest
/// neighbours, `k` ≥ 3), oriented towards `viewpoint[3]` when it is not NULL.
///
/// # Safety
/// `index` valid; `viewpoint` NULL or 3 doubles; `out` as documented.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_point_index_normals(
    index: *const mf_point_index,
    k: usize,
    viewpoint: *const f64,
    out: mf_points_buffer,
) -> mf_status {
    boundary(|| {
        let s = &unsafe { borrow(index, "index") }?.index;
        if k < 3 {
            return Err(FfiError::invalid("k must be at least 3"));
        }
        let view = if viewpoint.is_null() {
            None
        } else {
            let v = unsafe { std::slice::from_raw_parts(viewpoint, 3) };
            Some(Point3::new(v[0], v[1], v[2]))
        };
        let n = s.pca_normals(k, view);
        unsafe { write_points(&out, n.iter().map(|v| [v.x, v.y, v.z]), "out") }
    })
}

/// Correspondence rules, see `mf_find_correspondences`. Initialise with
/// `mf_correspondence_rules_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_correspondence_rules {
    pub struct_size: u32,
    /// Non-zero: reject closest points on a scan boundary edge or vertex.
    pub reject_boundary: i32,
    /// Reject when normals differ by more than this many degrees; ≤ 0: off.
    pub max_normal_angle_deg: f64,
    /// `MF_DISTANCE_LIMIT_*`.
    pub distance_limit_kind: i32,
    /// The limit: scan units (absolute) or a multiple of the template's mean edge.
    pub distance_limit: f64,
    /// Non-zero: reject when the segment to the target crosses the template.
    pub reject_crossing: i32,
    /// `MF_ROBUST_*`.
    pub robust_kind: i32,
    /// Scale of the robust weight, scan units.
    pub robust_scale: f64,
}

/// No distance limit.
pub const MF_DISTANCE_LIMIT_NONE: i32 = 0;
/// `distance_limit` in scan units.
pub const MF_DISTANCE_LIMIT_ABSOLUTE: i32 = 1;
/// `distance_limit` times the template's mean edge length.
pub const MF_DISTANCE_LIMIT_EDGE_MULTIPLE: i32 = 2;
/// Weight 1 for every accepted correspondence.
pub const MF_ROBUST_NONE: i32 = 0;
/// Welsch weights exp(-r²/2s²).
pub const MF_ROBUST_WELSCH: i32 = 1;
/// Geman-McClure weights 1/(1 + r²/s²)².
pub const MF_ROBUST_GEMAN_MCCLURE: i32 = 2;

/// Outcome per template vertex (`mf_find_correspondences`).
pub const MF_CORRESPONDENCE_ACCEPTED: i32 = 0;
pub const MF_CORRESPONDENCE_NO_TARGET: i32 = 1;
pub const MF_CORRESPONDENCE_BOUNDARY: i32 = 2;
pub const MF_CORRESPONDENCE_NORMAL: i32 = 3;
pub const MF_CORRESPONDENCE_DISTANCE: i32 = 4;
pub const MF_CORRESPONDENCE_CROSSING: i32 = 5;

/// Counts of `mf_find_correspondences`. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_correspondence_report {
    pub struct_size: u32,
    pub accepted: usize,
    pub no_target: usize,
    pub boundary: usize,
    pub normal: usize,
    pub distance: usize,
    pub crossing: usize,
    pub mean_accepted_distance: f64,
}

versioned!(mf_closest_points_out, mf_correspondence_rules, mf_correspondence_report);

/// The defaults of `mf_correspondence_rules` (the whole structure of this version).
fn correspondence_rules_defaults() -> mf_correspondence_rules {
    mf_correspondence_rules {
        struct_size: std::mem::size_of::<mf_correspondence_rules>() as u32,
        reject_boundary: 1,
        max_normal_angle_deg: 60.0,
        distance_limit_kind: MF_DISTANCE_LIMIT_EDGE_MULTIPLE,
        distance_limit: 10.0,
        reject_crossing: 0,
        robust_kind: MF_ROBUST_NONE,
        robust_scale: 1.0,
    }
}

/// Initialises `rules` (`struct_size`: `sizeof(mf_correspondence_rules)` in the caller's header) with the defaults: boundary rejection, 60° normal limit,
/// 10 mean edges distance limit, no crossing test, no robust weights.
///
/// # Safety
/// `rules` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_correspondence_rules_init(
    rules: *mut mf_correspondence_rules,
    struct_size: u32,
) -> mf_status {
    boundary(|| unsafe { versioned::init(rules, struct_size, correspondence_rules_defaults()) })
}

/// Deprecated (until 1.0): `mf_correspondence_rules_init(rules, sizeof *rules)`, which
/// writes no more than the caller's structure holds.
///
/// # Safety
/// `rules` NULL or writable for this version's `sizeof(mf_correspondence_rules)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_correspondence_rules_init(rules, sizeof *rules)")]
pub unsafe extern "C" fn mf_correspondence_rules_default(rules: *mut mf_correspondence_rules) -> mf_status {
    unsafe { mf_correspondence_rules_init(rules, std::mem::size_of::<mf_correspondence_rules>() as u32) }
}

/// # Safety
/// `rules` non-NULL and readable for its `struct_size` bytes.
unsafe fn rules_from(rules: *const mf_correspondence_rules) -> Result<CorrespondenceRules, FfiError> {
    let r = &unsafe { versioned::read(rules, correspondence_rules_defaults()) }?;
    let positive = |x: f64, what: &str| {
        if x > 0.0 && x.is_finite() {
            Ok(x)
        } else {
            Err(FfiError::invalid(format!("{what} must be positive, got {x}")))
        }
    };
    let max_distance = match r.distance_limit_kind {
        MF_DISTANCE_LIMIT_NONE => None,
        MF_DISTANCE_LIMIT_ABSOLUTE => Some(DistanceLimit::Absolute(positive(r.distance_limit, "distance_limit")?)),
        MF_DISTANCE_LIMIT_EDGE_MULTIPLE => Some(DistanceLimit::EdgeMultiple(positive(
            r.distance_limit,
            "distance_limit",
        )?)),
        k => return Err(FfiError::invalid(format!("unknown distance_limit_kind {k}"))),
    };
    let robust = match r.robust_kind {
        MF_ROBUST_NONE => None,
        MF_ROBUST_WELSCH => Some(RobustWeight::Welsch {
            scale: positive(r.robust_scale, "robust_scale")?,
        }),
        MF_ROBUST_GEMAN_MCCLURE => Some(RobustWeight::GemanMcClure {
            scale: positive(r.robust_scale, "robust_scale")?,
        }),
        k => return Err(FfiError::invalid(format!("unknown robust_kind {k}"))),
    };
    if r.max_normal_angle_deg.is_nan() {
        return Err(FfiError::invalid("max_normal_angle_deg is NaN"));
    }
    Ok(CorrespondenceRules {
        reject_boundary: r.reject_boundary != 0,
        max_normal_angle_deg: (r.max_normal_angle_deg > 0.0).then_some(r.max_normal_angle_deg),
        max_distance,
        reject_crossing: r.reject_crossing != 0,
        robust,
    })
}

/// For every vertex of `template` (its current positions, with angle-weighted
/// normals), the correspondence on the scan under `rules` (NULL: defaults):
/// target points into `targets` (`count` at least the vertex count; written for
/// rejected correspondences too, NaN where no closest point was found),
/// weights (0 when rejected), `MF_CORRESPONDENCE_*` statuses, and counts.
/// Every output may be NULL.
///
/// # Safety
/// Handles valid; arrays writable for one entry per template vertex.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_find_correspondences(
    template: *const mf_mesh,
    scan: *const mf_surface_index,
    rules: *const mf_correspondence_rules,
    targets: mf_points_buffer,
    weights: *mut f64,
    statuses: *mut i32,
    report: *mut mf_correspondence_report,
) -> mf_status {
    boundary(|| {
        let t = &unsafe { borrow(template, "template") }?.mesh;
        let s = &unsafe { borrow(scan, "scan") }?.index;
        let rules = if rules.is_null() {
            CorrespondenceRules::default()
        } else {
            unsafe { rules_from(rules) }?
        };
        t.validate()?;
        unsafe { versioned::check_output(report) }?;
        let normals = vertex_normals(t, NormalWeighting::Angle);
        let edge = mean_edge_length(t, &Edges::new(t));
        let template_index = if rules.reject_crossing {
            Some(SurfaceIndex::new(t)?)
        } else {
            None
        };
        let (c, r) = correspondence::find(
            &t.positions,
            &normals,
            &Target::Surface(s),
            &rules,
            edge,
            template_index.as_ref(),
        );
        if !targets.data.is_null() {
            let pts = c.iter().map(|c| {
                if c.status == Status::NoTarget {
                    [f64::NAN; 3]
                } else {
                    [c.target.x, c.target.y, c.target.z]
                }
            });
            unsafe { write_points(&targets, pts.collect::<Vec<_>>().into_iter(), "targets") }?;
        }
        unsafe {
            write_per_input(weights, c.iter().map(|c| c.weight));
            write_per_input(
                statuses,
                c.iter().map(|c| match c.status {
                    Status::Accepted => MF_CORRESPONDENCE_ACCEPTED,
                    Status::NoTarget => MF_CORRESPONDENCE_NO_TARGET,
                    Status::Boundary => MF_CORRESPONDENCE_BOUNDARY,
                    Status::Normal => MF_CORRESPONDENCE_NORMAL,
                    Status::Distance => MF_CORRESPONDENCE_DISTANCE,
                    Status::Crossing => MF_CORRESPONDENCE_CROSSING,
                }),
            );
            if !report.is_null() {
                let value = mf_correspondence_report {
                    struct_size: 0,
                    accepted: r.accepted,
                    no_target: r.no_target,
                    boundary: r.boundary,
                    normal: r.normal,
                    distance: r.distance,
                    crossing: r.crossing,
                    mean_accepted_distance: r.mean_accepted_distance,
                };
                versioned::write(report, value)?;
            }
        }
        Ok(())
    })
}

/// Evaluates barycentric locations on a mesh (a template's landmarks given
/// as triangle + barycentric coordinates): point `i` is
/// `Σ_k barycentric[3i+k] · vertex(triangles[i][k])`. `out.count` at least `count`.
///
/// # Safety
/// `mesh` valid; `triangles` and `barycentric` hold `count` and `3 count` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_mesh_evaluate_barycentric(
    mesh: *const mf_mesh,
    triangles: *const u32,
    barycentric: *const f64,
    count: usize,
    out: mf_points_buffer,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        if count > 0 && (triangles.is_null() || barycentric.is_null()) {
            return Err(FfiError::null(if triangles.is_null() {
                "triangles"
            } else {
                "barycentric"
            }));
        }
        let tris = if count == 0 {
            &[][..]
        } else {
            unsafe { std::slice::from_raw_parts(triangles, count) }
        };
        let bary = if count == 0 {
            &[][..]
        } else {
            unsafe { std::slice::from_raw_parts(barycentric, 3 * count) }
        };
        let mut pts = Vec::with_capacity(count);
        for (i, &t) in tris.iter().enumerate() {
            let tri = *m.triangles.get(t as usize).ok_or_else(|| {
                FfiError::invalid(format!(
                    "location {i}: triangle {t} is beyond the {} triangles",
                    m.triangle_count()
                ))
            })?;
            let b = &bary[3 * i..3 * i + 3];
            if !b.iter().all(|x| x.is_finite()) {
                return Err(FfiError::invalid(format!(
                    "location {i}: barycentric coordinates are not finite"
                )));
            }
            let p = (0..3)
                .map(|k| m.positions[tri[k] as usize].coords * b[k])
                .sum::<nalgebra::Vector3<f64>>();
            pts.push([p.x, p.y, p.z]);
        }
        unsafe { write_points(&out, pts.into_iter(), "out") }
    })
}
