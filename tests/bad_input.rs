//! The bad-input table: every input that a scanner, an annotator or a caller
//! can produce gets a documented status and a message naming the problem,
//! the library state stays valid and no output file is left half-written.
//! One test per row; the README's reliability section lists them.

mod common;

use common::{prior, template};

use morphface::ffi::mesh::{mf_mesh, mf_mesh_create, mf_mesh_destroy, mf_mesh_get_counts, mf_mesh_set_vertices};
use morphface::ffi::status::*;
use morphface::ffi::views::{MF_INDEX_INT32, MF_INDEX_UINT32, MF_SCALAR_FLOAT64, mf_indices_view, mf_points_view};
use morphface::io::{self, IoError, WriteOptions};
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use morphface::mesh::repair::{RepairOptions, repair};
use morphface::mesh::topology::{Edges, inconsistently_oriented_edges};
use morphface::mesh::{MeshError, TriMesh};
use morphface::model::fit::{FitOptions, fit_mesh};
use morphface::model::ict::IctModel;
use morphface::model::morphable::{ModelError, MorphableModel};
use morphface::register::{
    RegisterError, Registration, RegistrationInput, RegistrationOptions, ScanLandmarks, Schedule,
};
use morphface::rigid::RigidError;
use morphface::synth::{ScanSpec, SimulatedScan, Unit, simulate};
use nalgebra::{Point3, Vector3};
use std::ffi::CStr;
use std::path::Path;
use std::sync::OnceLock;

// ---------------------------------------------------------------- fixtures

fn ict() -> &'static IctModel {
    static ICT: OnceLock<IctModel> = OnceLock::new();
    ICT.get_or_init(common::ict_model)
}

fn model() -> &'static MorphableModel {
    static M: OnceLock<MorphableModel> = OnceLock::new();
    M.get_or_init(|| MorphableModel::from_ict(ict(), 0.5).unwrap())
}

/// A small one-view scan (1.5 mm grid) with known truth, in `unit`.
fn scan_in(unit: Unit) -> SimulatedScan {
    simulate(
        ict(),
        &ScanSpec {
            identity: morphface::synth::seeded_identity(7, 100),
            resolution_mm: 1.5,
            rotation_deg: [4.0, -6.0, 2.0],
            translation_mm: [10.0, -20.0, 400.0],
            unit,
            detail_mm: 1.0,
            seed: 7,
            ..Default::default()
        },
    )
}

fn scan() -> &'static SimulatedScan {
    static S: OnceLock<SimulatedScan> = OnceLock::new();
    S.get_or_init(|| scan_in(Unit::Millimetres))
}

fn register(scan: &TriMesh, landmarks: &[Point3<f64>]) -> Result<Registration, RegisterError> {
    register_with(scan, landmarks, &RegistrationOptions::default())
}

/// The built-in template and prior onto `scan` with `options`.
fn register_with(
    scan: &TriMesh,
    landmarks: &[Point3<f64>],
    options: &RegistrationOptions,
) -> Result<Registration, RegisterError> {
    let input = RegistrationInput::new(template(), scan, ScanLandmarks::Given(landmarks))
        .with_prior(Some(prior()))
        .with_options(options.clone());
    morphface::register::register(input)
}

/// Mean error over the template vertices the scanner saw, in the scan's units.
fn visible_error(r: &Registration, s: &SimulatedScan) -> f64 {
    let idx: Vec<usize> = (0..s.truth.len()).filter(|&i| s.visible[i]).collect();
    idx.iter()
        .map(|&i| (r.mesh.positions[i] - s.truth[i]).norm())
        .sum::<f64>()
        / idx.len() as f64
}

fn all_finite(points: &[Point3<f64>]) -> bool {
    points.iter().all(|p| p.iter().all(|x| x.is_finite()))
}

fn reference_error() -> f64 {
    static E: OnceLock<f64> = OnceLock::new();
    *E.get_or_init(|| visible_error(&register(&scan().scan, &scan().landmarks).unwrap(), scan()))
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(mf_last_error_message()) }
        .to_string_lossy()
        .into_owned()
}

fn points_view(p: &[[f64; 3]]) -> mf_points_view {
    mf_points_view {
        data: p.as_ptr().cast(),
        count: p.len(),
        point_stride: 24,
        coord_stride: 8,
        scalar_type: MF_SCALAR_FLOAT64,
    }
}

fn indices_view(t: &[[u32; 3]]) -> mf_indices_view {
    mf_indices_view {
        data: t.as_ptr().cast(),
        count: t.len(),
        triangle_stride: 12,
        index_stride: 4,
        index_type: MF_INDEX_UINT32,
    }
}

/// Calls `mf_mesh_create`; on failure returns the status and message and
/// checks that `out` was left untouched.
fn create(p: mf_points_view, t: mf_indices_view) -> Result<*mut mf_mesh, (mf_status, String)> {
    let mut out: *mut mf_mesh = std::ptr::null_mut();
    let status = unsafe { mf_mesh_create(p, t, &mut out) };
    if status == MF_OK {
        Ok(out)
    } else {
        assert!(out.is_null(), "a refused call wrote its output handle");
        Err((status, last_error()))
    }
}

