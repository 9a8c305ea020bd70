//! The two-PCA morphable model: building, loading, saving, generating,
//! fitting and reconstructing.

use super::handle::{borrow, borrow_mut, destroy, give};
use super::mesh::mf_mesh;

use super::status::{
    FfiError, MF_ERROR_INVALID_ARGUMENT, MF_ERROR_NOT_CONVERGED, MF_ERROR_UNSUPPORTED, boundary, mf_status,
};
use super::versioned::{self, versioned};
use super::views::{OutArray, set_count};
use super::{c_path, out_ptr};
use crate::model::build::{
    BuildOptions, ExpressionOrigin, PcaMethod, TrainingFace, Truncation, build_colour_model, build_model,
};
use crate::model::fit::{FitOptions, ModelFit, fit_mesh};
use crate::model::morphable::{Coefficients, ModelError, MorphableModel};
use nalgebra::Point3;
use std::ffi::{CStr, c_char};

/// A morphable model: mean face, identity and expression subspaces,
/// triangles and landmark vertices. Read-only after creation: one model may
/// serve fits on several threads at once.
#[allow(non_camel_case_types)]
pub struct mf_model {
    pub(crate) model: MorphableModel,
}

/// A model fit: coefficients, the reconstructed face, per-vertex posterior
/// standard deviations, the pose.
#[allow(non_camel_case_types)]
pub struct mf_fit {
    fit: ModelFit,
    /// The face written out: the fit, or the blended reconstruction.
    positions: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
}

impl From<ModelError> for FfiError {
    fn from(e: ModelError) -> Self {
        let message = e.to_string();
        let status = match e {
            ModelError::Io(io) => FfiError::from(io).status,
            ModelError::NewerVersion { .. } => MF_ERROR_UNSUPPORTED,
            ModelError::Numerical(_) => MF_ERROR_NOT_CONVERGED,
            _ => MF_ERROR_INVALID_ARGUMENT,
        };
        FfiError::new(status, message)
    }
}

/// How the principal directions are computed.
#[allow(non_camel_case_types)]
pub type mf_pca_method = i32;
/// Exact while the faces fit in 2 GiB, randomized otherwise.
pub const MF_PCA_AUTO: mf_pca_method = 0;
/// Gram-matrix eigen decomposition (faces held in memory).
pub const MF_PCA_EXACT: mf_pca_method = 1;
/// Randomized SVD streaming the faces in blocks.
pub const MF_PCA_RANDOMIZED: mf_pca_method = 2;

/// Model building options; initialise with `mf_model_build_options_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_model_build_options {
    pub struct_size: u32,
    /// Components kept (at most; fewer when the data has fewer).
    pub identity_components: u32,
    pub expression_components: u32,
    /// When in (0, 1]: keep the fewest components retaining this fraction
    /// of the variance instead of the counts. 0: use the counts.
    pub retained_variance: f64,
    /// `MF_PCA_*`.
    pub method: mf_pca_method,
    /// 0: the expression subspace is centred at the zero offset (coefficients
    /// 0 = the neutral face); 1: at the mean offset (a plain PCA of the offsets).
    pub expression_centred_at_mean: i32,
    /// Procrustes alignment of the faces first: 0 none (they share a frame),
    /// 1 rigid, 2 similarity (one size, e.g. faces in different units).
    pub alignment: i32,
}

/// The defaults of `mf_model_build_options` (the whole structure of this version).
fn model_build_options_defaults() -> mf_model_build_options {
    mf_model_build_options {
        struct_size: std::mem::size_of::<mf_model_build_options>() as u32,
        identity_components: 40,
        expression_components: 40,
        retained_variance: 0.0,
        method: MF_PCA_AUTO,
        expression_centred_at_mean: 0,
        alignment: 0,
    }
}

/// Initialises `options` (`struct_size`: `sizeof(mf_model_build_options)` in the caller's header) with the defaults: 40 + 40 components, automatic method,
/// expression origin at the neutral face, no alignment.
///
/// # Safety
/// `options` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_build_options_init(
    options: *mut mf_model_build_options,
    struct_size: u32,
) -> mf_status {
    boundary(|| unsafe { versioned::init(options, struct_size, model_build_options_defaults()) })
}

