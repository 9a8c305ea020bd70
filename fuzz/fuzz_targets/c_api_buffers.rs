#![no_main]
//! The C API entry points that take caller buffers, called as a C caller
//! would: strided point and index views (and output buffers) of fuzzed
//! types, counts, strides and contents, each allocated to exactly the
//! extent its layout documents, so that a read or write outside it is
//! caught by AddressSanitizer. Every call must return a status; a refused
//! call must leave its outputs alone.

use morphface::ffi::mesh::*;
use morphface::ffi::rigid::*;
use morphface::ffi::spatial::*;
use morphface::ffi::status::*;
use morphface::ffi::views::*;

/// Reads decisions and bytes from the fuzzer's input (zeros once it runs out).
struct Input<'a> {
    data: &'a [u8],
    at: usize,
}

impl Input<'_> {
    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }
}

/// Bytes of one view: its buffer, sized to the layout's extent.
struct Points {
    bytes: Vec<u8>,
    count: usize,
    point_stride: usize,
    coord_stride: usize,
    scalar_type: mf_scalar_type,
}

impl Points {
    fn decode(input: &mut Input, max_count: usize) -> Points {
        let scalar_type = [MF_SCALAR_FLOAT32, MF_SCALAR_FLOAT64, MF_SCALAR_FLOAT64, 7][input.u8() as usize % 4];
        let size = if scalar_type == MF_SCALAR_FLOAT32 { 4 } else { 8 };
        let count = input.u8() as usize % (max_count + 1);
        let (point_stride, coord_stride) = match input.u8() % 5 {
            0 | 1 => (3 * size, size),                                 // packed
            2 => (4 * size, size),                                     // PCL-style padding
            3 => (size, count.max(1) * size),                          // planar (column-major)
            _ => (input.u8() as usize % 40, input.u8() as usize % 40), // anything
        };
        let extent = if count == 0 {
            0
        } else {
            (count - 1) * point_stride + 2 * coord_stride + size
        };
        let mut bytes = vec![0u8; extent];
        let small_values = input.u8() % 4 != 0;
        if small_values && point_stride > 0 && coord_stride > 0 {
            // Mostly plausible coordinates, so the deeper paths run.
            for i in 0..count {
                for c in 0..3 {
                    let at = i * point_stride + c * coord_stride;
                    let v = (input.u8() as i8) as f64 * 0.25;
                    if at + size <= extent {
                        if size == 4 {
                            bytes[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes());
                        } else {
                            bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
                        }
                    }
                }
            }
        } else {
            bytes.iter_mut().for_each(|b| *b = input.u8());
        }
        Points {
            bytes,
            count,
            point_stride,
            coord_stride,
            scalar_type,
        }
    }

    fn view(&self) -> mf_points_view {
        mf_points_view {
            data: if self.bytes.is_empty() {
                std::ptr::null()
            } else {
                self.bytes.as_ptr().cast()
            },
            count: self.count,
            point_stride: self.point_stride,
            coord_stride: self.coord_stride,
            scalar_type: self.scalar_type,
        }
    }

    fn buffer(&mut self) -> mf_points_buffer {
        mf_points_buffer {
            data: if self.bytes.is_empty() {
                std::ptr::null_mut()
            } else {
                self.bytes.as_mut_ptr().cast()
            },
            count: self.count,
            point_stride: self.point_stride,
            coord_stride: self.coord_stride,
            scalar_type: self.scalar_type,
        }
    }

    /// A writable buffer laid out as decoded, for `count` points.
    fn output(input: &mut Input, count: usize) -> Points {
        let mut p = Points::decode(input, 0);
        let size = if p.scalar_type == MF_SCALAR_FLOAT32 { 4 } else { 8 };
        p.count = if input.u8() % 8 == 0 { count + 1 } else { count };
        if p.coord_stride == size && p.point_stride == size {
            p.coord_stride = p.count.max(1) * size;
        }
        let extent = if p.count == 0 {
            0
        } else {
            (p.count - 1) * p.point_stride + 2 * p.coord_stride + size
        };
        p.bytes = vec![0u8; extent];
        p
    }
}

struct Indices {
    words: Vec<u8>,
    count: usize,
    triangle_stride: usize,
    index_stride: usize,
    index_type: mf_index_type,
}