const TRIANGLE: [[f64; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

// ---------------------------------------------------------------- meshes

#[test]
fn empty_mesh() {
    let empty = TriMesh::new(vec![], vec![]);
    assert!(matches!(empty.validate(), Err(MeshError::Empty { .. })));
    let (status, message) = create(points_view(&[]), indices_view(&[])).unwrap_err();
    assert_eq!(status, MF_ERROR_INVALID_MESH);
    assert!(message.contains("empty"), "{message}");
    // A file with no elements reads as an error naming the file, not an empty mesh.
    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("empty.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
    )
    .unwrap();
    let e = io::read_mesh(&ply).unwrap_err().to_string();
    assert!(e.contains("empty.ply") && e.contains("empty"), "{e}");
    let e = register(&empty, &scan().landmarks).err().unwrap();
    assert!(matches!(e, RegisterError::Scan(MeshError::Empty { .. })), "{e}");
}

#[test]
fn one_triangle() {
    // Valid: every operation answers, the Laplacian is the triangle's.
    let mesh = TriMesh::new(TRIANGLE.iter().map(|p| Point3::from(*p)).collect(), vec![[0, 1, 2]]);
    mesh.validate().unwrap();
    let l = laplacian(&mesh, LaplacianKind::Cotangent).unwrap();
    for r in 0..3 {
        let sum: f64 = (0..3).filter_map(|c| l.get(r, c)).sum();
        assert!(sum.abs() < 1e-12);
    }
    // As a scan: the registration covers only what the triangle spans and says so.
    let s = scan();
    let tri = TriMesh::new(vec![s.landmarks[30], s.landmarks[36], s.landmarks[45]], vec![[0, 1, 2]]);
    let r = register(&tri, &s.landmarks).unwrap();
    let corresponded = r.corresponded.iter().filter(|c| **c).count();
    assert!(corresponded < r.mesh.vertex_count() / 5, "{corresponded}");
    assert_eq!(r.metrics.corresponded, corresponded);
    assert!(all_finite(&r.mesh.positions));
}

#[test]
fn nan_and_inf_coordinates() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut p = TRIANGLE;
        p[2][1] = bad;
        let (status, message) = create(points_view(&p), indices_view(&[[0, 1, 2]])).unwrap_err();
        assert_eq!(status, MF_ERROR_INVALID_MESH);
        assert!(message.contains("vertex 2"), "{message}");
    }
    // Files may hold NaN (scanners write it for missing samples): they are
    // read as they are, and every operation that needs finite vertices names the vertex.
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("nan.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n").unwrap();
    let m = io::read_mesh(&obj).unwrap();
    let e = m.validate().unwrap_err().to_string();
    assert!(e.contains("vertex 2") && e.contains("repair"), "{e}");
    // Setting NaN vertices on a valid handle is refused and leaves it as it was.
    let h = create(points_view(&TRIANGLE), indices_view(&[[0, 1, 2]])).unwrap();
    let mut p = TRIANGLE;
    p[0][0] = f64::NAN;
    assert_eq!(
        unsafe { mf_mesh_set_vertices(h, points_view(&p)) },
        MF_ERROR_INVALID_MESH
    );
    let mut back = [[0.0f64; 3]; 3];
    let buf = morphface::ffi::views::mf_points_buffer {
        data: back.as_mut_ptr().cast(),
        count: 3,
        point_stride: 24,
        coord_stride: 8,
        scalar_type: MF_SCALAR_FLOAT64,
    };
    assert_eq!(unsafe { morphface::ffi::mesh::mf_mesh_get_vertices(h, buf) }, MF_OK);
    assert_eq!(back, TRIANGLE);
    unsafe { mf_mesh_destroy(h) };
    // Repair drops non-finite vertices with their triangles and counts them.
    let mut m = TriMesh::new(
        vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
            Point3::new(f64::NAN, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [1, 3, 2]],
    );
    let report = repair(&mut m, &RepairOptions::default()).unwrap();
    assert_eq!(report.non_finite_vertices_removed, 1);
    assert_eq!(m.triangle_count(), 1);
    m.validate().unwrap();
    // A scan with a few NaN points is registered as without them (they reach nothing).
    let s = scan();
    let mut noisy = s.scan.clone();
    for i in (0..noisy.vertex_count()).step_by(997) {
        noisy.positions[i].x = f64::NAN;
    }
    let e = register(&noisy, &s.landmarks).err().unwrap();
    assert!(matches!(e, RegisterError::Scan(MeshError::NonFinite { .. })), "{e}");
    repair(&mut noisy, &RepairOptions::default()).unwrap();
    let r = register(&noisy, &s.landmarks).unwrap();
    assert!(visible_error(&r, s) < 1.2 * reference_error() + 0.05);
}