/// Deprecated (until 1.0): `mf_model_build_options_init(options, sizeof *options)`, which
/// writes no more than the caller's structure holds.
///
/// # Safety
/// `options` NULL or writable for this version's `sizeof(mf_model_build_options)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_model_build_options_init(options, sizeof *options)")]
pub unsafe extern "C" fn mf_model_build_options_default(options: *mut mf_model_build_options) -> mf_status {
    unsafe { mf_model_build_options_init(options, std::mem::size_of::<mf_model_build_options>() as u32) }
}

unsafe fn c_text(p: *const c_char, name: &str) -> Result<String, FfiError> {
    if p.is_null() {
        return Err(FfiError::null(name));
    }
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map(str::to_string)
        .map_err(|_| FfiError::invalid(format!("'{name}' is not UTF-8")))
}

/// Builds a model from `count` registered meshes in one topology:
/// `identities[i]` names the person of mesh `i`, `expressions[i]` its
/// expression, `"neutral"` marking each identity's neutral face (exactly
/// one). `options` NULL means defaults. When at least two neutral meshes
/// have vertex colours, a colour PCA of those (40 components at most) is
/// built too. The meshes are only read.
///
/// # Safety
/// `meshes`, `identities`, `expressions` hold `count` valid entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_build(
    meshes: *const *const mf_mesh,
    identities: *const *const c_char,
    expressions: *const *const c_char,
    count: usize,
    options: *const mf_model_build_options,
    out: *mut *mut mf_model,
) -> mf_status {
    boundary(|| {
        let out = out_ptr(out, "out")?;
        if count == 0 {
            return Err(FfiError::invalid("count is 0: a model needs faces"));
        }
        for (p, name) in [
            (meshes as *const u8, "meshes"),
            (identities as *const u8, "identities"),
            (expressions as *const u8, "expressions"),
        ] {
            if p.is_null() {
                return Err(FfiError::null(name));
            }
        }
        let mut list = Vec::with_capacity(count);
        let mut faces = Vec::with_capacity(count);
        for i in 0..count {
            let m = unsafe { borrow(*meshes.add(i), "meshes[i]") }?;
            list.push(&m.mesh);
            faces.push(TrainingFace {
                identity: unsafe { c_text(*identities.add(i), "identities[i]") }?,
                expression: unsafe { c_text(*expressions.add(i), "expressions[i]") }?,
            });
        }
        let mut opts = BuildOptions::default();
        if !options.is_null() {
            let o = unsafe { versioned::read(options, model_build_options_defaults()) }?;
            let truncation = |k: u32| {
                if o.retained_variance > 0.0 {
                    Truncation::Variance(o.retained_variance)
                } else {
                    Truncation::Count(k as usize)
                }
            };
            opts.identity = truncation(o.identity_components);
            opts.expression = truncation(o.expression_components);
            opts.method = match o.method {
                MF_PCA_AUTO => PcaMethod::Auto,
                MF_PCA_EXACT => PcaMethod::Exact,
                MF_PCA_RANDOMIZED => PcaMethod::Randomized {
                    oversampling: 10,
                    power_iterations: 3,
                },
                m => return Err(FfiError::invalid(format!("unknown method {m} (MF_PCA_*)"))),
            };
            opts.alignment = match o.alignment {
                0 => crate::model::Alignment::None,
                1 => crate::model::Alignment::Rigid,
                2 => crate::model::Alignment::Similarity,
                a => {
                    return Err(FfiError::invalid(format!(
                        "unknown alignment {a} (0 none, 1 rigid, 2 similarity)"
                    )));
                }
            };
            opts.expression_origin = if o.expression_centred_at_mean != 0 {
                ExpressionOrigin::Mean
            } else {
                ExpressionOrigin::Neutral
            };
        }
        let triangles = list[0].triangles.clone();
        for (i, m) in list.iter().enumerate() {
            if m.triangles != triangles {
                return Err(FfiError::invalid(format!("mesh {i} does not have mesh 0's triangles")));
            }
        }
        let load = |i: usize| -> Result<Vec<Point3<f64>>, ModelError> { Ok(list[i].positions.clone()) };
        let (mut model, _) = build_model(&faces, &load, triangles, Vec::new(), &opts)?;
        // A colour model too when at least two neutral meshes have colours.
        let load_colour = |i: usize| -> Result<Option<Vec<[f64; 3]>>, ModelError> {
            Ok(list[i]
                .colors
                .as_ref()
                .map(|c| c.iter().map(|&k| crate::mesh::rgb_unit(k)).collect()))
        };
        if let Some((colour, _)) = build_colour_model(&faces, &load_colour, &opts)? {
            model.colour = Some(colour);
        }
        give(out, mf_model { model })
    })
}

