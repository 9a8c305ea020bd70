//! The two-PCA morphable model of the paper's section 4: a mean face, an
//! identity subspace learnt from neutral faces and an expression subspace
//! learnt from expression-minus-neutral offsets, on one mesh topology:
//!
//! `S = mean + U_id diag(σ_id) α_id + (mean_exp + U_exp diag(σ_exp) α_exp)`
//!
//! Coefficients are in standard-deviation units (α ~ N(0, I) under the
//! model), bases have orthonormal columns, variances are per component.
//! The expression subspace's mean offset is zero by default (see
//! [`ExpressionOrigin`](super::build::ExpressionOrigin)), so α_exp = 0 is
//! the neutral face of identity α_id. Units are those of the training
//! meshes (the ICT import is in centimetres).
//!
//! An optional third PCA, of per-vertex colour (the paper's future work),
//! `C = mean_col + U_col diag(σ_col) α_col`, RGB in [0, 1] per vertex
//! (linear in the file's 8-bit values: 0 is 0, 1 is 255), learnt from the
//! neutral faces' colours: albedo belongs to the identity, not the expression.
//!
//! The native file is a NumPy `.npz` archive (format version
//! [`FORMAT_VERSION`]) with these arrays, `n` vertices, `d = 3n`:
//!
//! | array | shape | dtype | meaning |
//! |---|---|---|---|
//! | `format_version` | (1,) | i64 | newer versions are refused |
//! | `mean` | (n, 3) | f64 | mean neutral face |
//! | `identity_basis` | (k_id, n, 3) | f32 | orthonormal directions |
//! | `identity_variance` | (k_id,) | f64 | eigenvalues |
//! | `identity_noise_variance` | (1,) | f64 | PPCA noise variance |
//! | `expression_mean` | (n, 3) | f64 | mean offset (zeros: origin at neutral) |
//! | `expression_basis` | (k_exp, n, 3) | f32 | orthonormal directions |
//! | `expression_variance` | (k_exp,) | f64 | eigenvalues |
//! | `expression_noise_variance` | (1,) | f64 | PPCA noise variance |
//! | `triangles` | (f, 3) | i64 | shared topology |
//! | `landmarks` | (l,) | i64 | landmark vertex indices (iBUG 68 for ICT) |
//! | `expression_labels` | (e,) | unicode | expressions of the training set |
//! | `provenance` | (1,) | unicode | how the model was made |
//! | `colour_mean` | (n, 3) | f64 | optional: mean colour, RGB in [0, 1] |
//! | `colour_basis` | (k_col, n, 3) | f32 | optional: orthonormal directions |
//! | `colour_variance` | (k_col,) | f64 | optional: eigenvalues |
//! | `colour_noise_variance` | (1,) | f64 | optional: PPCA noise variance |
//!
//! The colour arrays are absent from models without colour; readers that
//! predate them ignore them.
//!
//! Bases are stored as f32 (the precision of the meshes they come from) and
//! re-orthonormalised in f64 on load.

use super::ict::IctModel;
use crate::io::IoError;
use crate::io::npz::{NpyData, has_array, read_array, read_strings, write_npz};
use crate::mesh::{TriMesh, rgba_from_unit};
use faer::{Mat, MatRef};
use nalgebra::Point3;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::path::Path;

/// The native file's format version; files with a larger one are refused.
pub const FORMAT_VERSION: i64 = 1;