#[test]
fn indices_out_of_range() {
    let (status, message) = create(points_view(&TRIANGLE), indices_view(&[[0, 1, 3]])).unwrap_err();
    assert_eq!(status, MF_ERROR_INVALID_MESH);
    assert!(message.contains('3') && message.contains("triangle 0"), "{message}");
    let m = TriMesh::new(TRIANGLE.iter().map(|p| Point3::from(*p)).collect(), vec![[0, 1, 7]]);
    assert!(matches!(m.validate(), Err(MeshError::IndexOutOfRange { .. })));
    for (name, text) in [
        ("far.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"),
        ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"),
        ("far.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = io::read_mesh(&path).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn negative_and_huge_counts() {
    // Negative signed indices.
    let t: [[i32; 3]; 1] = [[0, -1, 2]];
    let view = mf_indices_view {
        data: t.as_ptr().cast(),
        count: 1,
        triangle_stride: 12,
        index_stride: 4,
        index_type: MF_INDEX_INT32,
    };
    let (status, message) = create(points_view(&TRIANGLE), view).unwrap_err();
    assert_eq!(status, MF_ERROR_INVALID_MESH);
    assert!(message.contains("-1"), "{message}");
    // Counts whose byte size overflows.
    for count in [usize::MAX, usize::MAX / 8, 1 << 62] {
        let mut p = points_view(&TRIANGLE);
        p.count = count;
        let (status, message) = create(p, indices_view(&[[0, 1, 2]])).unwrap_err();
        assert_eq!(status, MF_ERROR_INVALID_ARGUMENT, "{message}");
        let mut t = indices_view(&[[0, 1, 2]]);
        t.count = count;
        let (status, _) = create(points_view(&TRIANGLE), t).unwrap_err();
        assert_eq!(status, MF_ERROR_INVALID_ARGUMENT);
    }
    // Files announcing absurd or negative counts fail fast, without allocating them.
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        (
            "huge.ply",
            "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        ),
        (
            "negative.ply",
            "ply\nformat ascii 1.0\nelement vertex -3\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        ),
        ("huge.off", "OFF\n4000000000 4000000000 0\n0 0 0\n"),
        ("negative.off", "OFF\n-3 1 0\n"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = io::read_mesh(&path).unwrap_err();
        let text = e.to_string();
        assert!(text.contains(name), "{text}");
        assert!(
            matches!(e.root(), IoError::Truncated { .. } | IoError::Malformed { .. }),
            "{name}: {text}"
        );
    }
    // A binary STL whose triangle count exceeds the file.
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&u32::MAX.to_le_bytes());
    let path = dir.path().join("huge.stl");
    std::fs::write(&path, &stl).unwrap();
    assert!(io::read_mesh(&path).is_err());
}

#[test]
fn zero_and_overlapping_strides() {
    for (point_stride, coord_stride) in [(0, 8), (24, 0), (8, 8), (16, 8), (24, 4)] {
        let mut p = points_view(&TRIANGLE);
        p.point_stride = point_stride;
        p.coord_stride = coord_stride;
        let (status, message) = create(p, indices_view(&[[0, 1, 2]])).unwrap_err();
        assert_eq!(status, MF_ERROR_INVALID_ARGUMENT, "{point_stride}/{coord_stride}");
        assert!(message.contains("stride"), "{message}");
    }
    let mut t = indices_view(&[[0, 1, 2]]);
    t.index_stride = 0;
    let (status, message) = create(points_view(&TRIANGLE), t).unwrap_err();
    assert_eq!(status, MF_ERROR_INVALID_ARGUMENT);
    assert!(message.contains("stride"), "{message}");
}

#[test]
fn degenerate_and_duplicate_triangles() {
    let mut p: Vec<Point3<f64>> = TRIANGLE.iter().map(|p| Point3::from(*p)).collect();
    p.push(Point3::new(2.0, 0.0, 0.0)); // collinear with 0 and 1
    let m = TriMesh::new(p, vec![[0, 1, 2], [0, 1, 3], [0, 1, 2], [2, 1, 0], [1, 1, 2]]);
    // Cotangent weights need proper triangles: the error names the first bad one.
    match laplacian(&m, LaplacianKind::Cotangent) {
        Err(MeshError::DegenerateTriangle { triangle }) => assert!(triangle == 1 || triangle == 4),
        other => panic!("{other:?}"),
    }
    let h = create(
        points_view(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]]),
        indices_view(&m.triangles),
    )
    .unwrap();
    let mut rows = 0usize;
    let mut nnz = 0usize;
    let status = unsafe {
        morphface::ffi::mesh::mf_mesh_laplacian(
            h,
            MF_LAPLACIAN_COTANGENT_FOR_TEST,
            std::ptr::null_mut(),
            0,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            &mut rows,
            &mut nnz,
        )
    };
    assert_eq!(status, MF_ERROR_DEGENERATE, "{}", last_error());
    assert!(last_error().contains("triangle"), "{}", last_error());
    unsafe { mf_mesh_destroy(h) };
    let mut r = m.clone();
    let report = repair(&mut r, &RepairOptions::default()).unwrap();
    assert_eq!(report.degenerate_triangles_removed, 2);
    assert_eq!(report.duplicate_triangles_removed, 2);
    assert_eq!(r.triangle_count(), 1);
    laplacian(&r, LaplacianKind::Cotangent).unwrap();
    // A scan with degenerate and duplicate triangles registers as the clean one.
    let s = scan();
    let mut dirty = s.scan.clone();
    let extra: Vec<[u32; 3]> = dirty.triangles.iter().step_by(50).copied().collect();
    dirty.triangles.extend(extra);
    for t in (0..dirty.triangle_count()).step_by(301) {
        let a = dirty.triangles[t][0];
        dirty.triangles[t][1] = a;
    }
    let r = register(&dirty, &s.landmarks).unwrap();
    assert!(visible_error(&r, s) < 1.2 * reference_error() + 0.05);
}

const MF_LAPLACIAN_COTANGENT_FOR_TEST: i32 = morphface::ffi::mesh::MF_LAPLACIAN_COTANGENT;

#[test]
fn non_manifold_edges() {
    // Three triangles on one edge.
    let p = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.5, 1.0, 0.0),
        Point3::new(0.5, -1.0, 0.0),
        Point3::new(0.5, 0.0, 1.0),
    ];
    let m = TriMesh::new(p, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
    assert_eq!(Edges::new(&m).non_manifold_edges().len(), 1);
    let mut r = m.clone();
    let report = repair(&mut r, &RepairOptions::default()).unwrap();
    assert_eq!(report.non_manifold_edges, 1);
    assert!(report.triangles_detached >= 1);
    assert!(Edges::new(&r).non_manifold_edges().is_empty());
    // The real FLAME scan has 11; it registers with a small surface error.
    let data = common::bundled_data_dir().join("scans/flame-demo");
    let mesh = io::read_mesh(data.join("scan.ply")).unwrap();
    assert_eq!(Edges::new(&mesh).non_manifold_edges().len(), 11);
    // Its 51 landmarks are iBUG 17-67 (no jaw line).
    let mut landmarks = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); 17];
    landmarks.extend(
        io::landmarks::read_landmarks(data.join("scan_landmarks_ibug51.txt"))
            .unwrap()
            .points,
    );
    assert_eq!(landmarks.len(), 68);
    let mut repaired = mesh.clone();
    repair(&mut repaired, &RepairOptions::default()).unwrap();
    for (name, scan) in [("as read", &mesh), ("repaired", &repaired)] {
        let r = register(scan, &landmarks).unwrap();
        println!(
            "FLAME scan {name}: {:.2} % IOD point-to-surface",
            r.metrics.point_to_surface_percent_iod
        );
        assert!(r.metrics.point_to_surface_percent_iod < 1.5, "{:?}", r.metrics);
    }
}