/// Sets the model's landmark vertices (`count` indices, e.g. iBUG 68).
///
/// # Safety
/// `model` valid and not in use by another thread; `vertices` holds `count` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_set_landmarks(model: *mut mf_model, vertices: *const u32, count: usize) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow_mut(model, "model") }?;
        if count > 0 && vertices.is_null() {
            return Err(FfiError::null("vertices"));
        }
        let l = if count == 0 {
            Vec::new()
        } else {
            unsafe { std::slice::from_raw_parts(vertices, count) }.to_vec()
        };
        let n = m.model.vertex_count() as u32;
        if let Some(bad) = l.iter().find(|&&v| v >= n) {
            return Err(FfiError::invalid(format!(
                "landmark vertex {bad} is not one of the model's {n}"
            )));
        }
        m.model.landmarks = l;
        Ok(())
    })
}

/// Loads a model file: `.h5` / `.hdf5` as BFM 2017 / statismo (the Basel
/// layout, with or without an expression group; a library built without
/// its `hdf5` feature gives `MF_ERROR_INVALID_ARGUMENT` naming it), any other
/// name as the native `.npz` (see the Rust documentation of
/// `model::morphable`), where a newer format version gives
/// `MF_ERROR_UNSUPPORTED`.
///
/// # Safety
/// `path` NUL-terminated; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_load(path: *const c_char, out: *mut *mut mf_model) -> mf_status {
    boundary(|| {
        let p = unsafe { c_path(path, "path") }?;
        let out = out_ptr(out, "out")?;
        give(
            out,
            mf_model {
                model: MorphableModel::open(p)?,
            },
        )
    })
}

/// The ICT face model (its `.npz` archive) as a model: 100 identity
/// directions, its 53 expression shapes with weights taken as
/// N(0, `expression_sd`²); centimetres.
///
/// # Safety
/// `path` NUL-terminated; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_import_ict(
    path: *const c_char,
    expression_sd: f64,
    out: *mut *mut mf_model,
) -> mf_status {
    boundary(|| {
        let p = unsafe { c_path(path, "path") }?;
        let out = out_ptr(out, "out")?;
        let ict = crate::model::ict::IctModel::load(p)?;
        give(
            out,
            mf_model {
                model: MorphableModel::from_ict(&ict, expression_sd)?,
            },
        )
    })
}

/// Saves the model (atomically) in the format the name's extension picks:
/// `.h5` / `.hdf5` as BFM 2017 / statismo (read by eos, Scalismo and the
/// Basel tools; needs the `hdf5` feature, like `mf_model_load`), any other
/// name in the native `.npz` format.
///
/// # Safety
/// `model` valid; `path` NUL-terminated.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_save(model: *const mf_model, path: *const c_char) -> mf_status {
    boundary(|| {
        let m = unsafe { borrow(model, "model") }?;
        let p = unsafe { c_path(path, "path") }?;
        m.model.save_as(p)?;
        Ok(())
    })
}

/// Frees a model (NULL accepted).
///
/// # Safety
/// `model` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_destroy(model: *mut mf_model) {
    unsafe { destroy(model) }
}

/// Sizes of a model. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_model_info {
    pub struct_size: u32,
    pub vertices: usize,
    pub triangles: usize,
    pub identity_components: usize,
    pub expression_components: usize,
    pub landmarks: usize,
    /// Components of the colour model; 0 also when the model has no colour
    /// (see `has_colour`).
    pub colour_components: usize,
    /// 1 when the model has a colour model (`mf_model_get_colour`), else 0.
    pub has_colour: u32,
}

/// The model's sizes.
///
/// # Safety
/// `model` valid; `out` writable with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_get_info(model: *const mf_model, out: *mut mf_model_info) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let out = out_ptr(out, "out")?;
        let info = mf_model_info {
            struct_size: 0,
            vertices: m.vertex_count(),
            triangles: m.triangles.len(),
            identity_components: m.identity.components(),
            expression_components: m.expression.components(),
            landmarks: m.landmarks.len(),
            colour_components: m.colour.as_ref().map_or(0, |c| c.components()),
            has_colour: u32::from(m.colour.is_some()),
        };
        unsafe { versioned::write(out, info) }
    })
}

