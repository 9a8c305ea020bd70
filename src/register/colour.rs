//! The scan's colour carried to the registered template (for the colour
//! model, which the paper leaves as future work).
//!
//! A corresponded vertex takes the colour of its closest scan point,
//! interpolated from the scan triangle's vertex colours. The others (holes,
//! occluded or rejected parts) have no observation; they are filled from
//! their neighbours so that every registered face is complete, as a PCA
//! needs it: first by growing the observed region one ring at a time (each
//! new vertex the mean of its coloured neighbours), then by relaxing the
//! filled vertices towards their neighbours' mean, the observed ones held,
//! so that the fill has no rings.

use crate::mesh::topology::vertex_neighbors;
use crate::mesh::{Rgba, TriMesh};
use crate::spatial::SurfaceHit;

/// Relaxation sweeps over the filled vertices after the region growing.
const RELAXATION_SWEEPS: usize = 30;

/// Per template vertex, the colour of the scan at its closest point where
/// `observed`, filled elsewhere (see the module documentation); `None`
/// when the scan has no colours or no vertex is observed.
///
/// `scan_colours` are the colours of the vertices of the mesh the hits
/// refer to; `closest[v]` is template vertex `v`'s closest scan point.
pub fn transfer(
    result: &TriMesh,
    scan_triangles: &[[u32; 3]],
    scan_colours: Option<&[Rgba]>,
    closest: &[Option<SurfaceHit>],
    observed: &[bool],
) -> Option<Vec<Rgba>> {
    let colours = scan_colours?;
    let n = result.vertex_count();
    let mut rgb: Vec<Option<[f64; 4]>> = (0..n)
        .map(|v| {
            let hit = closest
                .get(v)
                .copied()
                .flatten()
                .filter(|_| observed.get(v) == Some(&true))?;
            let tri = scan_triangles.get(hit.triangle as usize)?;
            let mut c = [0.0; 4];
            for (&corner, &w) in tri.iter().zip(&hit.barycentric) {
                let k = colours.get(corner as usize)?;
                c.iter_mut().zip(k).for_each(|(a, &b)| *a += w * f64::from(b));
            }
            Some(c)
        })
        .collect();
    if rgb.iter().all(Option::is_none) {
        return None;
    }
    let fixed: Vec<bool> = rgb.iter().map(Option::is_some).collect();
    let neighbours = vertex_neighbors(result);
    // Grow the coloured region ring by ring.
    loop {
        let ring: Vec<(usize, [f64; 4])> = (0..n)
            .filter(|&v| rgb[v].is_none())
            .filter_map(|v| mean_of(neighbours.row(v).iter().filter_map(|&u| rgb[u as usize])).map(|c| (v, c)))
            .collect();
        if ring.is_empty() {
            break;
        }
        for (v, c) in ring {
            rgb[v] = Some(c);
        }
    }
    // Relax the filled part (Gauss-Seidel on the graph Laplacian).
    for _ in 0..RELAXATION_SWEEPS {
        for v in 0..n {
            if !fixed[v]
                && let Some(c) = mean_of(neighbours.row(v).iter().filter_map(|&u| rgb[u as usize]))
            {
                rgb[v] = Some(c);
            }
        }
    }
    // Vertices in components with no observation at all: the mean observed colour.
    let overall = mean_of(rgb.iter().zip(&fixed).filter(|(_, f)| **f).filter_map(|(c, _)| *c))?;
    Some(
        rgb.into_iter()
            .map(|c| c.unwrap_or(overall).map(|x| x.round().clamp(0.0, 255.0) as u8))
            .collect(),
    )
}

fn mean_of(colours: impl Iterator<Item = [f64; 4]>) -> Option<[f64; 4]> {
    let (mut sum, mut count) = ([0.0; 4], 0usize);
    for c in colours {
        sum.iter_mut().zip(c).for_each(|(s, x)| *s += x);
        count += 1;
    }
    (count > 0).then(|| sum.map(|s| s / count as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::SurfaceIndex;
    use nalgebra::Point3;

    /// A strip of 2 x k quads along x.
    fn strip(k: usize, z: f64) -> TriMesh {
        let mut p = Vec::new();
        for i in 0..=k {
            p.push(Point3::new(i as f64, 0.0, z));
            p.push(Point3::new(i as f64, 1.0, z));
        }
        let mut t = Vec::new();
        for i in 0..k as u32 {
            let (a, b, c, d) = (2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3);
            t.push([a, c, b]);
            t.push([b, c, d]);
        }
        TriMesh::new(p, t)
    }

    #[test]
    fn interpolates_observed_and_fills_the_rest() {
        // The scan: red at x = 0 blending to blue at x = 4.
        let scan = strip(4, 0.0);
        let colours: Vec<Rgba> = scan
            .positions
            .iter()
            .map(|p| {
                let t = p.x / 4.0;
                [(255.0 * (1.0 - t)).round() as u8, 0, (255.0 * t).round() as u8, 255]
            })
            .collect();
        let index = SurfaceIndex::new(&scan).unwrap();
        // The template: a finer strip above the scan's first half, longer than it.
        let mut template = strip(8, 0.1);
        template.positions.iter_mut().for_each(|p| p.x *= 0.75);
        let closest = index.closest_points(&template.positions, f64::INFINITY);
        // Only the vertices over x <= 2 are observed.
        let observed: Vec<bool> = template.positions.iter().map(|p| p.x <= 2.0).collect();
        let c = transfer(&template, &scan.triangles, Some(&colours), &closest, &observed).unwrap();
        for (v, p) in template.positions.iter().enumerate() {
            if observed[v] {
                let want = 255.0 * p.x / 4.0;
                assert!(
                    (f64::from(c[v][2]) - want).abs() <= 1.0,
                    "vertex {v}: {:?} at x {}",
                    c[v],
                    p.x
                );
            } else {
                // Filled from the observed side: the colour at the edge of
                // the observation (the last observed column, x = 1.5: 96).
                assert!((92..=100).contains(&c[v][2]), "vertex {v}: {:?}", c[v]);
            }
        }
        // Nothing observed, or no colours: nothing to carry.
        assert!(transfer(&template, &scan.triangles, Some(&colours), &closest, &[false; 18]).is_none());
        assert!(transfer(&template, &scan.triangles, None, &closest, &observed).is_none());
    }
}