/// Why a model could not be built, read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error("training set: {0}")]
    Training(String),
    #[error("the mesh has {got} vertices, the model {expected}")]
    VertexCount { got: usize, expected: usize },
    #[error("{what}: {got} coefficients given, the model has {max}")]
    TooManyCoefficients { what: &'static str, got: usize, max: usize },
    #[error("model file format version {found} is newer than this library's {supported}; upgrade morphface")]
    NewerVersion { found: i64, supported: i64 },
    #[error("invalid argument: {0}")]
    Invalid(String),
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// One PCA subspace: `x = mean + basis diag(sqrt(variances)) α`.
#[derive(Clone, Debug)]
pub struct Subspace {
    /// Mean, `d = 3n` values (x, y, z per vertex).
    pub mean: Vec<f64>,
    /// Orthonormal directions, `d × k`, column-major (component `j` is
    /// `basis[j d .. (j + 1) d]`).
    pub basis: Vec<f64>,
    /// Variance along each direction (eigenvalues of the sample covariance), descending.
    pub variances: Vec<f64>,
    /// Probabilistic PCA noise variance: the mean variance per coordinate
    /// left outside the kept components (0 when unknown).
    pub noise_variance: f64,
}

impl Subspace {
    /// A subspace with no components around `mean`.
    pub fn empty(mean: Vec<f64>) -> Subspace {
        Subspace {
            mean,
            basis: Vec::new(),
            variances: Vec::new(),
            noise_variance: 0.0,
        }
    }

    /// Coordinates per sample (`3n`).
    pub fn dimension(&self) -> usize {
        self.mean.len()
    }

    pub fn components(&self) -> usize {
        self.variances.len()
    }

    /// Direction `j` (unit length).
    pub fn direction(&self, j: usize) -> &[f64] {
        let d = self.dimension();
        &self.basis[j * d..(j + 1) * d]
    }

    /// The basis as a `d × k` matrix view.
    pub fn basis_matrix(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.basis, self.dimension(), self.components())
    }

    /// Standard deviations `sqrt(variances)`.
    pub fn standard_deviations(&self) -> Vec<f64> {
        self.variances.iter().map(|v| v.max(0.0).sqrt()).collect()
    }

    /// Keeps the first `k` components; the dropped variance joins the noise variance.
    pub fn truncate(&mut self, k: usize) {
        if k >= self.components() {
            return;
        }
        let d = self.dimension() as f64;
        let dropped: f64 = self.variances[k..].iter().sum();
        let remaining = (d - k as f64).max(1.0);
        let old = self.noise_variance * (d - self.components() as f64).max(0.0);
        self.noise_variance = (old + dropped) / remaining;
        self.variances.truncate(k);
        self.basis.truncate(k * self.dimension());
    }

    /// Adds `basis diag(σ) α` to `out` (`α` may be shorter than the component count).
    pub fn add_combination(&self, alpha: &[f64], out: &mut [f64]) {
        let sd = self.standard_deviations();
        for (j, &a) in alpha.iter().enumerate() {
            if a != 0.0 {
                let s = a * sd[j];
                out.iter_mut().zip(self.direction(j)).for_each(|(o, &u)| *o += s * u);
            }
        }
    }

    /// Coefficients (standard-deviation units) of the orthogonal projection of `x`.
    pub fn project(&self, x: &[f64]) -> Vec<f64> {
        let sd = self.standard_deviations();
        (0..self.components())
            .map(|j| {
                let dot: f64 = self
                    .direction(j)
                    .iter()
                    .zip(x.iter().zip(&self.mean))
                    .map(|(u, (a, m))| u * (a - m))
                    .sum();
                if sd[j] > 0.0 { dot / sd[j] } else { 0.0 }
            })
            .collect()
    }

    /// Re-orthonormalises the basis (thin QR in f64), keeping each direction's sign.
    pub(crate) fn orthonormalise(&mut self) -> Result<(), ModelError> {
        let (d, k) = (self.dimension(), self.components());
        if k == 0 {
            return Ok(());
        }
        let a = Mat::<f64>::from_fn(d, k, |i, j| self.basis[j * d + i]);
        let qr = a.qr();
        let q = qr.compute_thin_Q();
        let r = qr.thin_R();
        for j in 0..k {
            let sign = if r[(j, j)] < 0.0 { -1.0 } else { 1.0 };
            if r[(j, j)].abs() < 1e-6 {
                return Err(ModelError::Numerical(format!(
                    "basis direction {j} is not independent of the others"
                )));
            }
            for i in 0..d {
                self.basis[j * d + i] = sign * q[(i, j)];
            }
        }
        Ok(())
    }
}

/// Identity, expression and colour coefficients, in standard-deviation units.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Coefficients {
    pub identity: Vec<f64>,
    pub expression: Vec<f64>,
    /// Colour coefficients (empty: the mean colour; models without colour
    /// take none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub colour: Vec<f64>,
}