/// The standard deviation of each identity and expression component
/// (arrays of at least the component counts; either may be NULL).
///
/// # Safety
/// `model` valid; arrays NULL or writable for their counts.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_get_standard_deviations(
    model: *const mf_model,
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let (i, e) = (m.identity.standard_deviations(), m.expression.standard_deviations());
        unsafe { write_pair(identity, identity_count, expression, expression_count, [&i, &e]) }
    })
}

/// Deprecated (until 1.0): the former name of `mf_model_get_standard_deviations`.
///
/// # Safety
/// As for `mf_model_get_standard_deviations`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_model_get_standard_deviations")]
pub unsafe extern "C" fn mf_model_standard_deviations(
    model: *const mf_model,
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
) -> mf_status {
    unsafe { mf_model_get_standard_deviations(model, identity, identity_count, expression, expression_count) }
}

/// Writes identity and expression values into the caller's two arrays
/// (either may be NULL: not wanted), both checked before either is written.
unsafe fn write_pair(
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
    values: [&[f64]; 2],
) -> Result<(), FfiError> {
    let identity = OutArray::new(identity, identity_count, "identity");
    let expression = OutArray::new(expression, expression_count, "expression");
    identity.check(values[0].len())?;
    expression.check(values[1].len())?;
    unsafe {
        identity.write(values[0].iter().copied());
        expression.write(values[1].iter().copied());
    }
    Ok(())
}

unsafe fn coefficients(
    identity: *const f64,
    identity_count: usize,
    expression: *const f64,
    expression_count: usize,
) -> Result<Coefficients, FfiError> {
    let read = |p: *const f64, n: usize, name: &str| -> Result<Vec<f64>, FfiError> {
        if n == 0 {
            return Ok(Vec::new());
        }
        if p.is_null() {
            return Err(FfiError::null(name));
        }
        Ok(unsafe { std::slice::from_raw_parts(p, n) }.to_vec())
    };
    Ok(Coefficients {
        identity: read(identity, identity_count, "identity")?,
        expression: read(expression, expression_count, "expression")?,
        colour: Vec::new(),
    })
}

/// The face `mean + A_id diag(σ_id) identity + A_exp diag(σ_exp) expression`
/// (coefficients in standard deviations; fewer than the component count
/// leave the rest 0; expression all 0 is the neutral face) as a new mesh.
///
/// # Safety
/// `model` valid; arrays hold their counts; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_instance(
    model: *const mf_model,
    identity: *const f64,
    identity_count: usize,
    expression: *const f64,
    expression_count: usize,
    out: *mut *mut mf_mesh,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let out = out_ptr(out, "out")?;
        let c = unsafe { coefficients(identity, identity_count, expression, expression_count) }?;
        let mesh = m.mesh(&c)?;
        give(out, mf_mesh { mesh })
    })
}

/// The model's per-vertex colour for colour coefficients `colour` (`count`
/// of them, standard deviations; fewer than the component count leave the
/// rest 0, none gives the mean colour), as RGB in [0, 1] (not clamped) into
/// `out`, 3 doubles per vertex (`out_count` at least 3 × the vertex count).
/// `MF_ERROR_UNSUPPORTED` when the model has no colour.
///
/// # Safety
/// `model` valid; `colour` holds `count` values (may be NULL when 0); `out`
/// writable for `out_count` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_get_colour(
    model: *const mf_model,
    colour: *const f64,
    count: usize,
    out: *mut f64,
    out_count: usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        if out.is_null() {
            return Err(FfiError::null("out"));
        }
        let c = Coefficients {
            colour: if count == 0 {
                Vec::new()
            } else if colour.is_null() {
                return Err(FfiError::null("colour"));
            } else {
                unsafe { std::slice::from_raw_parts(colour, count) }.to_vec()
            },
            ..Coefficients::default()
        };
        let Some(rgb) = m.colour_instance(&c)? else {
            return Err(FfiError::new(
                MF_ERROR_UNSUPPORTED,
                "the model has no colour model (build it from coloured faces, or import one with colour)",
            ));
        };
        unsafe { OutArray::new(out, out_count, "out").fill(&rgb.concat()) }
    })
}

