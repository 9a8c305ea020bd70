//! `morphface._core`: the Python face of the library. Arrays come in as
//! numpy arrays (checked here, so that a bad one is a `ValueError` and never
//! a crash), long work runs with the GIL released, and every library error
//! becomes the `morphface` exception of its C status (`morphface/_errors.py`).
//! The Python package (`python/morphface/__init__.py`) re-exports all of it.

use morphface::ffi::status::FfiError;
use morphface::mesh::TriMesh;
use morphface::model::prior::ShapePrior;
use morphface::model::{BuildOptions, FitOptions, MorphableModel, TrainingFace, Truncation};
use morphface::register::{
    DetectionOptions, Method, RegistrationInput, RegistrationOptions, ScanLandmarks, Template as CoreTemplate,
};
use nalgebra::Point3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyType;
use std::path::PathBuf;
use std::sync::Arc;

/// The exception of a library error: the class of its C status, from `morphface._errors`.
fn library_error(py: Python<'_>, e: impl Into<FfiError>) -> PyErr {
    let e: FfiError = e.into();
    let class = match py
        .import("morphface._errors")
        .and_then(|m| m.getattr("error_class"))
        .and_then(|f| f.call1((e.status,)))
    {
        Ok(c) => c,
        Err(err) => return err,
    };
    match class.cast_into::<PyType>() {
        Ok(t) => PyErr::from_type(t, e.message),
        Err(_) => PyValueError::new_err(e.message),
    }
}

/// Raises the library error of a result, with the GIL held again.
fn check<T, E: Into<FfiError>>(py: Python<'_>, r: Result<T, E>) -> PyResult<T> {
    r.map_err(|e| library_error(py, e))
}

/// A scan or face argument: a Mesh, a `trimesh.Trimesh`, or a file path.
fn as_mesh(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Mesh> {
    if let Ok(m) = obj.cast::<Mesh>() {
        return Ok(m.get().clone());
    }
    if let Ok(path) = obj.extract::<PathBuf>() {
        return Mesh::load(py, path);
    }
    if obj.hasattr("vertices")? && obj.hasattr("faces")? {
        return Mesh::from_trimesh(py, obj);
    }
    Err(PyTypeError::new_err(format!(
        "{what} must be a morphface.Mesh, a trimesh.Trimesh or a file path"
    )))
}

/// A numpy array's dtype name, shape and contiguity, checked as the API needs.
fn array<'py>(obj: &Bound<'py, PyAny>, what: &str, columns: usize) -> PyResult<Bound<'py, PyUntypedArray>> {
    let a = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyValueError::new_err(format!(
            "{what} must be a numpy array of shape (n, {columns}), got {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        ))
    })?;
    if a.ndim() != 2 || a.shape()[1] != columns {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (n, {columns}), got {}",
            shape(a)
        )));
    }
    c_contiguous(a, what)?;
    Ok(a.clone())
}

/// The library reads arrays in place as rows of values: C order only.
fn c_contiguous(a: &Bound<'_, PyUntypedArray>, what: &str) -> PyResult<()> {
    if a.is_c_contiguous() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must be C-contiguous (numpy.ascontiguousarray makes it so)"
        )))
    }
}

/// `(n, 3)` float64 points, every coordinate finite unless `allow_nan`.
fn points(obj: &Bound<'_, PyAny>, what: &str, allow_nan: bool) -> PyResult<Vec<Point3<f64>>> {
    let a = array(obj, what, 3)?;
    let values = a.cast::<PyArray2<f64>>().map_err(|_| {
        PyValueError::new_err(format!(
            "{what} must be float64, got {} (use .astype(numpy.float64))",
            a.dtype().str().map(|s| s.to_string()).unwrap_or_default()
        ))
    })?;
    let read = values.readonly();
    let flat = read
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    if !allow_nan {
        if let Some(i) = flat.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "{what}[{}, {}] is {}: every coordinate must be finite",
                i / 3,
                i % 3,
                flat[i]
            )));
        }
    } else if let Some(i) = flat.iter().position(|x| x.is_infinite()) {
        return Err(PyValueError::new_err(format!(
            "{what}[{}, {}] is infinite (NaN marks a missing point)",
            i / 3,
            i % 3
        )));
    }
    Ok(flat.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect())
}