impl Coefficients {
    /// `(1 − t) self + t other`, component by component (missing ones are 0):
    /// blends and interpolations of faces, identities or expressions.
    pub fn lerp(&self, other: &Coefficients, t: f64) -> Coefficients {
        let mix = |a: &[f64], b: &[f64]| -> Vec<f64> {
            (0..a.len().max(b.len()))
                .map(|i| {
                    let (x, y) = (a.get(i).copied().unwrap_or(0.0), b.get(i).copied().unwrap_or(0.0));
                    (1.0 - t) * x + t * y
                })
                .collect()
        };
        Coefficients {
            identity: mix(&self.identity, &other.identity),
            expression: mix(&self.expression, &other.expression),
            colour: mix(&self.colour, &other.colour),
        }
    }

    /// This face's expression on `identity`'s face (expression transfer;
    /// the colour, a property of the person, comes with the identity).
    pub fn with_identity_of(&self, identity: &Coefficients) -> Coefficients {
        Coefficients {
            identity: identity.identity.clone(),
            expression: self.expression.clone(),
            colour: identity.colour.clone(),
        }
    }
}

/// The two-PCA morphable model (see the module documentation).
#[derive(Clone, Debug)]
pub struct MorphableModel {
    /// Identity subspace; its mean is the mean neutral face.
    pub identity: Subspace,
    /// Expression subspace of offsets from the neutral face.
    pub expression: Subspace,
    pub triangles: Vec<[u32; 3]>,
    /// Landmark vertex indices (iBUG 68 order for the ICT import).
    pub landmarks: Vec<u32>,
    /// Names of the expressions in the training set.
    pub expression_labels: Vec<String>,
    /// Free text: source data, options, date.
    pub provenance: String,
    /// Per-vertex colour subspace (`3n` values, RGB in [0, 1]), when the
    /// model was built from coloured faces or read with one.
    pub colour: Option<Subspace>,
}

impl MorphableModel {
    pub fn vertex_count(&self) -> usize {
        self.identity.dimension() / 3
    }

    /// Checks that the parts agree with one another.
    pub fn validate(&self) -> Result<(), ModelError> {
        let d = self.identity.dimension();
        let bad = |m: String| Err(ModelError::Invalid(m));
        if d == 0 || d % 3 != 0 {
            return bad(format!("the mean has {d} values, not a positive multiple of 3"));
        }
        let parts = [("identity", &self.identity), ("expression", &self.expression)];
        for (name, s) in parts.into_iter().chain(self.colour.as_ref().map(|c| ("colour", c))) {
            if s.dimension() != d {
                return bad(format!(
                    "the {name} mean has {} values, the identity mean {d}",
                    s.dimension()
                ));
            }
            if s.basis.len() != d * s.components() {
                return bad(format!(
                    "the {name} basis does not have {} components of {d} values",
                    s.components()
                ));
            }
            if s.variances.iter().any(|v| !v.is_finite() || *v < 0.0)
                || !s.noise_variance.is_finite()
                || s.noise_variance < 0.0
            {
                return bad(format!("the {name} variances must be finite and non-negative"));
            }
            if s.mean.iter().chain(&s.basis).any(|x| !x.is_finite()) {
                return bad(format!("the {name} subspace has a non-finite value"));
            }
        }
        let n = (d / 3) as u32;
        if self.triangles.iter().flatten().chain(&self.landmarks).any(|&i| i >= n) {
            return bad(format!("a triangle or landmark index is not one of the {n} vertices"));
        }
        Ok(())
    }

    /// The face with coefficients `c` (shorter vectors: the remaining coefficients are 0).
    pub fn instance(&self, c: &Coefficients) -> Result<Vec<Point3<f64>>, ModelError> {
        self.check_coefficients(c)?;
        let mut x = self.identity.mean.clone();
        x.iter_mut().zip(&self.expression.mean).for_each(|(a, b)| *a += b);
        self.identity.add_combination(&c.identity, &mut x);
        self.expression.add_combination(&c.expression, &mut x);
        Ok(to_points(&x))
    }