/// Fits the model's colour to per-vertex colours `rgb` (3 doubles per
/// vertex in [0, 1], `vertex_count` vertices: the model's) at the vertices
/// `observed` (`observed_count` indices; NULL or 0: all), regularised by
/// the model's prior (noise: the model's own, at least 1/255). Writes the
/// colour coefficients into `out` (`out_count` at least the colour
/// component count; `needed`, when not NULL, gets that count) and the RMS
/// residual into `rms` (may be NULL). `MF_ERROR_UNSUPPORTED` without a
/// colour model.
///
/// # Safety
/// `model` valid; `rgb` holds `3 vertex_count` doubles; `observed` holds
/// `observed_count` indices (or NULL); `out` writable for `out_count`
/// doubles; `needed` and `rms` NULL or writable.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)] // inputs and outputs as C passes them
pub unsafe extern "C" fn mf_model_fit_colour(
    model: *const mf_model,
    rgb: *const f64,
    vertex_count: usize,
    observed: *const u32,
    observed_count: usize,
    out: *mut f64,
    out_count: usize,
    needed: *mut usize,
    rms: *mut f64,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let Some(sub) = &m.colour else {
            return Err(FfiError::new(MF_ERROR_UNSUPPORTED, "the model has no colour model"));
        };
        if rgb.is_null() {
            return Err(FfiError::null("rgb"));
        }
        if vertex_count != m.vertex_count() {
            return Err(FfiError::invalid(format!(
                "vertex_count is {vertex_count}, the model has {} vertices",
                m.vertex_count()
            )));
        }
        let values = unsafe { std::slice::from_raw_parts(rgb, 3 * vertex_count) };
        let colours: Vec<[f64; 3]> = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let observed = if observed_count == 0 {
            None
        } else if observed.is_null() {
            return Err(FfiError::null("observed"));
        } else {
            Some(unsafe { std::slice::from_raw_parts(observed, observed_count) })
        };
        unsafe { set_count(needed, sub.components()) };
        let out = OutArray::new(out, out_count, "out");
        out.check(sub.components())?;
        let fit = crate::model::fit::fit_colour(m, &colours, observed, None)?;
        unsafe { out.write(fit.coefficients.iter().copied()) };
        if !rms.is_null() {
            unsafe { *rms = fit.rms_residual };
        }
        Ok(())
    })
}

/// Random coefficients from the model's distribution (N(0, 1) each),
/// reproducible for a seed, written to arrays of at least the component counts.
///
/// # Safety
/// `model` valid; arrays NULL or writable for their counts.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_random_coefficients(
    model: *const mf_model,
    seed: u64,
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let c = m.random_coefficients(seed);
        unsafe {
            write_pair(
                identity,
                identity_count,
                expression,
                expression_count,
                [&c.identity, &c.expression],
            )
        }
    })
}

/// Fit options; initialise with `mf_fit_options_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_fit_options {
    pub struct_size: u32,
    /// Components used; -1: all.
    pub identity_components: i32,
    pub expression_components: i32,
    /// Noise standard deviation per coordinate (data units); 0: estimated from the residuals.
    pub noise_sd: f64,
    /// Non-zero: also fit a similarity from the model's frame to the mesh's.
    pub rigid: i32,
    /// Non-zero: robust weights against outlying vertices (Huber, then Tukey's biweight).
    pub robust: i32,
    /// Alternations of coefficients with pose, weights and noise estimate.
    pub iterations: u32,
}

/// The defaults of `mf_fit_options` (the whole structure of this version).
fn fit_options_defaults() -> mf_fit_options {
    mf_fit_options {
        struct_size: std::mem::size_of::<mf_fit_options>() as u32,
        identity_components: -1,
        expression_components: -1,
        noise_sd: 0.0,
        rigid: 0,
        robust: 0,
        iterations: 5,
    }
}

/// Initialises `options` (`struct_size`: `sizeof(mf_fit_options)` in the caller's header) with the defaults: all components, noise estimated, no pose, not robust, 5 iterations.
///
/// # Safety
/// `options` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_options_init(options: *mut mf_fit_options, struct_size: u32) -> mf_status {
    boundary(|| unsafe { versioned::init(options, struct_size, fit_options_defaults()) })
}

/// Deprecated (until 1.0): `mf_fit_options_init(options, sizeof *options)`, which
/// writes no more than the caller's structure holds.
///
/// # Safety
/// `options` NULL or writable for this version's `sizeof(mf_fit_options)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_fit_options_init(options, sizeof *options)")]
pub unsafe extern "C" fn mf_fit_options_default(options: *mut mf_fit_options) -> mf_status {
    unsafe { mf_fit_options_init(options, std::mem::size_of::<mf_fit_options>() as u32) }
}