/// Non-negative integers below `bound` from a `(n, columns)` integer array
/// (any integer dtype), or from a 1-D one when `columns` is 0.
fn indices(obj: &Bound<'_, PyAny>, what: &str, columns: usize, bound: usize) -> PyResult<Vec<u32>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let a = obj
        .cast::<PyUntypedArray>()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a numpy integer array")))?;
    let kind: String = a.dtype().getattr("kind")?.extract()?;
    if kind != "i" && kind != "u" {
        return Err(PyValueError::new_err(format!(
            "{what} must have an integer dtype, got {}",
            a.dtype().str()?
        )));
    }
    let shape_ok = if columns == 0 {
        a.ndim() == 1
    } else {
        a.ndim() == 2 && a.shape()[1] == columns
    };
    if !shape_ok {
        let want = if columns == 0 {
            "(n,)".to_string()
        } else {
            format!("(n, {columns})")
        };
        return Err(PyValueError::new_err(format!(
            "{what} must have shape {want}, got {}",
            shape(a)
        )));
    }
    c_contiguous(a, what)?;
    // Range first (in numpy, whatever the width), then one cast to int64.
    if a.len() > 0 {
        let lo: i128 = np.call_method1("min", (a,))?.extract()?;
        let hi: i128 = np.call_method1("max", (a,))?.extract()?;
        if lo < 0 || hi >= bound as i128 {
            return Err(PyValueError::new_err(format!(
                "{what} must lie in [0, {bound}), got values from {lo} to {hi}"
            )));
        }
    }
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("copy", false)?;
    let as64 = a.call_method("astype", (np.getattr("int64")?,), Some(&kwargs))?;
    let values = as64.cast::<numpy::PyArrayDyn<i64>>()?.readonly();
    let flat = values
        .as_slice()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    // In range: checked above.
    Ok(flat.iter().map(|&v| v as u32).collect())
}

/// A shape as Python prints it: `(3, 2)`.
fn shape(a: &Bound<'_, PyUntypedArray>) -> String {
    match a.shape() {
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")
        ),
    }
}

fn points_array<'py>(py: Python<'py>, p: &[Point3<f64>]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = p.iter().flat_map(|q| [q.x, q.y, q.z]).collect();
    flat.into_pyarray(py).reshape([p.len(), 3]).expect("n x 3")
}

fn triangles_array<'py>(py: Python<'py>, t: &[[u32; 3]]) -> Bound<'py, PyArray2<i64>> {
    let flat: Vec<i64> = t.iter().flatten().map(|&v| i64::from(v)).collect();
    flat.into_pyarray(py).reshape([t.len(), 3]).expect("m x 3")
}

/// A JSON-serialisable library struct as a Python dict (through `json`).
fn to_dict<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A triangle mesh: `vertices` float64 (n, 3), `triangles` (m, 3) vertex
/// indices, counter-clockwise seen from outside. Units are the data's own
/// (the library never assumes millimetres). Immutable; every array it
/// returns is a fresh copy the caller owns.
#[pyclass(module = "morphface._core", frozen)]
#[derive(Clone)]
struct Mesh {
    inner: Arc<TriMesh>,
}

#[pymethods]
impl Mesh {
    #[new]
    fn new(vertices: &Bound<'_, PyAny>, triangles: &Bound<'_, PyAny>) -> PyResult<Mesh> {
        let positions = points(vertices, "vertices", false)?;
        let flat = indices(triangles, "triangles", 3, positions.len())?;
        let triangles = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        Ok(Mesh {
            inner: Arc::new(TriMesh::new(positions, triangles)),
        })
    }

