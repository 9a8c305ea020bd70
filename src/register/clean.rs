//! Stage 2: the scan as the fit sees it: resampled when much denser than
//! the template, cut to the face (shoulders, clothes and stray pieces
//! dropped) and consistently oriented.

use super::RegisterError;
use super::align::Aligned;
use super::options::RegistrationOptions;
use crate::mesh::TriMesh;
use crate::mesh::topology::{Edges, connected_components};
use crate::spatial::SurfaceIndex;
use nalgebra::Point3;

/// The scan prepared for the fit.
pub struct PreparedScan {
    /// The scan's surface after resampling, cleaning and orienting.
    pub surface: SurfaceIndex,
    /// The colours of `surface`'s vertices, when the scan has colours.
    pub colours: Option<Vec<crate::mesh::Rgba>>,
    /// Triangles after resampling, before cleaning (the scan's own count
    /// when it was not resampled).
    pub triangles_resampled: usize,
    /// Vertices dropped as not part of the face.
    pub vertices_removed: usize,
    /// Triangles whose winding was reversed.
    pub triangles_reoriented: usize,
}

/// Resamples (see [`RegistrationOptions::scan_resolution`]), cleans (see
/// [`RegistrationOptions::clean_distance_iod`]) and orients `scan` against
/// the aligned template.
pub fn prepare_scan(
    scan: &TriMesh,
    aligned: &Aligned,
    options: &RegistrationOptions,
) -> Result<PreparedScan, RegisterError> {
    let mut work = match options
        .scan_resolution
        .and_then(|k| crate::mesh::resample::resample_to_edge(scan, k * aligned.edge))
    {
        // Colours follow the vertices (resampling keeps input vertices);
        // the other attributes are not used.
        Some(resampled) => TriMesh {
            colors: resampled.colors,
            ..TriMesh::new(resampled.positions, resampled.triangles)
        },
        None => TriMesh {
            colors: scan.colors.clone(),
            ..TriMesh::new(scan.positions.clone(), scan.triangles.clone())
        },
    };
    let triangles_resampled = work.triangle_count();
    let template_surface = SurfaceIndex::new(&aligned.mesh).map_err(RegisterError::Template)?;
    let vertices_removed = match options.clean_distance_iod {
        Some(k) if aligned.iod.is_finite() => clean_scan(&mut work, &aligned.mesh, &template_surface, k * aligned.iod)?,
        _ => 0,
    };
    if work.triangle_count() == 0 {
        return Err(RegisterError::NoOverlap);
    }
    let triangles_reoriented = orient_scan(&mut work, &aligned.mesh, &template_surface)?;
    Ok(PreparedScan {
        surface: SurfaceIndex::new(&work).map_err(RegisterError::Scan)?,
        colours: work.colors.take(),
        triangles_resampled,
        vertices_removed,
        triangles_reoriented,
    })
}

/// Removes scan vertices farther than `limit` from the aligned template and
/// components smaller than 1% of the largest; returns how many were removed.
fn clean_scan(
    scan: &mut TriMesh,
    template: &TriMesh,
    surface: &SurfaceIndex,
    limit: f64,
) -> Result<usize, RegisterError> {
    let before = scan.vertex_count();
    // Most scan points decide on the nearest template *vertex* (a kd-tree is
    // several times faster than exact surface queries): the surface is no
    // farther than that vertex, and no nearer than its distance minus the
    // longest template edge. Only the points in between need the exact test.
    let longest = Edges::new(template)
        .edges
        .iter()
        .map(|&[a, b]| (template.positions[a as usize] - template.positions[b as usize]).norm())
        .fold(0.0, f64::max);
    let vertices = crate::spatial::PointIndex::new(&template.positions).map_err(RegisterError::Template)?;
    let nearest = vertices.nearest_many(&scan.positions);
    let unsure: Vec<usize> = (0..nearest.len())
        .filter(|&i| nearest[i].is_some_and(|(_, d)| d > limit && d <= limit + longest))
        .collect();
    let exact = surface.closest_points(&unsure.iter().map(|&i| scan.positions[i]).collect::<Vec<_>>(), limit);
    let mut keep: Vec<bool> = nearest.iter().map(|h| h.is_some_and(|(_, d)| d <= limit)).collect();
    for (&i, h) in unsure.iter().zip(&exact) {
        keep[i] = h.is_some();
    }
    scan.retain_vertices(&keep);
    let c = connected_components(scan);
    if let Some(&largest) = c.triangle_counts.first() {
        let keep: Vec<bool> = c
            .vertex_component
            .iter()
            .map(|&k| c.triangle_counts[k as usize] * 100 >= largest && c.triangle_counts[k as usize] > 0)
            .collect();
        scan.retain_vertices(&keep);
    }
    Ok(before - scan.vertex_count())
}

