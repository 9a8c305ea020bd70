//! A range-scanner simulator: faces from the ICT model, posed, captured by a
//! z-buffer scanner from one or more viewpoints onto a regular grid, with
//! the defects of real scans (holes at depth discontinuities, noise along
//! the view ray, outlier spikes, occluders, cropping) and noisy landmarks.
//! Every case keeps its ground truth: the true position of every template
//! vertex in the scan's frame and units, and which vertices the scanner saw.
//!
//! Deterministic for a given spec (seeded generator).

mod albedo;

pub use albedo::synthetic_albedo;

use crate::mesh::TriMesh;
use crate::mesh::geometry::{NormalWeighting, vertex_normals};
use crate::model::ict::{Expression, IctModel};
use nalgebra::{Point3, Rotation3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::Serialize;

/// Things in front of the face.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Occluder {
    /// A hand-sized flattened ellipsoid over the mouth.
    Hand,
    /// Spectacle frames: rims around the eyes, bridge and temples.
    Glasses,
    /// A ball over the left eye.
    EyeSphere,
    /// A layer of hair over the forehead and scalp.
    Hair,
}

/// Length unit of a simulated scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Unit {
    Millimetres,
    Centimetres,
    Metres,
}

impl Unit {
    /// Scan units per millimetre.
    pub fn per_mm(self) -> f64 {
        match self {
            Unit::Millimetres => 1.0,
            Unit::Centimetres => 0.1,
            Unit::Metres => 0.001,
        }
    }
}

/// What to simulate. Lengths in millimetres, angles in degrees.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScanSpec {
    /// Identity weights (standard deviations of the ICT modes).
    pub identity: Vec<f64>,
    pub expression: Expression,
    pub intensity: f64,
    /// Head pose: rotations about x (pitch), y (yaw), z (roll), then a translation.
    pub rotation_deg: [f64; 3],
    pub translation_mm: [f64; 3],
    pub unit: Unit,
    /// Yaw of each scanner view around the head (0 = frontal).
    pub views_deg: Vec<f64>,
    /// Grid spacing of the scanner.
    pub resolution_mm: f64,
    /// Standard deviation of the depth noise along the view ray.
    pub noise_mm: f64,
    /// Fraction of scan points turned into spikes along the view ray.
    pub outlier_fraction: f64,
    pub occluders: Vec<Occluder>,
    /// Keep only scan points within this distance of the nose tip (a face-only crop).
    pub crop_radius_mm: Option<f64>,
    /// Standard deviation of the landmark annotation noise, per axis.
    pub landmark_noise_mm: f64,
    /// Amplitude of personal shape detail outside the model's span: smooth
    /// bumps and dents (15-35 mm wide) along the skin normal, applied to
    /// the true face, so a linear prior cannot reproduce the truth exactly.
    pub detail_mm: f64,
    /// Colour the scan with the [`synthetic_albedo`] of this person (vertex
    /// colours; points on occluders a dark grey); `None`: no colour.
    pub colour_seed: Option<u64>,
    pub seed: u64,
}

impl Default for ScanSpec {
    fn default() -> Self {
        ScanSpec {
            identity: Vec::new(),
            expression: Expression::Neutral,
            intensity: 1.0,
            rotation_deg: [0.0; 3],
            translation_mm: [0.0; 3],
            unit: Unit::Millimetres,
            views_deg: vec![0.0],
            resolution_mm: 0.8,
            noise_mm: 0.15,
            outlier_fraction: 0.0,
            occluders: Vec::new(),
            crop_radius_mm: None,
            landmark_noise_mm: 0.0,
            detail_mm: 0.0,
            colour_seed: None,
            seed: 1,
        }
    }
}

/// A reproducible identity for simulated faces: `modes` weights drawn from
/// N(0, 1), the natural spread of a PCA model's coefficients (every mode,
/// the small ones too: real people are never confined to a model's first
/// modes), from `seed`.
pub fn seeded_identity(seed: u64, modes: usize) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(seed ^ 0x1D3A_7E57_F00D_5EED);
    let normal = Normal::new(0.0, 1.0).expect("unit normal");
    (0..modes).map(|_| normal.sample(&mut rng)).collect()
}