    /// Reads PLY, OBJ, OFF, STL or VRML (by extension).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Mesh> {
        let mesh = py.detach(|| morphface::io::read_mesh(&path));
        Ok(Mesh {
            inner: Arc::new(check(py, mesh)?),
        })
    }

    /// Reads a scan: a mesh file as `load` does, or a point cloud (PCL's
    /// `.pcd`, or a PLY/OBJ/OFF without faces) triangulated (see `from_cloud`).
    #[staticmethod]
    #[pyo3(signature = (path, max_edge_ratio=4.0))]
    fn load_scan(py: Python<'_>, path: PathBuf, max_edge_ratio: f64) -> PyResult<Mesh> {
        let options = morphface::mesh::cloud::CloudOptions { max_edge_ratio };
        let mesh = py.detach(|| morphface::io::read_scan(&path, &options).map(|(m, _)| m));
        Ok(Mesh {
            inner: Arc::new(check(py, mesh)?),
        })
    }

    /// A scan from a point cloud: `points` float64 (n, 3), NaN rows allowed
    /// (pixels without depth). With `grid=(width, height)` the cloud is
    /// organised (row-major, `width * height == n`) and triangulated on its
    /// grid, cut where depth jumps, facing `viewpoint` (default the origin);
    /// without, through a Delaunay triangulation of its projection about a
    /// point inside it. Every point stays a vertex, in order.
    #[staticmethod]
    #[pyo3(signature = (points, grid=None, viewpoint=None, max_edge_ratio=4.0))]
    fn from_cloud(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        grid: Option<(usize, usize)>,
        viewpoint: Option<[f64; 3]>,
        max_edge_ratio: f64,
    ) -> PyResult<Mesh> {
        use morphface::mesh::cloud::{CloudOptions, PointCloud, triangulate};
        let positions = self::points(points, "points", true)?;
        if let Some((w, h)) = grid
            && w.checked_mul(h) != Some(positions.len())
        {
            return Err(PyValueError::new_err(format!(
                "grid {w} x {h} needs {} points, but points has {}",
                w.saturating_mul(h),
                positions.len()
            )));
        }
        let cloud = PointCloud {
            positions,
            grid,
            viewpoint: viewpoint.map(Point3::from),
            ..Default::default()
        };
        let options = CloudOptions { max_edge_ratio };
        let mesh = py.detach(|| triangulate(&cloud, &options).map(|(m, _)| m));
        Ok(Mesh {
            inner: Arc::new(check(py, mesh)?),
        })
    }

    /// Writes the format of the extension (binary PLY in float64 by default).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let mesh = self.inner.clone();
        let r = py.detach(|| morphface::io::write_mesh(&path, &mesh, morphface::io::WriteOptions::default()));
        check(py, r)
    }

    /// From a `trimesh.Trimesh` (its `vertices` and `faces`; nothing is processed).
    #[staticmethod]
    fn from_trimesh(py: Python<'_>, mesh: &Bound<'_, PyAny>) -> PyResult<Mesh> {
        let np = py.import("numpy")?;
        let contiguous = |name: &str, dtype: &str| -> PyResult<Bound<'_, PyAny>> {
            let a = mesh
                .getattr(name)
                .map_err(|_| PyTypeError::new_err(format!("expected a trimesh.Trimesh (an object with `{name}`)")))?;
            np.call_method1("ascontiguousarray", (a, np.getattr(dtype)?))
        };
        Mesh::new(&contiguous("vertices", "float64")?, &contiguous("faces", "int64")?)
    }

    /// As a `trimesh.Trimesh` (needs trimesh installed; `process=False`, so
    /// vertices keep their order and the correspondence holds).
    fn to_trimesh<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let trimesh = py
            .import("trimesh")
            .map_err(|_| pyo3::exceptions::PyImportError::new_err("to_trimesh needs trimesh (pip install trimesh)"))?;
        let kwargs = pyo3::types::PyDict::new(py);
        kwargs.set_item("vertices", self.vertices(py))?;
        kwargs.set_item("faces", self.triangles(py))?;
        kwargs.set_item("process", false)?;
        trimesh.getattr("Trimesh")?.call((), Some(&kwargs))
    }

    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        points_array(py, &self.inner.positions)
    }

    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        triangles_array(py, &self.inner.triangles)
    }

    /// Vertex colours as an (n, 4) uint8 array (R, G, B, A), or None.
    #[getter]
    fn colors<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<u8>>> {
        self.inner.colors.as_ref().map(|c| {
            let flat: Vec<u8> = c.iter().flatten().copied().collect();
            flat.into_pyarray(py).reshape([c.len(), 4]).expect("n x 4 values")
        })
    }

    #[getter]
    fn vertex_count(&self) -> usize {
        self.inner.vertex_count()
    }

    #[getter]
    fn triangle_count(&self) -> usize {
        self.inner.triangle_count()
    }

    /// Repaired copy (duplicate, degenerate and unreferenced elements,
    /// non-manifold edges and vertices), as `register` does to a scan first.
    fn repaired(&self, py: Python<'_>) -> PyResult<Mesh> {
        let mut m = (*self.inner).clone();
        let r = py.detach(|| morphface::mesh::repair::repair(&mut m, &Default::default()));
        check(py, r)?;
        Ok(Mesh { inner: Arc::new(m) })
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh({} vertices, {} triangles)",
            self.inner.vertex_count(),
            self.inner.triangle_count()
        )
    }
}

/// The face template: a mesh and the vertex of each landmark (iBUG-68
/// order; -1 where the template has none).
#[pyclass(module = "morphface._core", frozen)]
#[derive(Clone)]
struct Template {
    inner: Arc<CoreTemplate>,
}

#[pymethods]
impl Template {
    #[new]
    fn new(py: Python<'_>, mesh: &Mesh, landmarks: &Bound<'_, PyAny>) -> PyResult<Template> {
        let np = py.import("numpy")?;
        // -1 marks a missing landmark: map it to the library's u32::MAX.
        let arr = np.call_method1("asarray", (landmarks,))?;
        let missing = np.call_method1("equal", (&arr, -1))?;
        let present = np.call_method1("where", (&missing, 0, &arr))?;
        let v = indices(&present, "landmarks", 0, mesh.inner.vertex_count())?;
        let missing: Vec<bool> = missing.extract()?;
        let v = v
            .into_iter()
            .zip(missing)
            .map(|(v, m)| if m { u32::MAX } else { v })
            .collect();
        let t = CoreTemplate::new((*mesh.inner).clone(), v);
        Ok(Template {
            inner: Arc::new(check(py, t)?),
        })
    }

    /// The built-in template: the ICT FaceKit neutral face with its 68 landmarks.
    #[staticmethod]
    fn ict(py: Python<'_>) -> PyResult<Template> {
        Ok(Template {
            inner: Arc::new(check(py, CoreTemplate::default_ict())?),
        })
    }

    /// A mesh file and a text file of landmark vertex indices (one per line).
    #[staticmethod]
    fn load(py: Python<'_>, mesh: PathBuf, landmarks: PathBuf) -> PyResult<Template> {
        let t = py.detach(|| CoreTemplate::from_files(&mesh, &landmarks));
        Ok(Template {
            inner: Arc::new(check(py, t)?),
        })
    }

