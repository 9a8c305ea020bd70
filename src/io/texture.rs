//! Texture images of OBJ scans, baked into vertex colours.
//!
//! Textured scanners (and menpo's, Meshlab's exports) write an OBJ with
//! per-corner texture coordinates, an `mtllib` material file and a `map_Kd`
//! image. The registration carries per-vertex colour, so [`super::read_mesh`]
//! samples the image at each vertex's texture coordinate (bilinearly, OBJ's
//! `v = 0` at the image's bottom row, coordinates wrapped into [0, 1) as
//! OBJ's default `-clamp off` repeats the image). A vertex on a texture seam
//! has several coordinates; the first one read is the vertex's, and it is a
//! valid place in the image for that vertex.

use super::IoError;
use crate::mesh::{Rgba, TriMesh};
use std::path::{Path, PathBuf};

/// The diffuse texture image an OBJ file's first material library names for
/// the first material that has a `map_Kd`, resolved against the folders of
/// the OBJ and of the material file; `None` when there is none (no `mtllib`,
/// no `map_Kd`, a material file that cannot be read).
pub fn obj_texture_path(obj: &Path) -> Option<PathBuf> {
    use std::io::BufRead;
    // Line by line (an OBJ may be large; `mtllib` usually comes first).
    let reader = std::io::BufReader::new(std::fs::File::open(obj).ok()?);
    let folder = obj.parent().unwrap_or(Path::new(""));
    for line in reader.split(b'\n') {
        let line = line.ok()?;
        let line = String::from_utf8_lossy(&line);
        let Some(name) = line.trim_start().strip_prefix("mtllib") else {
            continue;
        };
        let name = name.trim();
        if name.is_empty() {
            continue;
        }
        let mtl_path = folder.join(name);
        let Ok(mtl) = std::fs::read(&mtl_path) else {
            continue;
        };
        let mtl_folder = mtl_path.parent().unwrap_or(folder);
        for m in String::from_utf8_lossy(&mtl).lines() {
            if let Some(rest) = m.trim_start().strip_prefix("map_Kd") {
                // Options (`-s 1 1 1`, `-clamp on`) come before the file
                // name, which is the last word.
                let file = rest.split_whitespace().last()?;
                let file = file.replace('\\', "/");
                return [mtl_folder.join(&file), folder.join(&file)]
                    .into_iter()
                    .find(|p| p.is_file());
            }
        }
    }
    None
}

/// Reads a texture image (PNG or JPEG) as 8-bit RGBA.
pub fn read_texture(path: &Path) -> Result<image::RgbaImage, IoError> {
    let image = image::open(path)
        .map_err(|e| IoError::malformed("texture image", path.display().to_string(), e.to_string()))?;
    Ok(image.to_rgba8())
}

/// Sets `mesh.colors` from `texture` at each vertex's texture coordinate
/// (vertices without one, or with a non-finite one, get the image's mean
/// colour). No effect on a mesh without texture coordinates.
pub fn bake_texture(mesh: &mut TriMesh, texture: &image::RgbaImage) {
    let Some(uvs) = &mesh.uvs else {
        return;
    };
    let (w, h) = texture.dimensions();
    if w == 0 || h == 0 {
        return;
    }
    let mean = {
        let mut sum = [0f64; 4];
        for p in texture.pixels() {
            sum.iter_mut().zip(p.0).for_each(|(s, c)| *s += f64::from(c));
        }
        sum.map(|s| (s / (f64::from(w) * f64::from(h))).round() as u8)
    };
    let texel = |x: i64, y: i64| -> [f64; 4] {
        let x = x.rem_euclid(i64::from(w)) as u32;
        let y = y.rem_euclid(i64::from(h)) as u32;
        texture.get_pixel(x, y).0.map(f64::from)
    };
    let sample = |uv: &[f64; 2]| -> Rgba {
        if !(uv[0].is_finite() && uv[1].is_finite()) {
            return mean;
        }
        // Texel centres at half-integers; v up, rows down.
        let x = uv[0].rem_euclid(1.0) * f64::from(w) - 0.5;
        let y = (1.0 - uv[1].rem_euclid(1.0)) * f64::from(h) - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let mut out = [0u8; 4];
        let corners = [
            (texel(x0, y0), (1.0 - fx) * (1.0 - fy)),
            (texel(x0 + 1, y0), fx * (1.0 - fy)),
            (texel(x0, y0 + 1), (1.0 - fx) * fy),
            (texel(x0 + 1, y0 + 1), fx * fy),
        ];
        for (c, o) in out.iter_mut().enumerate() {
            let v: f64 = corners.iter().map(|(t, wt)| t[c] * wt).sum();
            *o = v.round().clamp(0.0, 255.0) as u8;
        }
        out
    };
    mesh.colors = Some(uvs.iter().map(sample).collect());
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn bilinear_samples_with_v_up() {
        // 2 x 2 image: top row red, green; bottom row blue, white.
        let mut img = image::RgbaImage::new(2, 2);
        img.put_pixel(0, 0, image::Rgba([255, 0, 0, 255]));
        img.put_pixel(1, 0, image::Rgba([0, 255, 0, 255]));
        img.put_pixel(0, 1, image::Rgba([0, 0, 255, 255]));
        img.put_pixel(1, 1, image::Rgba([255, 255, 255, 255]));
        let mut m = TriMesh::new(vec![Point3::origin(); 3], vec![[0, 1, 2]]);
        // Texel centres: (0.25, 0.75) is the top-left texel, (0.75, 0.25) bottom-right.
        m.uvs = Some(vec![[0.25, 0.75], [0.75, 0.25], [0.5, 0.75]]);
        bake_texture(&mut m, &img);
        let c = m.colors.unwrap();
        assert_eq!(c[0], [255, 0, 0, 255]);
        assert_eq!(c[1], [255, 255, 255, 255]);
        // Halfway between red and green.
        assert_eq!(c[2], [128, 128, 0, 255]);
    }
}