/// Makes the scan's triangles agree in orientation with their neighbours and
/// turns each consistently oriented patch that faces away from the aligned
/// template (area-weighted normal disagreement at the closest template
/// points over 4 times the agreement), so that the normal-compatibility rule sees a scan
/// whose views were wound differently as it is. Returns the triangles flipped.
fn orient_scan(scan: &mut TriMesh, template: &TriMesh, surface: &SurfaceIndex) -> Result<usize, RegisterError> {
    let edges = Edges::new(scan);
    let patches = crate::mesh::topology::orientation_patches(scan, &edges);
    for (tri, &flip) in scan.triangles.iter_mut().zip(&patches.flip) {
        if flip {
            tri.swap(1, 2);
        }
    }
    // Vote on a bounded sample of each patch's triangles.
    const SAMPLES_PER_PATCH: usize = 512;
    let mut seen = vec![0usize; patches.triangle_counts.len()];
    let mut sample = Vec::new();
    for (t, &p) in patches.triangle_patch.iter().enumerate() {
        let stride = patches.triangle_counts[p as usize].div_ceil(SAMPLES_PER_PATCH);
        if seen[p as usize] % stride == 0 {
            sample.push(t);
        }
        seen[p as usize] += 1;
    }
    let centroids: Vec<Point3<f64>> = sample
        .iter()
        .map(|&t| {
            let [a, b, c] = scan.triangle_points(t);
            Point3::from((a.coords + b.coords + c.coords) / 3.0)
        })
        .collect();
    let template_normals = crate::mesh::geometry::face_normals(template);
    let hits = surface.closest_points(&centroids, f64::INFINITY);
    // Agreement and disagreement per patch, area-weighted.
    let mut agree = vec![0.0f64; patches.triangle_counts.len()];
    let mut disagree = vec![0.0f64; patches.triangle_counts.len()];
    for (&t, hit) in sample.iter().zip(&hits) {
        if let Some(h) = hit {
            let [a, b, c] = scan.triangle_points(t);
            // Twice the area times the unit normal: larger triangles count more.
            let d = (b - a).cross(&(c - a)).dot(&template_normals[h.triangle as usize]);
            let p = patches.triangle_patch[t] as usize;
            if d >= 0.0 {
                agree[p] += d;
            } else {
                disagree[p] -= d;
            }
        }
    }
    // A patch facing inwards disagrees almost everywhere; one that merely
    // lies where the template curls (lips, ears) disagrees in part.
    let inward: Vec<bool> = agree.iter().zip(&disagree).map(|(&a, &d)| d > 4.0 * a).collect();
    let mut flipped = patches.flip.iter().filter(|&&f| f).count();
    for (t, tri) in scan.triangles.iter_mut().enumerate() {
        if inward[patches.triangle_patch[t] as usize] {
            tri.swap(1, 2);
            // A triangle flipped twice is back to its input winding.
            if patches.flip[t] {
                flipped -= 1;
            } else {
                flipped += 1;
            }
        }
    }
    Ok(flipped)
}