    #[getter]
    fn mesh(&self) -> Mesh {
        Mesh {
            inner: Arc::new(self.inner.mesh.clone()),
        }
    }

    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let v: Vec<i64> = self
            .inner
            .landmarks
            .iter()
            .map(|&v| if v == u32::MAX { -1 } else { i64::from(v) })
            .collect();
        v.into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "Template({} vertices, {} landmarks)",
            self.inner.mesh.vertex_count(),
            self.inner.landmarks.len()
        )
    }
}

/// A two-PCA morphable model (identity on neutral faces, expression on
/// expression-minus-neutral offsets), coefficients in standard deviations.
#[pyclass(module = "morphface._core", frozen)]
#[derive(Clone)]
struct Model {
    inner: Arc<MorphableModel>,
}

/// The fit of a model to a face (`Model.fit`, `Model.reconstruct`).
#[pyclass(module = "morphface._core", frozen, get_all)]
struct ModelFit {
    /// Posterior mean identity coefficients (standard deviations).
    identity: Py<PyArray1<f64>>,
    expression: Py<PyArray1<f64>>,
    /// The reconstructed face, every vertex, in the data's frame.
    mesh: Mesh,
    /// Posterior RMS uncertainty of each vertex (data units): large where nothing was observed.
    vertex_sd: Py<PyArray1<f64>>,
    /// Noise standard deviation used (given or estimated), data units.
    noise_sd: f64,
    /// The similarity from the model's frame to the data's (identity unless `rigid`), as a 4 x 4 matrix.
    pose: Py<PyArray2<f64>>,
}

fn matrix4<'py>(py: Python<'py>, s: &morphface::rigid::Similarity) -> Bound<'py, PyArray2<f64>> {
    let m = s.to_matrix();
    let flat: Vec<f64> = (0..4)
        .flat_map(|i| (0..4).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)])
        .collect();
    flat.into_pyarray(py).reshape([4, 4]).expect("4 x 4")
}

fn coefficients(
    model: &MorphableModel,
    identity: Option<Vec<f64>>,
    expression: Option<Vec<f64>>,
) -> PyResult<morphface::model::Coefficients> {
    let (ki, ke) = (model.identity.components(), model.expression.components());
    let identity = identity.unwrap_or_default();
    let expression = expression.unwrap_or_default();
    if identity.len() > ki || expression.len() > ke {
        return Err(PyValueError::new_err(format!(
            "{} identity and {} expression coefficients given, the model has {ki} and {ke}",
            identity.len(),
            expression.len()
        )));
    }
    if let Some(x) = identity.iter().chain(&expression).find(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("coefficients must be finite, got {x}")));
    }
    Ok(morphface::model::Coefficients {
        identity,
        expression,
        colour: Vec::new(),
    })
}