    fn check_coefficients(&self, c: &Coefficients) -> Result<(), ModelError> {
        let colour_max = self.colour.as_ref().map_or(0, Subspace::components);
        for (what, got, max) in [
            ("identity", c.identity.len(), self.identity.components()),
            ("expression", c.expression.len(), self.expression.components()),
            ("colour", c.colour.len(), colour_max),
        ] {
            if got > max {
                return Err(ModelError::TooManyCoefficients { what, got, max });
            }
        }
        if c.identity
            .iter()
            .chain(&c.expression)
            .chain(&c.colour)
            .any(|x| !x.is_finite())
        {
            return Err(ModelError::Invalid("a coefficient is not finite".into()));
        }
        Ok(())
    }

    /// The per-vertex colour (RGB in [0, 1], not clamped) of coefficients
    /// `c.colour`, or `None` when the model has no colour.
    pub fn colour_instance(&self, c: &Coefficients) -> Result<Option<Vec<[f64; 3]>>, ModelError> {
        self.check_coefficients(c)?;
        Ok(self.colour.as_ref().map(|s| {
            let mut x = s.mean.clone();
            s.add_combination(&c.colour, &mut x);
            x.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect()
        }))
    }

    /// [`instance`](Self::instance) as a mesh, with vertex colours when the model has colour.
    pub fn mesh(&self, c: &Coefficients) -> Result<TriMesh, ModelError> {
        let mut mesh = TriMesh::new(self.instance(c)?, self.triangles.clone());
        mesh.colors = self
            .colour_instance(c)?
            .map(|rgb| rgb.iter().map(|&v| rgba_from_unit(v)).collect());
        Ok(mesh)
    }

    /// The landmark positions of the face with coefficients `c`.
    pub fn landmark_positions(&self, c: &Coefficients) -> Result<Vec<Point3<f64>>, ModelError> {
        let p = self.instance(c)?;
        Ok(self.landmarks.iter().map(|&v| p[v as usize]).collect())
    }

    /// Random coefficients from the model's distribution (N(0, 1) each),
    /// reproducible for a seed.
    pub fn random_coefficients(&self, seed: u64) -> Coefficients {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut draw = |k: usize| -> Vec<f64> { (0..k).map(|_| StandardNormal.sample(&mut rng)).collect() };
        let identity = draw(self.identity.components());
        let expression = draw(self.expression.components());
        // Drawn last: a model's shape samples do not change with its colour.
        let colour = draw(self.colour.as_ref().map_or(0, Subspace::components));
        Coefficients {
            identity,
            expression,
            colour,
        }
    }

    /// Keeps the first `identity` and `expression` components.
    pub fn truncate(&mut self, identity: usize, expression: usize) {
        self.identity.truncate(identity);
        self.expression.truncate(expression);
    }

    /// The ICT face model as a morphable model: its neutral face as the
    /// mean; its identity modes (weights ~ N(0, 1)) turned into orthonormal
    /// directions and variances by a thin SVD, which represents exactly the
    /// same distribution; its expression blendshapes likewise, taking each
    /// blendshape weight as N(0, `expression_sd`²) (the blendshapes have no
    /// distribution of their own: this spans exactly their space). Units:
    /// centimetres, as the ICT model.
    pub fn from_ict(ict: &IctModel, expression_sd: f64) -> Result<MorphableModel, ModelError> {
        if !(expression_sd.is_finite() && expression_sd > 0.0) {
            return Err(ModelError::Invalid(format!(
                "expression_sd must be positive, got {expression_sd}"
            )));
        }
        let mean: Vec<f64> = ict.neutral.positions.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let d = mean.len();
        let from_modes = |modes: &[Vec<f32>], sd: f64, centre_mean: Vec<f64>| -> Result<Subspace, ModelError> {
            let a = Mat::<f64>::from_fn(d, modes.len(), |i, j| modes[j][i] as f64 * sd);
            let svd = a
                .thin_svd()
                .map_err(|e| ModelError::Numerical(format!("SVD of the ICT modes: {e:?}")))?;
            let s = svd.S().column_vector();
            let k = (0..modes.len()).filter(|&j| s[j] > 1e-9 * s[0]).count();
            let u = svd.U();
            let mut basis = Vec::with_capacity(d * k);
            for j in 0..k {
                basis.extend((0..d).map(|i| u[(i, j)]));
            }
            Ok(Subspace {
                mean: centre_mean,
                basis,
                variances: (0..k).map(|j| s[j] * s[j]).collect(),
                noise_variance: 0.0,
            })
        };
        Ok(MorphableModel {
            identity: from_modes(&ict.identity, 1.0, mean)?,
            expression: from_modes(&ict.expressions, expression_sd, vec![0.0; d])?,
            triangles: ict.neutral.triangles.clone(),
            landmarks: ict.landmarks.clone(),
            expression_labels: ict.expression_names.clone(),
            provenance: format!(
                "ICT Face Model (USC ICT, MIT licence): {} identity modes, {} expression blendshapes taken as N(0, {expression_sd}²) weights; centimetres",
                ict.identity.len(),
                ict.expressions.len()
            ),
            colour: None,
        })
    }

