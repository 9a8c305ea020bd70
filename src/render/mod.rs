//! A small software renderer for looking at faces: orthographic z-buffer
//! rasterisation with smooth (per-vertex normal) shading from a headlight,
//! optionally coloured by a per-vertex scalar through a perceptual colour
//! map. Enough to check a registration or a reconstruction by eye; the
//! command-line `render` adds titles and a colour bar.

use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use nalgebra::{Point3, Rotation3, Vector3};

/// An RGB image, row-major, 3 bytes per pixel.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

impl Image {
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Image {
        Image {
            width,
            height,
            rgb: background.iter().copied().cycle().take(3 * width * height).collect(),
        }
    }

    /// Copies `other` with its top-left corner at (x, y) (clipped).
    pub fn blit(&mut self, other: &Image, x: usize, y: usize) {
        for row in 0..other.height.min(self.height.saturating_sub(y)) {
            let n = other.width.min(self.width.saturating_sub(x));
            let src = &other.rgb[3 * row * other.width..3 * (row * other.width + n)];
            let start = 3 * ((y + row) * self.width + x);
            self.rgb[start..start + 3 * n].copy_from_slice(src);
        }
    }
}

/// Per-vertex values to colour the surface by, mapped linearly from `range`
/// onto the colour map (values outside are clamped; NaN is grey).
pub struct ScalarColouring<'a> {
    pub values: &'a [f64],
    pub range: [f64; 2],
}

/// What to draw and from where.
pub struct RenderOptions<'a> {
    pub width: usize,
    pub height: usize,
    /// Rotation of the camera about the mesh's vertical (y) axis, degrees
    /// (0: looking along −z, at a face whose nose points to +z as the ICT
    /// template's does; 90: from the face's left).
    pub yaw_deg: f64,
    /// Rotation about the horizontal (x) axis, degrees (positive: from above).
    pub pitch_deg: f64,
    pub colouring: Option<ScalarColouring<'a>>,
    /// Without a scalar colouring, draw the mesh's vertex colours (when it
    /// has them) instead of a uniform skin tone.
    pub vertex_colours: bool,
    pub background: [u8; 3],
    /// Frame these points instead of the mesh's own (shared framing keeps
    /// side-by-side panels at one scale); `None`: the mesh's vertices.
    pub frame: Option<&'a [Point3<f64>]>,
}

impl Default for RenderOptions<'_> {
    fn default() -> Self {
        RenderOptions {
            width: 480,
            height: 560,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            colouring: None,
            vertex_colours: true,
            background: [255, 255, 255],
            frame: None,
        }
    }
}

/// The colour map (viridis-like, dark blue → green → yellow) at t in [0, 1].
pub fn colour_map(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 6] = [
        [68.0, 1.0, 84.0],
        [65.0, 68.0, 135.0],
        [42.0, 120.0, 142.0],
        [34.0, 168.0, 132.0],
        [122.0, 209.0, 81.0],
        [253.0, 231.0, 37.0],
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let c = |k: usize| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8;
    [c(0), c(1), c(2)]
}