/// A simulated scan and its ground truth.
pub struct SimulatedScan {
    /// The scan, in `spec.unit`.
    pub scan: TriMesh,
    /// The 68 landmarks as an annotator would give them (noisy), in `spec.unit`.
    pub landmarks: Vec<Point3<f64>>,
    /// True position of every template vertex, in the scan's frame and units.
    pub truth: Vec<Point3<f64>>,
    /// Template vertices the scanner saw (not occluded, not cropped, facing a view).
    pub visible: Vec<bool>,
    /// Inter-ocular distance of the true face, in `spec.unit`.
    pub iod: f64,
    /// The true colour of every template vertex (RGB in [0, 1]) when
    /// `spec.colour_seed` is set.
    pub colours: Option<Vec<[f64; 3]>>,
    pub spec: ScanSpec,
}

/// A surface to rasterise; `face` marks the subject's skin.
struct Surface {
    mesh: TriMesh,
    face: bool,
}

fn ellipsoid(center: Point3<f64>, axes: [Vector3<f64>; 3], stacks: usize, slices: usize) -> TriMesh {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for i in 0..=stacks {
        let th = std::f64::consts::PI * i as f64 / stacks as f64;
        for j in 0..slices {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / slices as f64;
            let (x, y, z) = (th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            p.push(center + axes[0] * x + axes[1] * y + axes[2] * z);
        }
    }
    let id = |i: usize, j: usize| (i * slices + j % slices) as u32;
    for i in 0..stacks {
        for j in 0..slices {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(p, t)
}

fn tube(a: Point3<f64>, b: Point3<f64>, radius: f64) -> TriMesh {
    let d = b - a;
    let u = d.cross(&Vector3::new(0.3, 1.0, 0.1)).normalize() * radius;
    let v = d.cross(&u).normalize() * radius;
    ellipsoid(a + d * 0.5, [u, v, d * 0.5], 6, 8)
}

fn torus(center: Point3<f64>, axis_u: Vector3<f64>, axis_v: Vector3<f64>, ring: [f64; 2], r: f64) -> TriMesh {
    let n = axis_u.cross(&axis_v).normalize();
    let (seg, tube_seg) = (32, 6);
    let mut p = Vec::new();
    let mut t = Vec::new();
    for i in 0..seg {
        let a = 2.0 * std::f64::consts::PI * i as f64 / seg as f64;
        let c = center + axis_u * (a.cos() * ring[0]) + axis_v * (a.sin() * ring[1]);
        let radial = (c - center).normalize();
        for j in 0..tube_seg {
            let b = 2.0 * std::f64::consts::PI * j as f64 / tube_seg as f64;
            p.push(c + (radial * b.cos() + n * b.sin()) * r);
        }
    }
    let id = |i: usize, j: usize| ((i % seg) * tube_seg + j % tube_seg) as u32;
    for i in 0..seg {
        for j in 0..tube_seg {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(p, t)
}

fn centroid(points: &[Point3<f64>], ids: &[u32], range: std::ops::Range<usize>) -> Point3<f64> {
    let n = range.len() as f64;
    Point3::from(
        ids[range]
            .iter()
            .map(|&v| points[v as usize].coords)
            .sum::<Vector3<f64>>()
            / n,
    )
}

/// Builds the occluder meshes around a posed face (mm); `up`, `right` and
/// `forward` are the head's axes.
fn occluder_meshes(o: Occluder, face: &TriMesh, lm: &[u32], axes: &Rotation3<f64>, rng: &mut StdRng) -> Vec<TriMesh> {
    let p = &face.positions;
    let (right, up, fwd) = (axes * Vector3::x(), axes * Vector3::y(), axes * Vector3::z());
    let left_eye = centroid(p, lm, crate::face::LEFT_EYE);
    let right_eye = centroid(p, lm, crate::face::RIGHT_EYE);
    match o {
        Occluder::Hand => {
            let mouth = centroid(p, lm, crate::face::OUTER_LIPS.start..crate::face::INNER_LIPS.end);
            vec![ellipsoid(
                mouth + fwd * 22.0 - up * 8.0,
                [right * 50.0, up * 38.0, fwd * 14.0],
                16,
                24,
            )]
        }
        Occluder::EyeSphere => vec![ellipsoid(
            left_eye + fwd * 26.0,
            [right * 21.0, up * 21.0, fwd * 21.0],
            16,
            24,
        )],
        Occluder::Glasses => {
            let mut v = Vec::new();
            for eye in [left_eye, right_eye] {
                v.push(torus(eye + fwd * 14.0, right, up, [24.0, 18.0], 2.2));
            }
            let l = left_eye + fwd * 14.0 - right * 24.0;
            let r = right_eye + fwd * 14.0 + right * 24.0;
            v.push(tube(l, r, 1.8));
            let ear_l = left_eye - right * 62.0 - fwd * 70.0;
            let ear_r = right_eye + right * 62.0 - fwd * 70.0;
            let temple_l = left_eye + fwd * 14.0 - right * 47.0;
            let temple_r = right_eye + fwd * 14.0 + right * 47.0;
            v.push(tube(temple_l, ear_l, 1.8));
            v.push(tube(temple_r, ear_r, 1.8));
            v
        }
        Occluder::Hair => {
            // The skin above the brows, lifted along its normals by 5-12 mm.
            let brow = centroid(p, lm, crate::face::BROWS);
            let normals = vertex_normals(face, NormalWeighting::Angle);
            let lift: Vec<f64> = (0..p.len()).map(|_| rng.random_range(5.0..12.0)).collect();
            let keep: Vec<bool> = p.iter().map(|q| (q - brow).dot(&up) > 18.0).collect();
            let mut hair = face.clone();
            for (i, q) in hair.positions.iter_mut().enumerate() {
                *q += normals[i] * lift[i];
            }
            hair.retain_vertices(&keep);
            vec![hair]
        }
    }
}

/// Displaces `face` (mm) along its normals by a sum of Gaussian bumps of
/// random sign and width centred on random vertices: about one bump per
/// 15 cm² of skin, each of amplitude up to `amplitude`.
fn add_detail(face: &mut TriMesh, amplitude: f64, rng: &mut StdRng) {
    let normals = vertex_normals(face, NormalWeighting::Angle);
    let area: f64 = (0..face.triangle_count())
        .map(|t| {
            let [a, b, c] = face.triangle_points(t);
            0.5 * (b - a).cross(&(c - a)).norm()
        })
        .sum();
    let count = ((area / 1500.0).round() as usize).max(1);
    let n = face.vertex_count();
    let bumps: Vec<(Point3<f64>, f64, f64)> = (0..count)
        .map(|_| {
            let centre = face.positions[rng.random_range(0..n)];
            let width = rng.random_range(7.5..17.5);
            let height = amplitude * rng.random_range(-1.0..1.0);
            (centre, width, height)
        })
        .collect();
    let offsets: Vec<f64> = face
        .positions
        .iter()
        .map(|p| {
            bumps
                .iter()
                .map(|(c, w, h)| h * (-(p - c).norm_squared() / (2.0 * w * w)).exp())
                .sum()
        })
        .collect();
    for ((p, nrm), d) in face.positions.iter_mut().zip(&normals).zip(offsets) {
        *p += nrm * d;
    }
}

/// A face in the model's topology, in millimetres, with its labels.
pub struct SyntheticFace {
    pub identity: usize,
    pub expression: Expression,
    pub positions: Vec<Point3<f64>>,
}

/// A training set of the kind the paper's model learns from: `identities`
/// people (ICT identity weights ~ N(0, 1) on all modes), each with personal
/// shape detail of amplitude `detail_mm` outside the model's span, in every
/// expression of `expressions`, each of its blendshapes at an intensity
/// drawn from [0.6, 1] and the other blendshapes at up to 0.15, in mm.
/// Neutral faces come first for each identity. Deterministic for a seed.
pub fn face_set(
    model: &IctModel,
    identities: std::ops::Range<usize>,
    expressions: &[Expression],
    detail_mm: f64,
    seed: u64,
) -> Vec<SyntheticFace> {
    let mut faces = Vec::new();
    for person in identities {
        let mut rng = StdRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(person as u64));
        let normal = Normal::new(0.0, 1.0).expect("unit normal");
        let alpha: Vec<f64> = (0..model.identity.len()).map(|_| normal.sample(&mut rng)).collect();
        let base: Vec<Point3<f64>> = model
            .face(&alpha, &[])
            .into_iter()
            .map(|p| Point3::from(p.coords * 10.0))
            .collect();
        let mut neutral = TriMesh::new(base, model.neutral.triangles.clone());
        if detail_mm > 0.0 {
            add_detail(&mut neutral, detail_mm, &mut rng);
        }
        for &e in expressions {
            // Each blendshape of the expression at its own intensity, and the
            // other blendshapes slightly active: no two people make an
            // expression the same way.
            let weights: Vec<f64> = model
                .expression_weights(e, 1.0)
                .into_iter()
                .map(|w| match (w != 0.0, e == Expression::Neutral) {
                    (_, true) => 0.0,
                    (true, false) => w * rng.random_range(0.6..1.0),
                    (false, false) => rng.random_range(0.0..0.15),
                })
                .collect();
            let offsets = model.face(&[], &weights);
            let positions = neutral
                .positions
                .iter()
                .zip(offsets.iter().zip(&model.neutral.positions))
                .map(|(p, (q, m))| p + (q - m) * 10.0)
                .collect();
            faces.push(SyntheticFace {
                identity: person,
                expression: e,
                positions,
            });
        }
    }
    faces
}

/// One view's depth image: per pixel the nearest depth and whether it is skin.
struct DepthImage {
    width: usize,
    height: usize,
    origin: [f64; 2],
    res: f64,
    depth: Vec<f64>,
    skin: Vec<bool>,
}

impl DepthImage {
    fn rasterise(surfaces: &[Surface], to_camera: &Rotation3<f64>, res: f64) -> DepthImage {
        let cam: Vec<Vec<Point3<f64>>> = surfaces
            .iter()
            .map(|s| s.mesh.positions.iter().map(|p| to_camera * p).collect())
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in &cam {
            for p in c {
                lo = [lo[0].min(p.x), lo[1].min(p.y)];
                hi = [hi[0].max(p.x), hi[1].max(p.y)];
            }
        }
        let width = ((hi[0] - lo[0]) / res).ceil() as usize + 2;
        let height = ((hi[1] - lo[1]) / res).ceil() as usize + 2;
        let mut img = DepthImage {
            width,
            height,
            origin: lo,
            res,
            depth: vec![f64::NEG_INFINITY; width * height],
            skin: vec![false; width * height],
        };
        for (s, c) in surfaces.iter().zip(&cam) {
            for t in &s.mesh.triangles {
                let [a, b, d] = t.map(|i| c[i as usize]);
                let (x0, x1) = (a.x.min(b.x).min(d.x), a.x.max(b.x).max(d.x));
                let (y0, y1) = (a.y.min(b.y).min(d.y), a.y.max(b.y).max(d.y));
                let (i0, i1) = (
                    ((x0 - lo[0]) / res).ceil() as isize,
                    ((x1 - lo[0]) / res).floor() as isize,
                );
                let (j0, j1) = (
                    ((y0 - lo[1]) / res).ceil() as isize,
                    ((y1 - lo[1]) / res).floor() as isize,
                );
                // Counter-clockwise seen from the camera (+z) faces it; back faces are culled,
                // so the open template shows holes, not its inside, at the eyes and mouth.
                let area = (b.x - a.x) * (d.y - a.y) - (d.x - a.x) * (b.y - a.y);
                if area < 1e-12 {
                    continue;
                }
                for j in j0.max(0)..=j1.min(height as isize - 1) {
                    for i in i0.max(0)..=i1.min(width as isize - 1) {
                        let (x, y) = (lo[0] + i as f64 * res, lo[1] + j as f64 * res);
                        let w1 = ((x - a.x) * (d.y - a.y) - (d.x - a.x) * (y - a.y)) / area;
                        let w2 = ((b.x - a.x) * (y - a.y) - (x - a.x) * (b.y - a.y)) / area;
                        let w0 = 1.0 - w1 - w2;
                        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                            continue;
                        }
                        let z = w0 * a.z + w1 * b.z + w2 * d.z;
                        let k = j as usize * width + i as usize;
                        if z > img.depth[k] {
                            img.depth[k] = z;
                            img.skin[k] = s.face;
                        }
                    }
                }
            }
        }
        img
    }

    fn pixel(&self, p: &Point3<f64>) -> Option<usize> {
        let i = ((p.x - self.origin[0]) / self.res).round();
        let j = ((p.y - self.origin[1]) / self.res).round();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.width && (j as usize) < self.height)
            .then(|| j as usize * self.width + i as usize)
    }
}

/// Simulates one scan.
pub fn simulate(model: &IctModel, spec: &ScanSpec) -> SimulatedScan {
    let mut rng = StdRng::seed_from_u64(spec.seed);
    let weights = model.expression_weights(spec.expression, spec.intensity);
    let [rx, ry, rz] = spec.rotation_deg.map(f64::to_radians);
    let pose = Rotation3::from_euler_angles(rx, ry, rz);
    let shift = Vector3::from(spec.translation_mm);
    // The face in millimetres, posed.
    let face_pts: Vec<Point3<f64>> = model
        .face(&spec.identity, &weights)
        .iter()
        .map(|p| pose * Point3::from(p.coords * 10.0) + shift)
        .collect();
    let mut face = TriMesh::new(face_pts, model.neutral.triangles.clone());
    if spec.detail_mm > 0.0 {
        add_detail(&mut face, spec.detail_mm, &mut rng);
    }
    let face_pts = face.positions.clone();
    let mut surfaces = vec![Surface {
        mesh: face.clone(),
        face: true,
    }];
    for &o in &spec.occluders {
        for mesh in occluder_meshes(o, &face, &model.landmarks, &pose, &mut rng) {
            surfaces.push(Surface { mesh, face: false });
        }
    }
    let noise = Normal::new(0.0, spec.noise_mm.max(0.0)).expect("finite noise");
    let mut scan = TriMesh::default();
    let mut visible = vec![false; face_pts.len()];
    let face_normals = vertex_normals(&face, NormalWeighting::Angle);
    for &yaw in &spec.views_deg {
        // The scanner looks along -z of its frame; a view at yaw φ sees the head turned by -φ.
        let to_camera = Rotation3::from_euler_angles(0.0, (-yaw).to_radians(), 0.0) * pose.inverse();
        let img = DepthImage::rasterise(&surfaces, &to_camera, spec.resolution_mm);
        // Skin vertices this view sees.
        for (v, p) in face_pts.iter().enumerate() {
            let c = to_camera * p;
            let facing = (to_camera * face_normals[v]).z > 0.1;
            if let Some(k) = img.pixel(&c) {
                if facing && img.skin[k] && (img.depth[k] - c.z).abs() < 1.5 + 2.0 * spec.resolution_mm {
                    visible[v] = true;
                }
            }
        }
        // Grid vertices and triangles; no triangle across a depth jump.
        let base = scan.positions.len() as u32;
        let mut id = vec![u32::MAX; img.width * img.height];
        let from_camera = to_camera.inverse();
        for j in 0..img.height {
            for i in 0..img.width {
                let k = j * img.width + i;
                if img.depth[k].is_finite() {
                    id[k] = scan.positions.len() as u32;
                    let z = img.depth[k] + noise.sample(&mut rng);
                    let c = Point3::new(
                        img.origin[0] + i as f64 * img.res,
                        img.origin[1] + j as f64 * img.res,
                        z,
                    );
                    scan.positions.push(from_camera * c);
                }
            }
        }
        let jump = 3.0 * spec.resolution_mm + 1.0;
        for j in 0..img.height - 1 {
            for i in 0..img.width - 1 {
                let k = [
                    j * img.width + i,
                    j * img.width + i + 1,
                    (j + 1) * img.width + i + 1,
                    (j + 1) * img.width + i,
                ];
                for tri in [[k[0], k[1], k[2]], [k[0], k[2], k[3]]] {
                    if tri.iter().all(|&q| id[q] != u32::MAX) {
                        let d = tri.map(|q| img.depth[q]);
                        let spread = d.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                            - d.iter().cloned().fold(f64::INFINITY, f64::min);
                        if spread < jump {
                            scan.triangles.push(tri.map(|q| id[q]));
                        }
                    }
                }
            }
        }
        // Spikes along this view's rays.
        let view_dir = from_camera * Vector3::z();
        for v in base as usize..scan.positions.len() {
            if rng.random::<f64>() < spec.outlier_fraction {
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                scan.positions[v] += view_dir * (sign * rng.random_range(4.0..25.0));
            }
        }
    }
    if let Some(r) = spec.crop_radius_mm {
        let nose = face_pts[model.landmarks[30] as usize];
        let keep: Vec<bool> = scan.positions.iter().map(|p| (p - nose).norm() <= r).collect();
        scan.retain_vertices(&keep);
        for (v, p) in face_pts.iter().enumerate() {
            visible[v] &= (p - nose).norm() <= r - 2.0 * spec.resolution_mm;
        }
    }
    // Drop the vertices no triangle kept (isolated grid samples).
    let _ = crate::mesh::repair::repair(
        &mut scan,
        &crate::mesh::repair::RepairOptions {
            remove_degenerate: false,
            remove_duplicates: false,
            split_non_manifold: false,
            ..Default::default()
        },
    );
    // Seen means measured: the true point lies on the scan surface (within
    // the depth noise), not merely in front of a hole's rim.
    if let Ok(index) = crate::spatial::SurfaceIndex::new(&scan) {
        let tol = 0.5 + 3.0 * spec.noise_mm;
        let hits = index.closest_points(&face_pts, tol);
        for (v, h) in hits.iter().enumerate() {
            visible[v] &= h.is_some();
        }
    }
    let colours = spec.colour_seed.map(|s| synthetic_albedo(model, s));
    if let Some(albedo) = &colours {
        scan.colors = Some(colour_scan(&scan, &face, albedo, 1.5 + 3.0 * spec.noise_mm));
    }
    let lm_noise = Normal::new(0.0, spec.landmark_noise_mm.max(0.0)).expect("finite noise");
    let landmarks: Vec<Point3<f64>> = model
        .landmarks
        .iter()
        .map(|&v| {
            face_pts[v as usize]
                + Vector3::new(
                    lm_noise.sample(&mut rng),
                    lm_noise.sample(&mut rng),
                    lm_noise.sample(&mut rng),
                )
        })
        .collect();
    let k = spec.unit.per_mm();
    let scale = |p: &Point3<f64>| Point3::from(p.coords * k);
    scan.positions.iter_mut().for_each(|p| *p = scale(p));
    let truth_lm: Vec<Point3<f64>> = model.landmarks.iter().map(|&v| face_pts[v as usize]).collect();
    SimulatedScan {
        iod: crate::face::inter_ocular_distance(&truth_lm) * k,
        scan,
        landmarks: landmarks.iter().map(scale).collect(),
        truth: face_pts.iter().map(scale).collect(),
        visible,
        colours,
        spec: spec.clone(),
    }
}

/// Each scan point's colour: the albedo at its closest point on the true
/// face when within `tolerance` (mm), else (occluders, spikes) a dark grey.
fn colour_scan(scan: &TriMesh, face: &TriMesh, albedo: &[[f64; 3]], tolerance: f64) -> Vec<crate::mesh::Rgba> {
    const OTHER: [f64; 3] = [0.22, 0.22, 0.25];
    let Ok(index) = crate::spatial::SurfaceIndex::new(face) else {
        return vec![crate::mesh::rgba_from_unit(OTHER); scan.vertex_count()];
    };
    index
        .closest_points(&scan.positions, tolerance)
        .iter()
        .map(|hit| {
            let rgb = match hit {
                Some(h) => {
                    let t = face.triangles[h.triangle as usize];
                    [0, 1, 2].map(|c| (0..3).map(|k| h.barycentric[k] * albedo[t[k] as usize][c]).sum())
                }
                None => OTHER,
            };
            crate::mesh::rgba_from_unit(rgb)
        })
        .collect()
}