#[test]
fn isolated_vertices() {
    let s = scan();
    let mut m = s.scan.clone();
    let n = m.vertex_count() as u32;
    // Far-away unreferenced points (a scanner's stray returns) are ignored.
    m.positions
        .extend((0..500).map(|i| Point3::new(1e4 + i as f64, -1e4, 3e4)));
    let r = register(&m, &s.landmarks).unwrap();
    assert!(visible_error(&r, s) < 1.05 * reference_error() + 0.02);
    let mut clean = s.scan.clone();
    let already = repair(&mut clean, &RepairOptions::default()).unwrap();
    let mut fixed = m.clone();
    let report = repair(&mut fixed, &RepairOptions::default()).unwrap();
    assert_eq!(
        report.unreferenced_vertices_removed,
        500 + already.unreferenced_vertices_removed
    );
    assert_eq!(fixed.positions, clean.positions);
    assert!(m.vertex_count() as u32 == n + 500);
}

#[test]
fn flipped_components() {
    let s = scan();
    // Half the scan wound the other way (merged views), then the whole scan (an inverted export).
    let mut half = s.scan.clone();
    let cx = half.positions.iter().map(|p| p.x).sum::<f64>() / half.vertex_count() as f64;
    for t in half.triangles.iter_mut() {
        if half.positions[t[0] as usize].x > cx {
            t.swap(1, 2);
        }
    }
    assert!(!inconsistently_oriented_edges(&half, &Edges::new(&half)).is_empty());
    let mut all = s.scan.clone();
    all.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    for (name, mesh) in [("half", &half), ("all", &all)] {
        let r = register(mesh, &s.landmarks).unwrap();
        let e = visible_error(&r, s);
        println!(
            "{name} flipped: {e:.3} mm ({} triangles reoriented; as scanned {:.3} mm)",
            r.scan_triangles_reoriented,
            reference_error()
        );
        assert!(r.scan_triangles_reoriented > mesh.triangle_count() / 4);
        assert!(e < 1.05 * reference_error() + 0.02, "{name}: {e}");
    }
    // The scan as scanned needs no reorientation.
    assert_eq!(register(&s.scan, &s.landmarks).unwrap().scan_triangles_reoriented, 0);
}

// ---------------------------------------------------------------- registration

#[test]
fn scan_with_no_overlap() {
    let s = scan();
    let mut far = s.scan.clone();
    far.positions
        .iter_mut()
        .for_each(|p| *p += Vector3::new(5000.0, 0.0, 0.0));
    let e = register(&far, &s.landmarks).err().unwrap();
    assert!(matches!(e, RegisterError::NoOverlap), "{e}");
    assert!(e.to_string().contains("does not overlap"));
    assert_eq!(
        c_status_of_registration(&far, &s.landmarks),
        MF_ERROR_NO_OVERLAP_FOR_TEST
    );
}