impl Indices {
    fn decode(input: &mut Input, vertices: usize) -> Indices {
        let index_type = [MF_INDEX_UINT32, MF_INDEX_INT32, MF_INDEX_UINT32, 0][input.u8() as usize % 4];
        let count = input.u8() as usize % 97;
        let (triangle_stride, index_stride) = match input.u8() % 4 {
            0 | 1 => (12, 4),
            2 => (16, 4),
            _ => (input.u8() as usize % 24, input.u8() as usize % 12),
        };
        let extent = if count == 0 {
            0
        } else {
            (count - 1) * triangle_stride + 2 * index_stride + 4
        };
        let mut words = vec![0u8; extent];
        let plausible = input.u8() % 4 != 0;
        if triangle_stride > 0 && index_stride > 0 {
            for t in 0..count {
                for k in 0..3 {
                    let at = t * triangle_stride + k * index_stride;
                    let v: u32 = if plausible {
                        input.u8() as u32 % (vertices as u32 + 2)
                    } else {
                        u32::from_le_bytes([input.u8(), input.u8(), input.u8(), input.u8()])
                    };
                    if at + 4 <= extent {
                        words[at..at + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
        Indices {
            words,
            count,
            triangle_stride,
            index_stride,
            index_type,
        }
    }

    fn view(&self) -> mf_indices_view {
        mf_indices_view {
            data: if self.words.is_empty() {
                std::ptr::null()
            } else {
                self.words.as_ptr().cast()
            },
            count: self.count,
            triangle_stride: self.triangle_stride,
            index_stride: self.index_stride,
            index_type: self.index_type,
        }
    }
}

fn check(status: mf_status) {
    let known = [
        MF_OK,
        MF_ERROR_NULL_ARGUMENT,
        MF_ERROR_INVALID_ARGUMENT,
        MF_ERROR_BUFFER_TOO_SMALL,
        MF_ERROR_INVALID_MESH,
        MF_ERROR_DEGENERATE,
    ];
    assert!(known.contains(&status), "unexpected status {status}");
    if status != MF_OK {
        let m = unsafe { std::ffi::CStr::from_ptr(mf_last_error_message()) };
        assert!(!m.to_bytes().is_empty(), "an error without a message");
    }
}

fn mesh_calls(input: &mut Input, mesh: *mut mf_mesh) {
    let (mut nv, mut nt) = (0usize, 0usize);
    check(unsafe { mf_mesh_get_counts(mesh, &mut nv, &mut nt) });
    check(unsafe { mf_mesh_validate(mesh) });
    let mut normals = Points::output(input, nv);
    check(unsafe { mf_mesh_vertex_normals(mesh, input.u8() as i32 % 4, normals.buffer()) });
    let mut areas = vec![0.0f64; if input.u8() % 8 == 0 { nt.saturating_sub(1) } else { nt }];
    check(unsafe { mf_mesh_face_areas(mesh, areas.as_mut_ptr(), areas.len()) });
    // Size query, then fill.
    let kind = input.u8() as i32 % 3;
    let (mut rows, mut nnz) = (0usize, 0usize);
    let s = unsafe {
        mf_mesh_laplacian(
            mesh,
            kind,
            std::ptr::null_mut(),
            0,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            &mut rows,
            &mut nnz,
        )
    };
    check(s);
    if s == MF_OK || s == MF_ERROR_BUFFER_TOO_SMALL {
        let mut offsets = vec![0usize; rows + 1];
        let mut columns = vec![0u32; nnz];
        let mut values = vec![0.0f64; nnz];
        check(unsafe {
            mf_mesh_laplacian(
                mesh,
                kind,
                offsets.as_mut_ptr(),
                offsets.len(),
                columns.as_mut_ptr(),
                values.as_mut_ptr(),
                nnz,
                &mut rows,
                &mut nnz,
            )
        });
    }
    let (mut loops, mut loop_vertices) = (0usize, 0usize);
    let s = unsafe {
        mf_mesh_boundary_loops(
            mesh,
            std::ptr::null_mut(),
            0,
            std::ptr::null_mut(),
            0,
            &mut loops,
            &mut loop_vertices,
        )
    };
    check(s);
    if s == MF_OK || s == MF_ERROR_BUFFER_TOO_SMALL {
        let mut offsets = vec![0usize; loops + 1];
        let mut vertices = vec![0u32; loop_vertices];
        check(unsafe {
            mf_mesh_boundary_loops(
                mesh,
                offsets.as_mut_ptr(),
                offsets.len(),
                vertices.as_mut_ptr(),
                vertices.len(),
                &mut loops,
                &mut loop_vertices,
            )
        });
    }
    // Closest points on the mesh from fuzzed queries into fuzzed output layouts.
    let mut index: *mut mf_surface_index = std::ptr::null_mut();
    let s = unsafe { mf_surface_index_create(mesh, &mut index) };
    check(s);
    if s == MF_OK {
        let queries = Points::decode(input, 32);
        let n = queries.count;
        let mut points = Points::output(input, n);
        let (mut d, mut t, mut b, mut f, mut o) =
            (vec![0.0; n], vec![0u32; n], vec![0.0; 3 * n], vec![0; n], vec![0u8; n]);
        let out = mf_closest_points_out {
            struct_size: std::mem::size_of::<mf_closest_points_out>() as u32,
            points: points.buffer(),
            distances: d.as_mut_ptr(),
            triangles: t.as_mut_ptr(),
            barycentric: b.as_mut_ptr(),
            features: f.as_mut_ptr(),
            on_boundary: o.as_mut_ptr(),
        };
        let limit = [f64::INFINITY, 1.0, 0.0, -1.0, f64::NAN][input.u8() as usize % 5];
        check(unsafe { mf_surface_index_closest_points(index, queries.view(), limit, &out) });
        unsafe { mf_surface_index_destroy(index) };
    }
    // Replacing the vertices: refused calls leave the mesh as it was.
    let new = Points::decode(input, 48);
    let before = snapshot(mesh, nv);
    let s = unsafe { mf_mesh_set_vertices(mesh, new.view()) };
    check(s);
    if s != MF_OK {
        assert_eq!(
            snapshot(mesh, nv),
            before,
            "a refused mf_mesh_set_vertices changed the mesh"
        );
    }
    let mut clone: *mut mf_mesh = std::ptr::null_mut();
    if unsafe { mf_mesh_clone(mesh, &mut clone) } == MF_OK {
        let mut report = unsafe { std::mem::zeroed::<mf_repair_report>() };
        check(unsafe { mf_mesh_repair(clone, std::ptr::null(), &mut report) });
        unsafe { mf_mesh_destroy(clone) };
    }
}

fn snapshot(mesh: *mut mf_mesh, n: usize) -> Vec<u64> {
    let mut v = vec![0.0f64; 3 * n];
    let buffer = mf_points_buffer {
        data: v.as_mut_ptr().cast(),
        count: n,
        point_stride: 24,
        coord_stride: 8,
        scalar_type: MF_SCALAR_FLOAT64,
    };
    assert_eq!(unsafe { mf_mesh_get_vertices(mesh, buffer) }, MF_OK);
    v.iter().map(|x| x.to_bits()).collect()
}

fn rigid_calls(input: &mut Input) {
    let src = Points::decode(input, 24);
    let dst = Points::decode(input, 24);
    let weights: Vec<f64> = (0..src.count).map(|_| (input.u8() as f64 - 16.0) / 32.0).collect();
    let with_weights = input.u8() % 2 == 0;
    let mut t = mf_similarity {
        scale: 0.0,
        rotation: [0.0; 9],
        translation: [0.0; 3],
    };
    let s = unsafe {
        mf_similarity_from_points(
            src.view(),
            dst.view(),
            if with_weights {
                weights.as_ptr()
            } else {
                std::ptr::null()
            },
            input.u8() as i32 % 3,
            &mut t,
        )
    };
    check(s);
    check(unsafe { mf_landmarks_check(src.view()) });
    if s == MF_OK {
        assert!(t.scale.is_finite() && t.rotation.iter().chain(&t.translation).all(|x| x.is_finite()));
        let mut out = Points::output(input, src.count);
        check(unsafe { mf_similarity_apply(&t, src.view(), out.buffer()) });
    }
    let mut index: *mut mf_point_index = std::ptr::null_mut();
    let s = unsafe { mf_point_index_create(dst.view(), &mut index) };
    check(s);
    if s == MF_OK {
        let queries = Points::decode(input, 16);
        let k = input.u8() as usize % 5;
        let mut ids = vec![0u32; queries.count * k];
        let mut d = vec![0.0f64; queries.count * k];
        check(unsafe { mf_point_index_nearest(index, queries.view(), k, ids.as_mut_ptr(), d.as_mut_ptr()) });
        unsafe { mf_point_index_destroy(index) };
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut input = Input { data, at: 0 };
    let points = Points::decode(&mut input, 48);
    let triangles = Indices::decode(&mut input, points.count);
    let mut mesh: *mut mf_mesh = std::ptr::null_mut();
    let s = unsafe { mf_mesh_create(points.view(), triangles.view(), &mut mesh) };
    check(s);
    if s == MF_OK {
        mesh_calls(&mut input, mesh);
        unsafe { mf_mesh_destroy(mesh) };
    } else {
        assert!(mesh.is_null(), "a refused mf_mesh_create wrote its output");
    }
    rigid_calls(&mut input);
});