fn fit_options(options: *const mf_fit_options) -> Result<FitOptions, FfiError> {
    let mut f = FitOptions::default();
    if options.is_null() {
        return Ok(f);
    }
    let o = unsafe { versioned::read(options, fit_options_defaults()) }?;
    let count = |k: i32, name: &str| -> Result<Option<usize>, FfiError> {
        match k {
            -1 => Ok(None),
            k if k >= 0 => Ok(Some(k as usize)),
            k => Err(FfiError::invalid(format!("{name} is {k}; give a count or -1 for all"))),
        }
    };
    f.identity_components = count(o.identity_components, "identity_components")?;
    f.expression_components = count(o.expression_components, "expression_components")?;
    if !(o.noise_sd.is_finite() && o.noise_sd >= 0.0) {
        return Err(FfiError::invalid("noise_sd must be 0 (estimate) or positive"));
    }
    f.noise_sd = (o.noise_sd > 0.0).then_some(o.noise_sd);
    f.rigid = o.rigid != 0;
    f.robust = o.robust != 0;
    if o.iterations == 0 || o.iterations > 1000 {
        return Err(FfiError::invalid("iterations must be in 1..=1000"));
    }
    f.iterations = o.iterations as usize;
    Ok(f)
}

unsafe fn observed_list(observed: *const u32, count: usize) -> Result<Option<Vec<u32>>, FfiError> {
    if observed.is_null() {
        return if count == 0 {
            Ok(None)
        } else {
            Err(FfiError::null("observed"))
        };
    }
    Ok(Some(unsafe { std::slice::from_raw_parts(observed, count) }.to_vec()))
}

/// Fits the model to `mesh` (the model's topology, e.g. a registered scan)
/// from the `observed` vertices (`observed` NULL: all), identity and
/// expression jointly with the model's prior; `options` NULL means
/// defaults. On success `*out` owns the fit.
///
/// # Safety
/// Handles valid; `observed` NULL or `observed_count` entries; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_fit(
    model: *const mf_model,
    mesh: *const mf_mesh,
    observed: *const u32,
    observed_count: usize,
    options: *const mf_fit_options,
    out: *mut *mut mf_fit,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let mesh = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let out = out_ptr(out, "out")?;
        let opts = fit_options(options)?;
        let obs = unsafe { observed_list(observed, observed_count) }?;
        let fit = fit_mesh(m, &mesh.positions, obs.as_deref(), &opts)?;
        let positions = fit.positions.clone();
        give(
            out,
            mf_fit {
                fit,
                positions,
                triangles: m.triangles.clone(),
            },
        )
    })
}

/// Reconstructs the unobserved part of a registered face: fits on the
/// `observed` vertices (e.g. the registration's corresponded ones) and
/// replaces the others with the model, blended over `blend_rings` rings of
/// vertices at the seam. `mf_fit_get_mesh` then gives the reconstruction.
///
/// # Safety
/// Handles valid; `observed` holds `observed_count` entries; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_model_reconstruct(
    model: *const mf_model,
    mesh: *const mf_mesh,
    observed: *const u32,
    observed_count: usize,
    blend_rings: u32,
    options: *const mf_fit_options,
    out: *mut *mut mf_fit,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(model, "model") }?.model;
        let mesh = &unsafe { borrow(mesh, "mesh") }?.mesh;
        let out = out_ptr(out, "out")?;
        let opts = fit_options(options)?;
        let obs = unsafe { observed_list(observed, observed_count) }?.ok_or_else(|| FfiError::null("observed"))?;
        let r = crate::apps::reconstruct_occluded(m, &mesh.positions, &obs, blend_rings as usize, &opts)?;
        give(
            out,
            mf_fit {
                fit: r.fit,
                positions: r.positions,
                triangles: m.triangles.clone(),
            },
        )
    })
}

/// Frees a fit (NULL accepted).
///
/// # Safety
/// `fit` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_destroy(fit: *mut mf_fit) {
    unsafe { destroy(fit) }
}

/// The fitted (or reconstructed) face as a new mesh, in the data's frame.
///
/// # Safety
/// `fit` valid; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_get_mesh(fit: *const mf_fit, out: *mut *mut mf_mesh) -> mf_status {
    boundary(|| {
        let f = unsafe { borrow(fit, "fit") }?;
        let out = out_ptr(out, "out")?;
        let mesh = crate::mesh::TriMesh::new(f.positions.clone(), f.triangles.clone());
        give(out, mf_mesh { mesh })
    })
}