#[pymethods]
impl Model {
    /// A native `.npz` model, or a BFM 2017 / statismo `.h5` / `.hdf5` file.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Model> {
        let m = py.detach(|| MorphableModel::open(&path));
        Ok(Model {
            inner: Arc::new(check(py, m)?),
        })
    }

    /// Writes the model: `.h5` / `.hdf5` as BFM 2017 / statismo (eos,
    /// Scalismo and h5py read it), any other name in the native `.npz` format.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let m = self.inner.clone();
        let r = py.detach(|| m.save_as(&path));
        check(py, r)
    }

    /// Builds a model from registered faces in one topology: `faces[i]` a
    /// Mesh or an (n, 3) float64 array, `identities[i]` who it is,
    /// `expressions[i]` which expression (`"neutral"` exactly once per
    /// identity). Components: at most `identity_components` and
    /// `expression_components` (40 + 40, the paper's). `alignment`: `"none"`
    /// (the faces share a frame), `"rigid"` or `"similarity"` (Procrustes).
    /// `colours`: per face an (n, 3) array of vertex colours in [0, 1] or
    /// None (Mesh faces bring their own); a colour PCA of at most
    /// `colour_components` is learnt from the coloured neutral faces when
    /// there are two or more.
    #[staticmethod]
    #[pyo3(signature = (faces, identities, expressions, triangles, landmarks, identity_components=40, expression_components=40, alignment="none", colours=None, colour_components=40))]
    #[allow(clippy::too_many_arguments)]
    fn build(
        py: Python<'_>,
        faces: Vec<Bound<'_, PyAny>>,
        identities: Vec<String>,
        expressions: Vec<String>,
        triangles: &Bound<'_, PyAny>,
        landmarks: &Bound<'_, PyAny>,
        identity_components: usize,
        expression_components: usize,
        alignment: &str,
        colours: Option<Vec<Option<Bound<'_, PyAny>>>>,
        colour_components: usize,
    ) -> PyResult<Model> {
        if faces.len() != identities.len() || faces.len() != expressions.len() {
            return Err(PyValueError::new_err(format!(
                "{} faces, {} identities and {} expressions: one of each per face",
                faces.len(),
                identities.len(),
                expressions.len()
            )));
        }
        // Per face, its vertex colours (an (n, 3) array in [0, 1], or None);
        // a Mesh face with colours brings its own.
        let mut face_colours: Vec<Option<Vec<[f64; 3]>>> = vec![None; faces.len()];
        if let Some(c) = &colours {
            if c.len() != faces.len() {
                return Err(PyValueError::new_err(format!(
                    "{} colour arrays for {} faces: one (or None) per face",
                    c.len(),
                    faces.len()
                )));
            }
            for (i, entry) in c.iter().enumerate() {
                if let Some(a) = entry {
                    let p = points(a, &format!("colours[{i}]"), false)?;
                    face_colours[i] = Some(p.iter().map(|q| [q.x, q.y, q.z]).collect());
                }
            }
        }
        for (i, f) in faces.iter().enumerate() {
            if let (Ok(m), None) = (f.cast::<Mesh>(), &face_colours[i]) {
                face_colours[i] = m
                    .get()
                    .inner
                    .colors
                    .as_ref()
                    .map(|c| c.iter().map(|&k| morphface::mesh::rgb_unit(k)).collect());
            }
        }
        let mut shapes = Vec::with_capacity(faces.len());
        for (i, f) in faces.iter().enumerate() {
            let p = match f.cast::<Mesh>() {
                Ok(m) => m.get().inner.positions.clone(),
                Err(_) => points(f, &format!("faces[{i}]"), false)?,
            };
            if p.len() != shapes.first().map_or(p.len(), |s: &Vec<Point3<f64>>| s.len()) {
                return Err(PyValueError::new_err(format!(
                    "faces[{i}] has {} vertices, faces[0] {}: all faces must share one topology",
                    p.len(),
                    shapes[0].len()
                )));
            }
            shapes.push(p);
        }
        let n = shapes.first().map_or(0, |s| s.len());
        let flat = indices(triangles, "triangles", 3, n.max(1))?;
        let triangles: Vec<[u32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let landmarks = indices(landmarks, "landmarks", 0, n.max(1))?;
        let alignment = match alignment {
            "none" => morphface::model::Alignment::None,
            "rigid" => morphface::model::Alignment::Rigid,
            "similarity" => morphface::model::Alignment::Similarity,
            other => {
                return Err(PyValueError::new_err(format!(
                    "alignment must be 'none', 'rigid' or 'similarity', got '{other}'"
                )));
            }
        };
        let training: Vec<TrainingFace> = identities
            .into_iter()
            .zip(expressions)
            .map(|(identity, expression)| TrainingFace { identity, expression })
            .collect();
        let options = BuildOptions {
            identity: Truncation::Count(identity_components),
            expression: Truncation::Count(expression_components),
            colour: Truncation::Count(colour_components),
            alignment,
            ..BuildOptions::default()
        };
        if face_colours.iter().flatten().any(|c| c.len() != n) {
            return Err(PyValueError::new_err("every colour array needs one row per vertex"));
        }
        let built = py.detach(|| {
            let load = |i: usize| Ok(shapes[i].clone());
            let (mut model, report) = morphface::model::build_model(&training, &load, triangles, landmarks, &options)?;
            if colour_components > 0 {
                let load_colour = |i: usize| Ok(face_colours[i].clone());
                if let Some((c, _)) = morphface::model::build::build_colour_model(&training, &load_colour, &options)? {
                    model.colour = Some(c);
                }
            }
            Ok::<_, morphface::model::morphable::ModelError>((model, report))
        });
        let (model, _) = check(py, built)?;
        Ok(Model { inner: Arc::new(model) })
    }

    #[getter]
    fn vertex_count(&self) -> usize {
        self.inner.vertex_count()
    }

    #[getter]
    fn identity_components(&self) -> usize {
        self.inner.identity.components()
    }

    #[getter]
    fn expression_components(&self) -> usize {
        self.inner.expression.components()
    }

    /// Components of the colour model (None: the model has no colour).
    #[getter]
    fn colour_components(&self) -> Option<usize> {
        self.inner.colour.as_ref().map(|c| c.components())
    }

    /// The per-vertex colour (an (n, 3) array, RGB in [0, 1], not clamped)
    /// of colour coefficients `coefficients` (standard deviations; missing
    /// ones 0, None: the mean colour). Raises when the model has no colour.
    #[pyo3(signature = (coefficients=None))]
    fn colour<'py>(&self, py: Python<'py>, coefficients: Option<Vec<f64>>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let c = morphface::model::Coefficients {
            colour: coefficients.unwrap_or_default(),
            ..Default::default()
        };
        let rgb = check(py, self.inner.colour_instance(&c))?
            .ok_or_else(|| PyValueError::new_err("the model has no colour model"))?;
        let p: Vec<Point3<f64>> = rgb.iter().map(|c| Point3::new(c[0], c[1], c[2])).collect();
        Ok(points_array(py, &p))
    }

    /// Colour coefficients fitted to `colours` (an (n, 3) array in [0, 1])
    /// at the vertices `observed` (all when None), under the model's prior.
    #[pyo3(signature = (colours, observed=None))]
    fn fit_colour<'py>(
        &self,
        py: Python<'py>,
        colours: &Bound<'_, PyAny>,
        observed: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let rgb: Vec<[f64; 3]> = points(colours, "colours", false)?
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect();
        let observed = match observed {
            Some(o) => Some(indices(o, "observed", 0, self.inner.vertex_count())?),
            None => None,
        };
        let fit = check(
            py,
            morphface::model::fit::fit_colour(&self.inner, &rgb, observed.as_deref(), None),
        )?;
        Ok(fit.coefficients.into_pyarray(py))
    }

    /// Standard deviation of each identity component (data units).
    #[getter]
    fn identity_sd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.identity.standard_deviations().into_pyarray(py)
    }

    #[getter]
    fn expression_sd<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.expression.standard_deviations().into_pyarray(py)
    }

    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        triangles_array(py, &self.inner.triangles)
    }

    #[getter]
    fn landmarks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let v: Vec<i64> = self.inner.landmarks.iter().map(|&v| i64::from(v)).collect();
        v.into_pyarray(py)
    }

    /// The face of the given coefficients (missing ones are 0; none: the
    /// mean face), or of random ones drawn from the model's distribution
    /// with `seed`.
    #[pyo3(signature = (identity=None, expression=None, seed=None))]
    fn sample(
        &self,
        py: Python<'_>,
        identity: Option<Vec<f64>>,
        expression: Option<Vec<f64>>,
        seed: Option<u64>,
    ) -> PyResult<Mesh> {
        let c = match seed {
            Some(s) if identity.is_none() && expression.is_none() => self.inner.random_coefficients(s),
            Some(_) => {
                return Err(PyValueError::new_err("give coefficients or a seed, not both"));
            }
            None => coefficients(&self.inner, identity, expression)?,
        };
        Ok(Mesh {
            inner: Arc::new(check(py, self.inner.mesh(&c))?),
        })
    }

    /// Fits the model to a face in its topology (a Mesh or (n, 3) float64
    /// array), using the vertices `observed` (indices; all when None): the
    /// posterior mean coefficients and the whole face reconstructed, with
    /// each vertex's posterior standard deviation. `rigid` also fits a
    /// similarity from the model's frame; `robust` down-weights outliers;
    /// `noise_sd` (data units) is estimated when None.
    #[pyo3(signature = (face, observed=None, *, rigid=false, robust=false, noise_sd=None, identity_components=None, expression_components=None))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        &self,
        py: Python<'_>,
        face: &Bound<'_, PyAny>,
        observed: Option<&Bound<'_, PyAny>>,
        rigid: bool,
        robust: bool,
        noise_sd: Option<f64>,
        identity_components: Option<usize>,
        expression_components: Option<usize>,
    ) -> PyResult<ModelFit> {
        let n = self.inner.vertex_count();
        let positions = match face.cast::<Mesh>() {
            Ok(m) => m.get().inner.positions.clone(),
            Err(_) => points(face, "face", false)?,
        };
        if positions.len() != n {
            return Err(PyValueError::new_err(format!(
                "the face has {} vertices, the model {n}",
                positions.len()
            )));
        }
        let observed = observed.map(|o| indices(o, "observed", 0, n)).transpose()?;
        if let Some(s) = noise_sd {
            if !(s.is_finite() && s > 0.0) {
                return Err(PyValueError::new_err(format!("noise_sd must be positive, got {s}")));
            }
        }
        let options = FitOptions {
            identity_components,
            expression_components,
            noise_sd,
            rigid,
            robust,
            ..FitOptions::default()
        };
        let model = self.inner.clone();
        let fit = py.detach(|| morphface::model::fit_mesh(&model, &positions, observed.as_deref(), &options));
        let fit = check(py, fit)?;
        let mesh = TriMesh::new(fit.positions, self.inner.triangles.clone());
        let pose = matrix4(py, &fit.pose).unbind();
        Ok(ModelFit {
            identity: fit.coefficients.identity.into_pyarray(py).unbind(),
            expression: fit.coefficients.expression.into_pyarray(py).unbind(),
            mesh: Mesh { inner: Arc::new(mesh) },
            vertex_sd: fit.vertex_sd.into_pyarray(py).unbind(),
            noise_sd: fit.noise_sd,
            pose,
        })
    }

    /// Reconstructs the whole face from the vertices `observed` only (the
    /// paper's occlusion application): `fit` with the observed indices
    /// required. The result's `vertex_sd` is large where nothing was seen.
    #[pyo3(signature = (face, observed, *, rigid=false, robust=false, noise_sd=None))]
    fn reconstruct(
        &self,
        py: Python<'_>,
        face: &Bound<'_, PyAny>,
        observed: &Bound<'_, PyAny>,
        rigid: bool,
        robust: bool,
        noise_sd: Option<f64>,
    ) -> PyResult<ModelFit> {
        self.fit(py, face, Some(observed), rigid, robust, noise_sd, None, None)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model({} vertices, {} identity + {} expression components)",
            self.inner.vertex_count(),
            self.inner.identity.components(),
            self.inner.expression.components()
        )
    }
}

