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

/// Visits the pixels of a `width` × `height` grid whose centres lie in the
/// triangle `a b c` (pixel `(x, y)` spans `[x, x + 1] × [y, y + 1]`), with
/// the centre's barycentric weights of `a`, `b` and `c`. Centres on an edge
/// (to 1e-9 of a weight) belong to both triangles sharing it, so a surface
/// leaves no gaps between them. Degenerate and non-finite triangles cover
/// nothing.
pub(crate) fn covered_pixels(
    [a, b, c]: [[f64; 2]; 3],
    width: usize,
    height: usize,
    mut visit: impl FnMut(usize, usize, [f64; 3]),
) {
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if !area.is_finite() || area.abs() < 1e-12 || width == 0 || height == 0 {
        return;
    }
    let (x_lo, x_hi) = (a[0].min(b[0]).min(c[0]), a[0].max(b[0]).max(c[0]));
    let (y_lo, y_hi) = (a[1].min(b[1]).min(c[1]), a[1].max(b[1]).max(c[1]));
    if x_hi < 0.0 || y_hi < 0.0 || x_lo > width as f64 || y_lo > height as f64 {
        return;
    }
    let last = |hi: f64, n: usize| (hi.ceil() as usize).min(n - 1);
    for y in y_lo.floor().max(0.0) as usize..=last(y_hi, height) {
        for x in x_lo.floor().max(0.0) as usize..=last(x_hi, width) {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let wa = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
            let wb = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
            let wc = 1.0 - wa - wb;
            if wa >= -1e-9 && wb >= -1e-9 && wc >= -1e-9 {
                visit(x, y, [wa, wb, wc]);
            }
        }
    }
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
        covered_pixels([pa, pb, pc].map(|p| [p.x, p.y]), w, h, |x, y, [l0, l1, l2]| {
            let z = l0 * pa.z + l1 * pb.z + l2 * pc.z;
            let slot = y * w + x;
            if z <= depth[slot] {
                return;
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
        });
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_triangles_of_a_square_cover_its_pixels_with_no_gap() {
        // A 4 x 4 square from (1, 1) on a 10 x 10 grid, split along the
        // diagonal through the centres of pixels (1, 1) to (4, 4).
        let [p, q, r, s] = [[1.0, 1.0], [5.0, 1.0], [5.0, 5.0], [1.0, 5.0]];
        let mut hits = vec![0; 100];
        for tri in [[p, q, r], [p, r, s]] {
            covered_pixels(tri, 10, 10, |x, y, w| {
                hits[y * 10 + x] += 1;
                assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12 && w.iter().all(|&w| w >= -1e-9));
                let centre = [0, 1].map(|k| w[0] * tri[0][k] + w[1] * tri[1][k] + w[2] * tri[2][k]);
                assert!((centre[0] - (x as f64 + 0.5)).abs() < 1e-9 && (centre[1] - (y as f64 + 0.5)).abs() < 1e-9);
            });
        }
        for y in 0..10 {
            for x in 0..10 {
                let inside = (1..5).contains(&x) && (1..5).contains(&y);
                assert_eq!(hits[y * 10 + x] > 0, inside, "pixel ({x}, {y})");
            }
        }
        assert!(
            (1..5).all(|k| hits[k * 10 + k] == 2),
            "the shared edge's centres belong to both"
        );
        // Clipped to the grid; degenerate and non-finite triangles cover nothing.
        let mut n = 0;
        covered_pixels([[-5.0, -5.0], [20.0, -5.0], [-5.0, 20.0]], 4, 4, |_, _, _| n += 1);
        assert_eq!(n, 16);
        covered_pixels([[0.0, 0.0], [2.0, 2.0], [4.0, 4.0]], 4, 4, |_, _, _| n += 1);
        covered_pixels([[0.0, f64::NAN], [4.0, 0.0], [0.0, 4.0]], 4, 4, |_, _, _| n += 1);
        assert_eq!(n, 16);
    }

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