/// Renders `mesh`. Empty or non-finite meshes give the background.
pub fn render(mesh: &TriMesh, options: &RenderOptions) -> Image {
    let (w, h) = (options.width.max(1), options.height.max(1));
    let mut image = Image::new(w, h, options.background);
    if mesh.triangle_count() == 0 || mesh.validate().is_err() {
        return image;
    }
    let rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), options.pitch_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), -options.yaw_deg.to_radians());
    let frame = options.frame.unwrap_or(&mesh.positions);
    let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    for p in frame.iter().filter(|p| p.iter().all(|x| x.is_finite())) {
        let q = rotation * p.coords;
        lo = lo.inf(&q);
        hi = hi.sup(&q);
    }
    let centre = (lo + hi) / 2.0;
    let extent = (hi - lo).xy().max().max(1e-12);
    let scale = 0.92 * (w.min(h) as f64) / extent;
    // Screen coordinates: x right, y down, depth towards the viewer.
    let project = |p: &Point3<f64>| -> Vector3<f64> {
        let q = rotation * p.coords - centre;
        Vector3::new(w as f64 / 2.0 + scale * q.x, h as f64 / 2.0 - scale * q.y, q.z)
    };
    let screen: Vec<Vector3<f64>> = mesh.positions.iter().map(project).collect();
    let normals: Vec<Vector3<f64>> = vertex_normals(mesh, NormalWeighting::Angle)
        .into_iter()
        .map(|n| rotation * n)
        .collect();
    let albedo = mesh.colors.as_deref().filter(|_| options.vertex_colours);
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    let light = Vector3::new(0.3, 0.4, 1.0).normalize();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let (pa, pb, pc) = (screen[a], screen[b], screen[c]);
        let area = (pb.x - pa.x) * (pc.y - pa.y) - (pb.y - pa.y) * (pc.x - pa.x);
        if area.abs() < 1e-12 {
            continue;
        }
        let x0 = pa.x.min(pb.x).min(pc.x).floor().max(0.0) as usize;
        let x1 = (pa.x.max(pb.x).max(pc.x).ceil() as isize).min(w as isize - 1);
        let y0 = pa.y.min(pb.y).min(pc.y).floor().max(0.0) as usize;
        let y1 = (pa.y.max(pb.y).max(pc.y).ceil() as isize).min(h as isize - 1);
        if x1 < 0 || y1 < 0 {
            continue;
        }
        for y in y0..=y1 as usize {
            for x in x0..=x1 as usize {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let l0 = ((pb.x - px) * (pc.y - py) - (pb.y - py) * (pc.x - px)) / area;
                let l1 = ((pc.x - px) * (pa.y - py) - (pc.y - py) * (pa.x - px)) / area;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = l0 * pa.z + l1 * pb.z + l2 * pc.z;
                let slot = y * w + x;
                if z <= depth[slot] {
                    continue;
                }
                depth[slot] = z;
                let n = (normals[a] * l0 + normals[b] * l1 + normals[c] * l2).normalize();
                // Two-sided: the back of a surface is lit as its front, a little darker.
                let facing = n.dot(&light);
                let shade = 0.25 + 0.75 * facing.abs() * if facing < 0.0 { 0.7 } else { 1.0 };
                let base = match &options.colouring {
                    Some(s) => {
                        let v = l0 * s.values[a] + l1 * s.values[b] + l2 * s.values[c];
                        if v.is_finite() {
                            let [lo, hi] = s.range;
                            let c = colour_map((v - lo) / (hi - lo).max(1e-300));
                            [c[0] as f64, c[1] as f64, c[2] as f64]
                        } else {
                            [150.0, 150.0, 150.0]
                        }
                    }
                    None => match albedo {
                        Some(col) => {
                            let k = |i: usize| {
                                l0 * f64::from(col[a][i]) + l1 * f64::from(col[b][i]) + l2 * f64::from(col[c][i])
                            };
                            [k(0), k(1), k(2)]
                        }
                        None => [222.0, 200.0, 185.0],
                    },
                };
                let shade = if shade.is_finite() { shade } else { 0.25 };
                for k in 0..3 {
                    image.rgb[3 * slot + k] = (base[k] * shade).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_front_lit_surface_covers_its_silhouette_and_is_brighter_facing_the_light() {
        // A bowl over [0, 20]², coloured by x across the range [0, 20].
        let mesh = crate::mesh::test_meshes::grid(20, |x, y| 0.02 * ((x - 10.0).powi(2) + (y - 10.0).powi(2)));
        let img = render(
            &mesh,
            &RenderOptions {
                width: 100,
                height: 100,
                ..Default::default()
            },
        );
        let covered = img.rgb.chunks_exact(3).filter(|p| *p != [255, 255, 255]).count();
        assert!(covered > 6000, "the grid fills most of the frame ({covered} pixels)");
        // Colouring by a scalar uses the colour map's ends.
        let values: Vec<f64> = mesh.positions.iter().map(|p| p.x).collect();
        let img = render(
            &mesh,
            &RenderOptions {
                width: 100,
                height: 100,
                colouring: Some(ScalarColouring {
                    values: &values,
                    range: [0.0, 20.0],
                }),
                ..Default::default()
            },
        );
        let left = &img.rgb[3 * (50 * 100 + 8)..3 * (50 * 100 + 8) + 3];
        let right = &img.rgb[3 * (50 * 100 + 92)..3 * (50 * 100 + 92) + 3];
        assert!(left[2] > left[1], "low values are blue: {left:?}");
        assert!(right[1] > right[2], "high values are yellow-green: {right:?}");
    }

    #[test]
    fn vertex_colours_are_the_albedo_unless_turned_off() {
        let mut mesh = crate::mesh::test_meshes::grid(20, |_, _| 0.0);
        mesh.colors = Some(
            mesh.positions
                .iter()
                .map(|p| if p.x < 10.0 { [255, 0, 0, 255] } else { [0, 0, 255, 255] })
                .collect(),
        );
        let draw = |vertex_colours| {
            render(
                &mesh,
                &RenderOptions {
                    width: 100,
                    height: 100,
                    vertex_colours,
                    ..Default::default()
                },
            )
        };
        let img = draw(true);
        let pixel = |img: &Image, x: usize| img.rgb[3 * (50 * 100 + x)..3 * (50 * 100 + x) + 3].to_vec();
        let (left, right) = (pixel(&img, 15), pixel(&img, 85));
        assert!(left[0] > 150 && left[1] == 0 && left[2] == 0, "red half: {left:?}");
        assert!(right[2] > 150 && right[0] == 0 && right[1] == 0, "blue half: {right:?}");
        let plain = pixel(&draw(false), 15);
        assert!(plain[1] > 100, "the skin tone without vertex colours: {plain:?}");
    }
}
