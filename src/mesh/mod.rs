//! Triangle meshes: the type every stage of the pipeline reads and writes,
//! its validation, topology, geometry, differential operators and repairs.
//!
//! Conventions used throughout the crate:
//! - positions are `f64` in the units of the file they came from (no unit is
//!   assumed; [`geometry::guess_units`] only guesses);
//! - triangles are `[u32; 3]` vertex indices, counter-clockwise seen from the
//!   side their normal points to (right-hand rule);
//! - optional per-vertex attributes (normals, colours, texture coordinates)
//!   have exactly one entry per vertex and follow the vertices through every
//!   operation that keeps, drops or duplicates vertices.

pub mod cloud;
pub mod deformation;
pub mod geometry;
pub mod laplacian;
pub mod repair;
pub mod resample;
pub mod topology;

use nalgebra::{Point3, Vector3};

/// An RGBA colour, 8 bits per channel (PLY's `uchar red/green/blue/alpha`).
pub type Rgba = [u8; 4];

/// An 8-bit colour's RGB in [0, 1] (the colour model's units; alpha dropped).
pub fn rgb_unit(c: Rgba) -> [f64; 3] {
    [c[0], c[1], c[2]].map(|v| f64::from(v) / 255.0)
}

/// RGB in [0, 1] (clamped; NaN as 0) as an opaque 8-bit colour.
pub fn rgba_from_unit(rgb: [f64; 3]) -> Rgba {
    let byte = |v: f64| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [byte(rgb[0]), byte(rgb[1]), byte(rgb[2]), 255]
}

/// A triangle mesh with optional per-vertex attributes.
///
/// The fields are public so that callers can build and edit meshes freely;
/// [`TriMesh::validate`] checks the invariants that the algorithms rely on.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, in the units of the source data.
    pub positions: Vec<Point3<f64>>,
    /// Vertex indices of each triangle, counter-clockwise.
    pub triangles: Vec<[u32; 3]>,
    /// Per-vertex normals as read from a file (not necessarily unit length).
    pub normals: Option<Vec<Vector3<f64>>>,
    /// Per-vertex colours.
    pub colors: Option<Vec<Rgba>>,
    /// Per-vertex texture coordinates (u, v).
    pub uvs: Option<Vec<[f64; 2]>>,
}

/// What is wrong with a mesh, precisely enough to find it in the file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh is empty: it has {vertices} vertices and {triangles} triangles")]
    Empty { vertices: usize, triangles: usize },
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has only {vertex_count} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u64,
        vertex_count: usize,
    },
    #[error(
        "vertex {vertex} has a non-finite coordinate ({value} on axis {axis}); repair the mesh to drop such vertices"
    )]
    NonFinite { vertex: usize, axis: usize, value: f64 },
    #[error("the {attribute} attribute has {len} entries, but the mesh has {expected} vertices")]
    AttributeLength {
        attribute: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("triangle {triangle} is degenerate (zero area); run a repair first")]
    DegenerateTriangle { triangle: usize },
    #[error("the mesh has {count} vertices, more than the 2^32 - 1 that u32 indices address")]
    TooManyVertices { count: usize },
    #[error("{0}")]
    Invalid(String),
}

/// An optional per-vertex attribute of `len` entries against `n` vertices
/// (meshes and point clouds share the rule).
pub(crate) fn check_attribute_length(attribute: &'static str, len: Option<usize>, n: usize) -> Result<(), MeshError> {
    match len {
        Some(len) if len != n => Err(MeshError::AttributeLength {
            attribute,
            len,
            expected: n,
        }),
        _ => Ok(()),
    }
}

impl TriMesh {
    /// A mesh from positions and triangles, without attributes; not validated.
    pub fn new(positions: Vec<Point3<f64>>, triangles: Vec<[u32; 3]>) -> Self {
        TriMesh {
            positions,
            triangles,
            ..Default::default()
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Checks the invariants the algorithms rely on: at least one vertex and
    /// one triangle, every index in range, every coordinate finite, every
    /// attribute one entry per vertex. Reports the first problem found.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.positions.is_empty() || self.triangles.is_empty() {
            return Err(MeshError::Empty {
                vertices: self.positions.len(),
                triangles: self.triangles.len(),
            });
        }
        self.validate_allow_empty()
    }

    /// Like [`TriMesh::validate`], but an empty mesh (or a point set with no
    /// triangles) is accepted: the check of the geometric algorithms, which
    /// must be able to work on point clouds.
    pub fn validate_allow_empty(&self) -> Result<(), MeshError> {
        self.validate_indices()?;
        for (vertex, p) in self.positions.iter().enumerate() {
            if let Some(axis) = (0..3).find(|&a| !p[a].is_finite()) {
                return Err(MeshError::NonFinite {
                    vertex,
                    axis,
                    value: p[axis],
                });
            }
        }
        Ok(())
    }