const MF_ERROR_NO_OVERLAP_FOR_TEST: i32 = morphface::ffi::status::MF_ERROR_NO_OVERLAP;

/// The status of the same registration through the C ABI.
fn c_status_of_registration(scan: &TriMesh, landmarks: &[Point3<f64>]) -> mf_status {
    use morphface::ffi::register::*;
    let p: Vec<[f64; 3]> = scan.positions.iter().map(|p| [p.x, p.y, p.z]).collect();
    let h = create(points_view(&p), indices_view(&scan.triangles)).unwrap();
    let mut t = std::ptr::null_mut();
    assert_eq!(unsafe { mf_template_create_default(&mut t) }, MF_OK);
    let l: Vec<[f64; 3]> = landmarks.iter().map(|p| [p.x, p.y, p.z]).collect();
    let mut out = std::ptr::null_mut();
    let status = unsafe { mf_register(t, h, points_view(&l), std::ptr::null(), &mut out) };
    assert!(status == MF_OK || out.is_null());
    assert!(status == MF_OK || !last_error().is_empty());
    unsafe {
        mf_registration_destroy(out);
        mf_template_destroy(t);
        mf_mesh_destroy(h);
    }
    status
}

#[test]
fn all_correspondences_rejected() {
    let s = scan();
    let options = RegistrationOptions {
        distance_limit: [1e-9, 1e-9],
        ..Default::default()
    };
    let e = register_with(&s.scan, &s.landmarks, &options).err().unwrap();
    match &e {
        RegisterError::AllCorrespondencesRejected { distance, .. } => assert!(*distance > 0),
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("too far"), "{e}");
}

#[test]
fn landmark_files_with_the_wrong_count() {
    let s = scan();
    let e = register(&s.scan, &s.landmarks[..67]).err().unwrap();
    assert!(
        matches!(e, RegisterError::LandmarkCount { template: 68, scan: 67 }),
        "{e}"
    );
    assert!(e.to_string().contains("68") && e.to_string().contains("67"));
    // Malformed landmark files name the file and the line.
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("two.txt", "1 2 3\n4 5\n"),
        ("word.txt", "1 2 3\n4 five 6\n"),
        (
            "bad.pp",
            "<!DOCTYPE PickedPoints>\n<PickedPoints><point x=\"1\" y=\"2\"/></PickedPoints>\n",
        ),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let e = io::landmarks::read_landmarks(&path).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn landmarks_with_nans() {
    let s = scan();
    // A few missing landmarks (NaN) are allowed.
    let mut some = s.landmarks.clone();
    for i in [0, 8, 16, 27, 48] {
        some[i] = Point3::new(f64::NAN, f64::NAN, f64::NAN);
    }
    let r = register(&s.scan, &some).unwrap();
    assert!(visible_error(&r, s) < 1.2 * reference_error() + 0.05);
    // All missing: the pose and units cannot be found.
    let none = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); 68];
    let e = register(&s.scan, &none).err().unwrap();
    assert!(
        matches!(
            e,
            RegisterError::ScanLandmarks(RigidError::TooFewPoints { usable: 0, .. })
        ),
        "{e}"
    );
    assert!(e.to_string().contains("units"), "{e}");
}

#[test]
fn landmarks_collinear_or_coincident() {
    let s = scan();
    let line: Vec<Point3<f64>> = (0..68).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0)).collect();
    let e = register(&s.scan, &line).err().unwrap();
    assert!(
        matches!(e, RegisterError::ScanLandmarks(RigidError::Degenerate("collinear"))),
        "{e}"
    );
    let point = vec![Point3::new(1.0, 2.0, 3.0); 68];
    let e = register(&s.scan, &point).err().unwrap();
    assert!(
        matches!(e, RegisterError::ScanLandmarks(RigidError::Degenerate("coincident"))),
        "{e}"
    );
    let l: Vec<[f64; 3]> = line.iter().map(|p| [p.x, p.y, p.z]).collect();
    assert_eq!(
        unsafe { morphface::ffi::rigid::mf_landmarks_check(points_view(&l)) },
        MF_ERROR_DEGENERATE
    );
    assert_eq!(c_status_of_registration(&s.scan, &line), MF_ERROR_DEGENERATE);
}

#[test]
fn different_units_without_landmarks() {
    // With landmarks, any unit works (the similarity takes the scale) ...
    let m = scan_in(Unit::Metres);
    let r = register(&m.scan, &m.landmarks).unwrap();
    assert!(visible_error(&r, &m) * 1000.0 < 1.5, "{}", visible_error(&r, &m));
    // ... without them the scale is unknown, and the error says what to give.
    let none = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); 68];
    let e = register(&m.scan, &none).err().unwrap();
    let text = e.to_string();
    assert!(text.contains("landmarks") && text.contains("units"), "{text}");
    assert_eq!(c_status_of_registration(&m.scan, &none), MF_ERROR_DEGENERATE);
}

// ---------------------------------------------------------------- models