/// Deprecated (until 1.0): the former name of `mf_fit_get_mesh`.
///
/// # Safety
/// As for `mf_fit_get_mesh`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_fit_get_mesh")]
pub unsafe extern "C" fn mf_fit_mesh(fit: *const mf_fit, out: *mut *mut mf_mesh) -> mf_status {
    unsafe { mf_fit_get_mesh(fit, out) }
}

/// The fitted coefficients (standard deviations). `*identity_needed` and
/// `*expression_needed` (each may be NULL) receive the counts; arrays may be
/// NULL for a size query, else must hold at least those counts.
///
/// # Safety
/// `fit` valid; arrays NULL or writable for their counts; counts NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_get_coefficients(
    fit: *const mf_fit,
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
    identity_needed: *mut usize,
    expression_needed: *mut usize,
) -> mf_status {
    boundary(|| {
        let c = &unsafe { borrow(fit, "fit") }?.fit.coefficients;
        unsafe {
            set_count(identity_needed, c.identity.len());
            set_count(expression_needed, c.expression.len());
        }
        unsafe {
            write_pair(
                identity,
                identity_count,
                expression,
                expression_count,
                [&c.identity, &c.expression],
            )
        }
    })
}

/// Deprecated (until 1.0): the former name of `mf_fit_get_coefficients`.
///
/// # Safety
/// As for `mf_fit_get_coefficients`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_fit_get_coefficients")]
pub unsafe extern "C" fn mf_fit_coefficients(
    fit: *const mf_fit,
    identity: *mut f64,
    identity_count: usize,
    expression: *mut f64,
    expression_count: usize,
    identity_needed: *mut usize,
    expression_needed: *mut usize,
) -> mf_status {
    unsafe {
        mf_fit_get_coefficients(
            fit,
            identity,
            identity_count,
            expression,
            expression_count,
            identity_needed,
            expression_needed,
        )
    }
}

/// The posterior standard deviation of every vertex (RMS distance from its
/// posterior mean, data units) into `out` (at least the vertex count).
///
/// # Safety
/// `fit` valid; `out` writable for `count` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_get_vertex_sd(fit: *const mf_fit, out: *mut f64, count: usize) -> mf_status {
    boundary(|| {
        let f = unsafe { borrow(fit, "fit") }?;
        unsafe { OutArray::new(out, count, "out").fill(&f.fit.vertex_sd) }
    })
}

/// Deprecated (until 1.0): the former name of `mf_fit_get_vertex_sd`.
///
/// # Safety
/// As for `mf_fit_get_vertex_sd`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_fit_get_vertex_sd")]
pub unsafe extern "C" fn mf_fit_vertex_sd(fit: *const mf_fit, out: *mut f64, count: usize) -> mf_status {
    unsafe { mf_fit_get_vertex_sd(fit, out, count) }
}

/// Summary of a fit. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_fit_summary {
    pub struct_size: u32,
    /// RMS distance of the observed vertices from the fit (data units).
    pub rms_residual: f64,
    /// Noise standard deviation used (given or estimated).
    pub noise_sd: f64,
    /// The pose from the model's frame to the data's, row-major 4 × 4 (scale included).
    pub pose: [f64; 16],
}

impl From<&ModelFit> for mf_fit_summary {
    fn from(f: &ModelFit) -> Self {
        let m = f.pose.to_matrix();
        let mut pose = [0.0; 16];
        for r in 0..4 {
            for c in 0..4 {
                pose[4 * r + c] = m[(r, c)];
            }
        }
        mf_fit_summary {
            struct_size: 0,
            rms_residual: f.rms_residual,
            noise_sd: f.noise_sd,
            pose,
        }
    }
}

versioned!(mf_model_build_options, mf_model_info, mf_fit_options, mf_fit_summary);

/// The fit's residual, noise level and pose.
///
/// # Safety
/// `fit` valid; `out` writable with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_fit_get_summary(fit: *const mf_fit, out: *mut mf_fit_summary) -> mf_status {
    boundary(|| {
        let f = &unsafe { borrow(fit, "fit") }?.fit;
        let out = out_ptr(out, "out")?;
        let summary = mf_fit_summary::from(f);
        unsafe { versioned::write(out, summary) }
    })
}