    /// The structural part of validation: indices in range and attribute
    /// lengths, but non-finite coordinates allowed. Readers check this much
    /// (scanners write NaN for missing samples, and [`repair::repair`] removes them).
    pub fn validate_indices(&self) -> Result<(), MeshError> {
        let n = self.positions.len();
        if n > u32::MAX as usize {
            return Err(MeshError::TooManyVertices { count: n });
        }
        for (triangle, t) in self.triangles.iter().enumerate() {
            if let Some(&index) = t.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::IndexOutOfRange {
                    triangle,
                    index: index as u64,
                    vertex_count: n,
                });
            }
        }
        check_attribute_length("normal", self.normals.as_ref().map(Vec::len), n)?;
        check_attribute_length("colour", self.colors.as_ref().map(Vec::len), n)?;
        check_attribute_length("texture coordinate", self.uvs.as_ref().map(Vec::len), n)?;
        Ok(())
    }

    /// The three corner positions of triangle `t`.
    #[inline]
    pub fn triangle_points(&self, t: usize) -> [Point3<f64>; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Keeps the vertices for which `keep[v]` holds, renumbering them in
    /// order; triangles that use a dropped vertex are dropped too. Returns the
    /// map from old to new vertex index (`u32::MAX` for dropped vertices).
    pub fn retain_vertices(&mut self, keep: &[bool]) -> Vec<u32> {
        assert_eq!(keep.len(), self.positions.len(), "one flag per vertex");
        let mut map = vec![u32::MAX; keep.len()];
        let mut next = 0u32;
        for (v, &k) in keep.iter().enumerate() {
            if k {
                map[v] = next;
                next += 1;
            }
        }
        self.remap_vertices(&map, next as usize);
        map
    }

    /// Rebuilds the vertex arrays so that old vertex `v` becomes `map[v]`
    /// (`u32::MAX`: dropped). Several old vertices may map to one new vertex
    /// (a merge): the first one keeps its attributes. Triangles touching a
    /// dropped vertex are removed.
    pub(crate) fn remap_vertices(&mut self, map: &[u32], new_count: usize) {
        fn gather<T: Copy>(src: &[T], map: &[u32], new_count: usize) -> Vec<T> {
            let mut out: Vec<Option<T>> = vec![None; new_count];
            for (old, &new) in map.iter().enumerate() {
                if new != u32::MAX && out[new as usize].is_none() {
                    out[new as usize] = Some(src[old]);
                }
            }
            out.into_iter()
                .map(|x| x.expect("every new vertex has a source"))
                .collect()
        }
        self.positions = gather(&self.positions, map, new_count);
        self.normals = self.normals.as_deref().map(|a| gather(a, map, new_count));
        self.colors = self.colors.as_deref().map(|a| gather(a, map, new_count));
        self.uvs = self.uvs.as_deref().map(|a| gather(a, map, new_count));
        self.triangles = self
            .triangles
            .iter()
            .filter_map(|t| {
                let m = t.map(|i| map[i as usize]);
                m.iter().all(|&i| i != u32::MAX).then_some(m)
            })
            .collect();
    }

    /// Appends a copy of vertex `v` (position and attributes) and returns its index.
    pub(crate) fn duplicate_vertex(&mut self, v: u32) -> u32 {
        let v = v as usize;
        let new = self.positions.len() as u32;
        self.positions.push(self.positions[v]);
        if let Some(a) = self.normals.as_mut() {
            a.push(a[v]);
        }
        if let Some(a) = self.colors.as_mut() {
            a.push(a[v]);
        }
        if let Some(a) = self.uvs.as_mut() {
            a.push(a[v]);
        }
        new
    }
}

#[cfg(test)]
pub(crate) mod test_meshes {
    use super::TriMesh;
    use nalgebra::Point3;

    /// A regular `n × n` grid of unit squares in the z = 0 plane, each split
    /// along alternating diagonals, optionally bent into a height field.
    pub fn grid(n: usize, height: impl Fn(f64, f64) -> f64) -> TriMesh {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f64, j as f64);
                positions.push(Point3::new(x, y, height(x, y)));
            }
        }
        let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let mut triangles = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    triangles.push([a, b, c]);
                    triangles.push([a, c, d]);
                } else {
                    triangles.push([a, b, d]);
                    triangles.push([b, c, d]);
                }
            }
        }
        TriMesh::new(positions, triangles)
    }

    /// A closed octahedron of circumradius 1.
    pub fn octahedron() -> TriMesh {
        let p = vec![
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(-1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(0.0, -1.0, 0.0),
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.0, 0.0, -1.0),
        ];
        let t = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        TriMesh::new(p, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_problem() {
        let mut m = test_meshes::octahedron();
        assert_eq!(m.validate(), Ok(()));
        m.triangles[3][1] = 17;
        assert_eq!(
            m.validate(),
            Err(MeshError::IndexOutOfRange {
                triangle: 3,
                index: 17,
                vertex_count: 6
            })
        );
        let mut m = test_meshes::octahedron();
        m.positions[4].y = f64::NAN;
        assert!(matches!(
            m.validate(),
            Err(MeshError::NonFinite { vertex: 4, axis: 1, .. })
        ));
        let mut m = test_meshes::octahedron();
        m.colors = Some(vec![[0; 4]; 5]);
        assert!(matches!(
            m.validate(),
            Err(MeshError::AttributeLength {
                len: 5,
                expected: 6,
                ..
            })
        ));
        assert!(matches!(TriMesh::default().validate(), Err(MeshError::Empty { .. })));
    }

    #[test]
    fn retain_vertices_renumbers_and_drops_triangles() {
        let mut m = test_meshes::octahedron();
        m.uvs = Some((0..6).map(|i| [i as f64, 0.0]).collect());
        let map = m.retain_vertices(&[true, true, true, true, false, true]);
        assert_eq!(map, vec![0, 1, 2, 3, u32::MAX, 4]);
        assert_eq!(m.vertex_count(), 5);
        assert_eq!(m.triangle_count(), 4);
        assert_eq!(m.uvs.as_ref().unwrap()[4], [5.0, 0.0]);
        assert_eq!(m.validate(), Ok(()));
    }
}