#[test]
fn mismatched_topology_between_model_and_mesh() {
    let model = model();
    let short = vec![Point3::origin(); model.vertex_count() - 1];
    let e = fit_mesh(model, &short, None, &FitOptions::default()).err().unwrap();
    assert!(
        matches!(e, ModelError::VertexCount { got, expected } if got + 1 == expected),
        "{e}"
    );
    // Observed indices outside the model.
    let mean = model.instance(&model.random_coefficients(1)).unwrap();
    let e = fit_mesh(model, &mean, Some(&[0, 1, u32::MAX]), &FitOptions::default())
        .err()
        .unwrap();
    assert!(e.to_string().contains("4294967295"), "{e}");
    // Through the C ABI: the template mesh (9409 vertices) against a 3-vertex mesh.
    let h = create(points_view(&TRIANGLE), indices_view(&[[0, 1, 2]])).unwrap();
    let mut m = std::ptr::null_mut();
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("model.npz");
    model.save(&saved).unwrap();
    let path = std::ffi::CString::new(saved.to_str().unwrap()).unwrap();
    assert_eq!(
        unsafe { morphface::ffi::model::mf_model_load(path.as_ptr(), &mut m) },
        MF_OK
    );
    let mut fit = std::ptr::null_mut();
    let status = unsafe { morphface::ffi::model::mf_model_fit(m, h, std::ptr::null(), 0, std::ptr::null(), &mut fit) };
    assert_eq!(status, MF_ERROR_INVALID_ARGUMENT);
    assert!(fit.is_null());
    assert!(
        last_error().contains("9409") && last_error().contains('3'),
        "{}",
        last_error()
    );
    unsafe {
        morphface::ffi::model::mf_model_destroy(m);
        mf_mesh_destroy(h);
    }
    // Training faces of different topologies.
    let faces = vec![
        morphface::model::build::TrainingFace {
            identity: "a".into(),
            expression: "neutral".into(),
        },
        morphface::model::build::TrainingFace {
            identity: "b".into(),
            expression: "neutral".into(),
        },
    ];
    let n = ict().neutral.vertex_count();
    let loader = move |i: usize| -> Result<Vec<Point3<f64>>, ModelError> {
        Ok(vec![Point3::new(i as f64, 0.0, 0.0); if i == 0 { n } else { n - 5 }])
    };
    let e = morphface::model::build::build_model(
        &faces,
        &loader,
        ict().neutral.triangles.clone(),
        Vec::new(),
        &Default::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains(&(n - 5).to_string()), "{e}");
}

#[test]
fn model_file_from_a_newer_format_version() {
    let dir = tempfile::tempdir().unwrap();
    let newer = dir.path().join("newer.npz");
    io::npz::write_npz(&newer, &[("format_version", vec![1], io::npz::NpyData::I64(&[2]))]).unwrap();
    let e = MorphableModel::load(&newer).err().unwrap();
    assert!(matches!(e, ModelError::NewerVersion { found: 2, supported: 1 }), "{e}");
    let path = std::ffi::CString::new(newer.to_str().unwrap()).unwrap();
    let mut m = std::ptr::null_mut();
    let status = unsafe { morphface::ffi::model::mf_model_load(path.as_ptr(), &mut m) };
    assert_eq!(status, MF_ERROR_UNSUPPORTED);
    assert!(m.is_null());
    assert!(last_error().contains("version 2"), "{}", last_error());
}

// ---------------------------------------------------------------- files

/// Every supported file written from a real mesh, with its reader.
fn sample_files(dir: &Path) -> Vec<(std::path::PathBuf, bool)> {
    let mesh = io::read_mesh(common::bundled_data_dir().join("scans/nricp/faceTarget.ply")).unwrap();
    let mut files = Vec::new();
    for (name, binary) in [
        ("a.ply", false),
        ("b.ply", true),
        ("c.obj", false),
        ("d.off", false),
        ("e.stl", false),
        ("f.stl", true),
    ] {
        let p = dir.join(name);
        io::write_mesh(
            &p,
            &mesh,
            WriteOptions {
                binary,
                single_precision: false,
            },
        )
        .unwrap();
        files.push((p, false));
    }
    let wrl = dir.join("g.wrl");
    std::fs::write(&wrl, common::vrml_text(&mesh)).unwrap();
    files.push((wrl, false));
    let lm = dir.join("h.txt");
    io::landmarks::write_landmarks_text(&lm, &mesh.positions[..68]).unwrap();
    files.push((lm, true));
    let npz = dir.join("i.npz");
    model().save(&npz).unwrap();
    files.push((npz, true));
    files
}

fn read_any(path: &Path) -> Result<(), String> {
    let name = path.file_name().unwrap().to_string_lossy();
    if name.ends_with(".txt") {
        io::landmarks::read_landmarks(path)
            .map(|_| ())
            .map_err(|e| e.to_string())
    } else if name.ends_with(".npz") {
        MorphableModel::load(path).map(|_| ()).map_err(|e| e.to_string())
    } else {
        io::read_mesh(path).map(|_| ()).map_err(|e| e.to_string())
    }
}