/// What `register` returns: the template in correspondence with the scan.
#[pyclass(module = "morphface._core", frozen, get_all)]
struct Registration {
    /// The template's topology in the scan's frame and units.
    mesh: Mesh,
    /// Per template vertex: whether it found a valid scan point (the paper's v_corresp).
    corresponded: Py<PyArray1<bool>>,
    /// Per template vertex: the distance to the scan surface (scan units).
    distances: Py<PyArray1<f64>>,
    /// The scan landmarks used (given or detected), (68, 3), NaN where missing.
    landmarks: Py<PyArray2<f64>>,
    /// The similarity that took the template onto the scan, 4 x 4.
    alignment: Py<PyArray2<f64>>,
    /// Quality metrics (feature-point and point-to-surface error, % IOD, flipped triangles).
    metrics: Py<PyAny>,
    /// Seconds per stage.
    timings: Py<PyAny>,
    /// How the landmarks were found (None when they were given).
    detection: Py<PyAny>,
    /// The factor put on the landmark weights (below 1 for noisy landmarks).
    landmark_trust: f64,
    /// Whether a shape prior was used.
    used_prior: bool,
}

enum PriorChoice {
    Auto,
    None,
    File(PathBuf),
    Model(Arc<MorphableModel>),
}

fn prior_choice(prior: &Bound<'_, PyAny>) -> PyResult<PriorChoice> {
    if let Ok(m) = prior.cast::<Model>() {
        return Ok(PriorChoice::Model(m.get().inner.clone()));
    }
    if let Ok(s) = prior.extract::<String>() {
        return Ok(match s.as_str() {
            "auto" => PriorChoice::Auto,
            "none" => PriorChoice::None,
            _ => PriorChoice::File(PathBuf::from(s)),
        });
    }
    if let Ok(p) = prior.extract::<PathBuf>() {
        return Ok(PriorChoice::File(p));
    }
    Err(PyTypeError::new_err(
        "prior must be 'auto' (or None), 'none', a file path or a morphface.Model",
    ))
}