    /// Writes the native `.npz` file (atomically: a failed write leaves no file).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        self.validate()?;
        let n = self.vertex_count() as u64;
        let triangles: Vec<i64> = self.triangles.iter().flatten().map(|&i| i as i64).collect();
        let landmarks: Vec<i64> = self.landmarks.iter().map(|&i| i as i64).collect();
        let provenance = [self.provenance.clone()];
        // Each subspace as `{prefix}_basis`, `_variance`, `_noise_variance`
        // (what `load` reads back by prefix); the means are named apart.
        let subspaces: Vec<(&str, &Subspace)> = [("identity", &self.identity), ("expression", &self.expression)]
            .into_iter()
            .chain(self.colour.as_ref().map(|c| ("colour", c)))
            .collect();
        let names: Vec<[String; 3]> = subspaces
            .iter()
            .map(|(p, _)| {
                [
                    format!("{p}_basis"),
                    format!("{p}_variance"),
                    format!("{p}_noise_variance"),
                ]
            })
            .collect();
        let bases: Vec<Vec<f32>> = subspaces
            .iter()
            .map(|(_, s)| s.basis.iter().map(|&x| x as f32).collect())
            .collect();
        let mut arrays = vec![
            ("format_version", vec![1], NpyData::I64(&[FORMAT_VERSION])),
            ("mean", vec![n, 3], NpyData::F64(&self.identity.mean)),
            ("expression_mean", vec![n, 3], NpyData::F64(&self.expression.mean)),
            (
                "triangles",
                vec![self.triangles.len() as u64, 3],
                NpyData::I64(&triangles),
            ),
            ("landmarks", vec![landmarks.len() as u64], NpyData::I64(&landmarks)),
            (
                "expression_labels",
                vec![self.expression_labels.len() as u64],
                NpyData::Str(&self.expression_labels),
            ),
            ("provenance", vec![1], NpyData::Str(&provenance)),
        ];
        if let Some(c) = &self.colour {
            arrays.push(("colour_mean", vec![n, 3], NpyData::F64(&c.mean)));
        }
        for (((_, s), [basis, variance, noise]), data) in subspaces.iter().zip(&names).zip(&bases) {
            let k = s.components() as u64;
            arrays.extend([
                (basis.as_str(), vec![k, n, 3], NpyData::F32(data)),
                (variance.as_str(), vec![k], NpyData::F64(&s.variances)),
                (
                    noise.as_str(),
                    vec![1],
                    NpyData::F64(std::slice::from_ref(&s.noise_variance)),
                ),
            ]);
        }
        write_npz(path.as_ref(), &arrays)?;
        Ok(())
    }

    /// Writes the model in the format its extension names: `.h5` / `.hdf5`
    /// as BFM 2017 / statismo ([`super::hdf5::export_bfm2017`]), anything
    /// else in the native format ([`MorphableModel::save`]); atomically either way.
    pub fn save_as(&self, path: impl AsRef<Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        if is_hdf5_path(path) {
            #[cfg(feature = "hdf5")]
            return super::hdf5::export_bfm2017(self, path);
            #[cfg(not(feature = "hdf5"))]
            return Err(no_hdf5(path));
        }
        self.save(path)
    }

    /// Reads any model file the library knows by its extension: `.h5` /
    /// `.hdf5` as BFM 2017 / statismo ([`super::hdf5::import_bfm2017`]; an
    /// error naming the missing feature in builds without `hdf5`), anything
    /// else as the native format ([`MorphableModel::load`]).
    pub fn open(path: impl AsRef<Path>) -> Result<MorphableModel, ModelError> {
        let path = path.as_ref();
        if is_hdf5_path(path) {
            #[cfg(feature = "hdf5")]
            return super::hdf5::import_bfm2017(path);
            #[cfg(not(feature = "hdf5"))]
            return Err(no_hdf5(path));
        }
        MorphableModel::load(path)
    }

    /// Reads a native model file (see the module documentation).
    pub fn load(path: impl AsRef<Path>) -> Result<MorphableModel, ModelError> {
        let path = path.as_ref();
        let get = |name: &str| read_array(path, name);
        let malformed = |name: &str, m: String| -> ModelError {
            ModelError::Io(IoError::malformed("model", format!("{}:{name}", path.display()), m))
        };
        let version = get("format_version")?;
        let found = version.data.first().copied().unwrap_or(0.0) as i64;
        if found > FORMAT_VERSION {
            return Err(ModelError::NewerVersion {
                found,
                supported: FORMAT_VERSION,
            });
        }
        let mean = get("mean")?;
        let d = mean.data.len();
        if d == 0 || mean.shape.len() != 2 || mean.shape[1] != 3 {
            return Err(malformed("mean", "expected a non-empty (n, 3) array".into()));
        }
        let subspace = |prefix: &str, mean: Vec<f64>| -> Result<Subspace, ModelError> {
            let basis = get(&format!("{prefix}_basis"))?;
            let variances = get(&format!("{prefix}_variance"))?.data;
            let noise = get(&format!("{prefix}_noise_variance"))?.data;
            if basis.data.len() != variances.len() * d {
                return Err(malformed(
                    prefix,
                    format!(
                        "{} basis values for {} components of {d}",
                        basis.data.len(),
                        variances.len()
                    ),
                ));
            }
            if mean.len() != d {
                return Err(malformed(
                    prefix,
                    format!("mean has {} values, expected {d}", mean.len()),
                ));
            }
            let mut s = Subspace {
                mean,
                basis: basis.data,
                variances,
                noise_variance: noise.first().copied().unwrap_or(0.0),
            };
            s.orthonormalise()?;
            Ok(s)
        };
        let identity = subspace("identity", mean.data)?;
        let expression = subspace("expression", get("expression_mean")?.data)?;
        let colour = if has_array(path, "colour_mean")? {
            Some(subspace("colour", get("colour_mean")?.data)?)
        } else {
            None
        };
        let index = |name: &str| -> Result<Vec<u32>, ModelError> {
            get(name)?
                .data
                .iter()
                .map(|&x| {
                    if x >= 0.0 && x < (d / 3) as f64 && x.fract() == 0.0 {
                        Ok(x as u32)
                    } else {
                        Err(malformed(name, format!("{x} is not a vertex index")))
                    }
                })
                .collect()
        };
        let tri = index("triangles")?;
        if tri.len() % 3 != 0 {
            return Err(malformed("triangles", "expected an (f, 3) array".into()));
        }
        let model = MorphableModel {
            identity,
            expression,
            triangles: tri.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            landmarks: index("landmarks")?,
            expression_labels: read_strings(path, "expression_labels")?,
            provenance: read_strings(path, "provenance")?.into_iter().next().unwrap_or_default(),
            colour,
        };
        model.validate()?;
        Ok(model)
    }
}

/// `[x0, y0, z0, x1, ...]` as points.
pub(crate) fn to_points(x: &[f64]) -> Vec<Point3<f64>> {
    x.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect()
}

/// Points as `[x0, y0, z0, x1, ...]`.
pub(crate) fn to_coordinates(p: &[Point3<f64>]) -> Vec<f64> {
    p.iter().flat_map(|q| [q.x, q.y, q.z]).collect()
}

/// `.h5` / `.hdf5`: the BFM 2017 / statismo format.
fn is_hdf5_path(path: &Path) -> bool {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    ext.eq_ignore_ascii_case("h5") || ext.eq_ignore_ascii_case("hdf5")
}

#[cfg(not(feature = "hdf5"))]
fn no_hdf5(path: &Path) -> ModelError {
    ModelError::Invalid(format!(
        "{}: BFM 2017 / HDF5 files need morphface built with its hdf5 feature (on by default)",
        path.display()
    ))
}