#[test]
fn truncated_files_of_every_format() {
    let dir = tempfile::tempdir().unwrap();
    for (path, _) in sample_files(dir.path()) {
        let bytes = std::fs::read(&path).unwrap();
        let cut_dir = tempfile::tempdir().unwrap();
        let cut = cut_dir.path().join(path.file_name().unwrap());
        let mut errors = 0;
        let points = [
            0,
            1,
            7,
            bytes.len() / 10,
            bytes.len() / 3,
            bytes.len() / 2,
            bytes.len() * 9 / 10,
        ];
        for &n in &points {
            std::fs::write(&cut, &bytes[..n]).unwrap();
            match read_any(&cut) {
                Err(e) => {
                    errors += 1;
                    assert!(
                        e.contains(&*cut.file_name().unwrap().to_string_lossy()),
                        "the error names the file: {e}"
                    );
                }
                // Formats without counts (OBJ, landmark lists) may end at a line.
                Ok(()) => assert!(
                    matches!(path.extension().and_then(|e| e.to_str()), Some("obj") | Some("txt")),
                    "{} cut at {n} of {} bytes read without an error",
                    path.display(),
                    bytes.len()
                ),
            }
        }
        assert!(errors >= 2, "{}: {errors} errors", path.display());
    }
}

#[test]
fn corrupt_files_of_every_format() {
    let dir = tempfile::tempdir().unwrap();
    for (path, _) in sample_files(dir.path()) {
        let bytes = std::fs::read(&path).unwrap();
        let bad_dir = tempfile::tempdir().unwrap();
        let bad = bad_dir.path().join(path.file_name().unwrap());
        // Deterministic corruptions: bytes overwritten across the file.
        for k in 0..40usize {
            let mut b = bytes.clone();
            let at = (k * 7919 + 13) % b.len();
            let width = 1 + k % 16;
            for i in at..(at + width).min(b.len()) {
                b[i] = [0xff, 0x00, b'-', b'9', b'\n', 0x80][(i + k) % 6];
            }
            std::fs::write(&bad, &b).unwrap();
            // An error or a valid result, never a panic: a valid mesh is valid.
            if let Ok(m) = io::read_mesh(&bad) {
                m.validate_indices()
                    .unwrap_or_else(|e| panic!("{} corruption {k}: read an invalid mesh: {e}", path.display()));
            }
            let _ = read_any(&bad);
        }
        // A file of another format under this one's extension.
        std::fs::write(&bad, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR").unwrap();
        let e = read_any(&bad).unwrap_err();
        assert!(e.contains(&*bad.file_name().unwrap().to_string_lossy()), "{e}");
    }
}

#[test]
fn output_files_are_never_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("face.ply");
    let good = scan().scan.clone();
    io::write_mesh(&out, &good, WriteOptions::default()).unwrap();
    let before = std::fs::read(&out).unwrap();
    // A refused write (an invalid mesh) leaves the old file and no temporary one.
    let bad = TriMesh::new(good.positions.clone(), vec![[0, 1, u32::MAX]]);
    assert!(io::write_mesh(&out, &bad, WriteOptions::default()).is_err());
    assert_eq!(std::fs::read(&out).unwrap(), before);
    assert_eq!(files_in(dir.path()), vec!["face.ply".to_string()]);
    // A write into a missing folder fails with the path named.
    let e = io::write_mesh(dir.path().join("missing/x.ply"), &good, WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing"), "{e}");
    // A failing serialisation midway (a writer error) leaves nothing behind.
    let target = dir.path().join("partial.bin");
    let e = io::write_atomically(&target, |w| {
        w.write_all(&[1u8; 4096]).map_err(IoError::stream)?;
        Err(IoError::Unsupported("stopped halfway".into()))
    })
    .unwrap_err();
    assert!(e.to_string().contains("halfway"));
    assert!(!target.exists());
    assert_eq!(files_in(dir.path()), vec!["face.ply".to_string()]);
    // The command line: a failed registration writes none of its outputs.
    let far = dir.path().join("far.ply");
    let mut m = good.clone();
    m.positions
        .iter_mut()
        .for_each(|p| *p += Vector3::new(5000.0, 0.0, 0.0));
    io::write_mesh(&far, &m, WriteOptions::default()).unwrap();
    let lm = dir.path().join("lm.txt");
    io::landmarks::write_landmarks_text(&lm, &scan().landmarks).unwrap();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_morphface"))
        .args(["register", "--scan"])
        .arg(&far)
        .arg("--scan-landmarks")
        .arg(&lm)
        .arg("--out")
        .arg(dir.path().join("reg.ply"))
        .arg("--report")
        .arg(dir.path().join("reg.json"))
        .output()
        .unwrap();
    assert!(!status.status.success());
    assert!(String::from_utf8_lossy(&status.stderr).contains("does not overlap"));
    assert!(!dir.path().join("reg.ply").exists() && !dir.path().join("reg.json").exists());
}

// ---------------------------------------------------------------- numerics

#[test]
fn divergence_and_singular_systems_are_reported() {
    use morphface::linalg::{SolveError, SpdSolver};
    // A singular system: the solver says so instead of returning garbage.
    let mut t = sprs::TriMat::new((3, 3));
    for (i, j, v) in [(0, 0, 1.0), (0, 1, 1.0), (1, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0)] {
        t.add_triplet(i, j, v);
    }
    let a: sprs::CsMat<f64> = t.to_csc();
    let e = SpdSolver::new(&a).err().unwrap();
    assert!(matches!(e, SolveError::NotPositiveDefinite), "{e}");
    assert!(e.to_string().contains("singular"));
    // A registration whose options make it meaningless is refused up front ...
    let s = scan();
    for options in [
        RegistrationOptions {
            normal_weight: f64::NAN,
            ..Default::default()
        },
        RegistrationOptions {
            with_prior: Schedule {
                landmark_weight: [f64::INFINITY, 1.0],
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
        // The schedule that does not run is checked too.
        RegistrationOptions {
            without_prior: Schedule {
                robust_scale: -1.0,
                ..Schedule::without_prior()
            },
            ..Default::default()
        },
        RegistrationOptions {
            with_prior: Schedule {
                stiffness: vec![],
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
        RegistrationOptions {
            with_prior: Schedule {
                iterations_per_stage: 0,
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
    ] {
        let e = register_with(&s.scan, &s.landmarks, &options).err().unwrap();
        assert!(matches!(e, RegisterError::Invalid(_)), "{e}");
    }
    // ... and extreme but valid ones give finite vertices or a named failure.
    for options in [
        RegistrationOptions {
            with_prior: Schedule {
                landmark_weight: [1e300, 1e300],
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
        RegistrationOptions {
            with_prior: Schedule {
                stiffness: vec![1e-300],
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
        RegistrationOptions {
            with_prior: Schedule {
                stiffness: vec![1e300],
                ..Schedule::with_prior()
            },
            ..Default::default()
        },
    ] {
        match register_with(&s.scan, &s.landmarks, &options) {
            Ok(r) => assert!(all_finite(&r.mesh.positions)),
            Err(e @ (RegisterError::Diverged { .. } | RegisterError::Solve(_))) => {
                assert!(e.to_string().contains("diverged") || e.to_string().contains("singular"))
            }
            Err(e) => panic!("{e}"),
        }
    }
    // A model fit without a prior on one observed vertex: the normal
    // equations are singular, and the fit says so.
    let mean = model().instance(&model().random_coefficients(2)).unwrap();
    let options = FitOptions {
        noise_sd: Some(1e-300),
        ..Default::default()
    };
    match fit_mesh(model(), &mean, Some(&[0]), &options) {
        Ok(f) => assert!(all_finite(&f.positions)),
        Err(e) => assert!(matches!(e, ModelError::Numerical(_) | ModelError::Invalid(_)), "{e}"),
    }
}

#[test]
fn results_are_deterministic_for_a_given_input() {
    let s = scan();
    let a = register(&s.scan, &s.landmarks).unwrap();
    let b = register(&s.scan, &s.landmarks).unwrap();
    assert_eq!(
        a.mesh.positions, b.mesh.positions,
        "registration is not bit-reproducible"
    );
    let o = RegistrationOptions {
        method: morphface::register::Method::Nicp,
        ..Default::default()
    };
    let a = register_with(&s.scan, &s.landmarks, &o).unwrap();
    let b = register_with(&s.scan, &s.landmarks, &o).unwrap();
    assert_eq!(a.mesh.positions, b.mesh.positions, "NICP is not bit-reproducible");
    let face = model().instance(&model().random_coefficients(3)).unwrap();
    let observed: Vec<u32> = (0..face.len() as u32).step_by(3).collect();
    let options = FitOptions {
        rigid: true,
        robust: true,
        ..Default::default()
    };
    let f = fit_mesh(model(), &face, Some(&observed), &options).unwrap();
    let g = fit_mesh(model(), &face, Some(&observed), &options).unwrap();
    assert_eq!(f.coefficients.identity, g.coefficients.identity);
    assert_eq!(f.positions, g.positions);
    assert_eq!(f.vertex_sd, g.vertex_sd);
}

#[test]
fn a_refused_call_leaves_handles_usable() {
    let h = create(points_view(&TRIANGLE), indices_view(&[[0, 1, 2]])).unwrap();
    let mut p = points_view(&TRIANGLE);
    p.count = 2;
    assert_eq!(unsafe { mf_mesh_set_vertices(h, p) }, MF_ERROR_INVALID_ARGUMENT);
    assert!(
        last_error().contains('2') && last_error().contains('3'),
        "{}",
        last_error()
    );
    let (mut v, mut t) = (0usize, 0usize);
    assert_eq!(unsafe { mf_mesh_get_counts(h, &mut v, &mut t) }, MF_OK);
    assert_eq!((v, t), (3, 1));
    assert_eq!(
        unsafe { mf_mesh_get_counts(std::ptr::null(), &mut v, &mut t) },
        MF_ERROR_NULL_ARGUMENT
    );
    assert!(last_error().contains("mesh"), "{}", last_error());
    assert_eq!(unsafe { mf_mesh_get_counts(h, &mut v, &mut t) }, MF_OK);
    unsafe { mf_mesh_destroy(h) };
}