/// The prior a choice means for `template`, as the command line reads
/// `--prior` (the registration itself refuses one of another topology).
fn resolve_prior(choice: PriorChoice, template: &CoreTemplate) -> Result<Option<ShapePrior>, FfiError> {
    Ok(match choice {
        PriorChoice::None => None,
        PriorChoice::Auto => ShapePrior::auto_for(&template.mesh)?,
        PriorChoice::File(path) => Some(ShapePrior::load_any(&path)?),
        PriorChoice::Model(m) => Some(ShapePrior::from_model(&m)),
    })
}

/// Landmarks as the template needs them: (count, 3) float64 with NaN rows
/// for missing ones, or the 51 inner iBUG points (filled up to 68).
fn scan_landmarks(obj: &Bound<'_, PyAny>, count: usize) -> PyResult<Vec<Point3<f64>>> {
    let mut p = points(obj, "landmarks", true)?;
    if count == morphface::face::LANDMARKS {
        if let Some(full) = morphface::face::to_68(&p) {
            p = full;
        }
    }
    if p.len() != count {
        return Err(PyValueError::new_err(format!(
            "{} landmarks given, the template has {count} (iBUG-68 order, NaN rows for missing ones)",
            p.len()
        )));
    }
    Ok(p)
}

/// Registers the template onto `scan`, as `morphface register` does (the
/// scan repaired first unless `repair` is false). Landmarks: (68, 3) in the
/// scan's frame and units (NaN rows for missing ones), or None to find them.
#[pyfunction]
#[pyo3(signature = (scan, landmarks=None, template=None, prior=None, *, method="laplacian", scan_resolution=Some(0.6), repair=true, clean_distance_iod=Some(0.35), back_shell=true, mouth_curve=false, progress=None))]
#[allow(clippy::too_many_arguments)]
fn register(
    py: Python<'_>,
    scan: &Bound<'_, PyAny>,
    landmarks: Option<&Bound<'_, PyAny>>,
    template: Option<&Template>,
    prior: Option<&Bound<'_, PyAny>>,
    method: &str,
    scan_resolution: Option<f64>,
    repair: bool,
    clean_distance_iod: Option<f64>,
    back_shell: bool,
    mouth_curve: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Registration> {
    let template = match template {
        Some(t) => t.inner.clone(),
        None => Arc::new(check(py, CoreTemplate::default_ict())?),
    };
    let choice = match prior {
        Some(p) => prior_choice(p)?,
        None => PriorChoice::Auto,
    };
    let given = landmarks
        .filter(|l| !l.is_none())
        .map(|l| scan_landmarks(l, template.landmarks.len()))
        .transpose()?;
    let method = match method {
        "laplacian" => Method::Laplacian,
        "nicp" => Method::Nicp,
        other => {
            return Err(PyValueError::new_err(format!(
                "method must be 'laplacian' or 'nicp', got '{other}'"
            )));
        }
    };
    let options = RegistrationOptions {
        method,
        scan_resolution,
        clean_distance_iod,
        back_shell,
        mouth_curve,
        ..RegistrationOptions::default()
    };
    let scan = as_mesh(py, scan, "scan")?.inner;
    // The progress callback runs on this thread with the GIL taken back for
    // it; a KeyboardInterrupt (or any exception it raises) cancels the
    // registration, and is raised once the library has unwound.
    let mut pending: Option<PyErr> = None;
    let result = py.detach(|| {
        let prior = resolve_prior(choice, &template)?;
        let mut repaired;
        let scan: &TriMesh = if repair {
            repaired = (*scan).clone();
            morphface::mesh::repair::repair(&mut repaired, &Default::default())?;
            &repaired
        } else {
            &scan
        };
        let detection_options = DetectionOptions::default();
        let lm = match &given {
            Some(p) => ScanLandmarks::Given(p),
            None => ScanLandmarks::Detected(&detection_options),
        };
        let mut on_progress = |fraction: f64| -> bool {
            Python::attach(|py| {
                if let Err(e) = py.check_signals() {
                    pending = Some(e);
                    return false;
                }
                if let Some(cb) = &progress {
                    match cb.call1(py, (fraction,)) {
                        Ok(r) => !matches!(r.extract::<bool>(py), Ok(false)),
                        Err(e) => {
                            pending = Some(e);
                            false
                        }
                    }
                } else {
                    true
                }
            })
        };
        let input = RegistrationInput::new(&template, scan, lm)
            .with_prior(prior.as_ref())
            .with_options(options)
            .with_progress(&mut on_progress);
        let used_prior = input.prior.is_some();
        Ok::<_, FfiError>((morphface::register::register(input)?, used_prior))
    });
    if let Some(e) = pending {
        return Err(e);
    }
    // A Ctrl-C after the last progress check is raised here, from this
    // call, rather than at whatever bytecode the interpreter runs next.
    py.check_signals()?;
    let (r, used_prior) = check(py, result)?;
    let detection = match &r.detection {
        Some(d) => to_dict(py, d)?.unbind(),
        None => py.None(),
    };
    let (metrics, timings) = (to_dict(py, &r.metrics)?.unbind(), to_dict(py, &r.timings)?.unbind());
    // The per-vertex arrays move into numpy as they are (no copy).
    Ok(Registration {
        corresponded: r.corresponded.into_pyarray(py).unbind(),
        distances: r.distances.into_pyarray(py).unbind(),
        landmarks: points_array(py, &r.landmarks).unbind(),
        alignment: matrix4(py, &r.alignment).unbind(),
        metrics,
        timings,
        detection,
        landmark_trust: r.landmark_trust,
        used_prior,
        mesh: Mesh {
            inner: Arc::new(r.mesh),
        },
    })
}

/// Landmarks (68, 3) and a confidence per landmark.
type PointsAndConfidence<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// Finds the face in a scan (any pose and unit) and returns its 68 iBUG
/// landmarks, (68, 3) float64 in the scan's frame and units, NaN where the
/// scan does not show one, and a confidence in [0, 1] per landmark. The
/// scan is repaired first, as `morphface landmarks` does.
#[pyfunction]
#[pyo3(signature = (scan, prior="auto"))]
fn landmarks<'py>(py: Python<'py>, scan: &Bound<'_, PyAny>, prior: &str) -> PyResult<PointsAndConfidence<'py>> {
    let choice = match prior {
        "auto" => PriorChoice::Auto,
        "none" => PriorChoice::None,
        path => PriorChoice::File(PathBuf::from(path)),
    };
    let scan = as_mesh(py, scan, "scan")?.inner;
    let found = py.detach(|| {
        let template = CoreTemplate::default_ict()?;
        let prior = resolve_prior(choice, &template)?;
        let mut repaired = (*scan).clone();
        morphface::mesh::repair::repair(&mut repaired, &Default::default())?;
        Ok::<_, FfiError>(morphface::register::detect::detect_landmarks(
            &template,
            prior.as_ref(),
            &repaired,
            &DetectionOptions::default(),
        )?)
    });
    let d = check(py, found)?;
    Ok((points_array(py, &d.landmarks), d.confidence.into_pyarray(py)))
}

/// The core library's version, as the C ABI reports it (`mf_version_string`).
#[pyfunction]
fn version() -> String {
    // SAFETY: a static NUL-terminated string.
    unsafe { std::ffi::CStr::from_ptr(morphface::ffi::version::mf_version_string()) }
        .to_string_lossy()
        .into_owned()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Mesh>()?;
    m.add_class::<Template>()?;
    m.add_class::<Model>()?;
    m.add_class::<ModelFit>()?;
    m.add_class::<Registration>()?;
    m.add_function(wrap_pyfunction!(register, m)?)?;
    m.add_function(wrap_pyfunction!(landmarks, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
