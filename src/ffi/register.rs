//! Templates and non-rigid registration.

use super::handle::{borrow, destroy, give};
use super::mesh::mf_mesh;
use super::model::mf_model;
use super::out_ptr;
use super::status::{FfiError, MF_ERROR_CANCELLED, MF_ERROR_NO_OVERLAP, MF_ERROR_NOT_CONVERGED, boundary, mf_status};
use super::versioned::{self, versioned};
use super::views::{OutArray, mf_points_view, read_points};
use crate::model::prior::ShapePrior;
use crate::register::detect::{DetectionOptions, detect_landmarks};
use crate::register::{
    RegisterError, Registration, RegistrationInput, RegistrationOptions, ScanLandmarks, Template, register,
};
use crate::schedule::{geometric, progress};
use std::ffi::c_void;

/// A registration template: mesh, landmark vertices, regions (neck, back of
/// the head, mouth and eye loops, found automatically) and optionally a
/// shape prior on its topology. Read-only after creation: one template may
/// serve registrations on several threads at once.
#[allow(non_camel_case_types)]
pub struct mf_template {
    template: Template,
    prior: Option<ShapePrior>,
}

/// A registration result.
#[allow(non_camel_case_types)]
pub struct mf_registration {
    result: Registration,
}

/// Progress callback: `fraction` in [0, 1]; return non-zero to cancel. Called
/// on the registering thread.
#[allow(non_camel_case_types)]
pub type mf_progress_fn = Option<unsafe extern "C" fn(user_data: *mut c_void, fraction: f64) -> i32>;

/// Registration options; initialise with `mf_registration_options_init`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
#[allow(non_camel_case_types)]
pub struct mf_registration_options {
    pub struct_size: u32,
    /// Non-zero: start from the template's shape prior fitted to the scan (when it has one).
    pub use_prior: i32,
    /// Stiffness of the first and last stage; `stages` values geometrically in between.
    /// All three 0 (the default): the library's schedule for the path taken, which
    /// differs with and without a prior (the Rust `Schedule::with_prior` and
    /// `Schedule::without_prior`); otherwise all three must be set.
    pub stiffness_first: f64,
    pub stiffness_last: f64,
    pub stages: u32,
    /// Gauss-Newton iterations per stage; 0 (the default): the path's.
    pub iterations_per_stage: u32,
    /// Hold the neck boundary on its plane: 1 on, 0 off, negative (the default):
    /// the path's (on after a prior fit, off without a prior).
    pub neck_plane: i32,
    /// Non-zero to enable each of the other two constraints.
    pub back_shell: i32,
    pub mouth_curve: i32,
    /// Optional progress callback and its user data.
    pub progress: mf_progress_fn,
    pub user_data: *mut c_void,
    /// With `use_prior` non-zero: NULL starts from the template's own prior
    /// (the built-in ICT prior for templates of the ICT topology, none for
    /// others); a model (borrowed for the call, e.g. one built from an
    /// earlier round of registrations) is the prior instead. It must have
    /// the template's vertices; its frame and units may differ.
    pub prior_model: *const mf_model,
}

/// Quality and cost of a registration. Set `struct_size`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
#[allow(non_camel_case_types)]
pub struct mf_registration_metrics {
    pub struct_size: u32,
    /// Inter-ocular distance used for the percentages (scan units).
    pub iod: f64,
    pub feature_point_error: f64,
    pub feature_point_error_percent_iod: f64,
    pub point_to_surface_mean: f64,
    pub point_to_surface_median: f64,
    pub point_to_surface_percent_iod: f64,
    /// Vertices with a valid correspondence at the end (`v_corresp`).
    pub corresponded: usize,
    pub scan_vertices_removed: usize,
    pub iterations: usize,
    pub seconds_total: f64,
    pub seconds_correspondences: f64,
    pub seconds_factorisation: f64,
    pub seconds_solves: f64,
    /// 1 when the scan's landmarks were detected (registration without
    /// landmarks; the `detection_*` fields below), 0 when they were given.
    pub landmarks_detected: i32,
    /// 1 when the detection's pose and landmarks are no more than a guess:
    /// the scan shows too little of the face (`detection_face_coverage`
    /// under 0.27), or part of it only and a second pose fits it nearly as
    /// well. The registration is then unreliable; annotated landmarks pin it.
    /// 0 otherwise, and without a detection.
    pub detection_uncertain: i32,
    /// The detection's pose score (the scan's share on the template, in
    /// [0, 1]) and that of the best pose at least an IOD from it; NaN
    /// without a detection.
    pub detection_score: f64,
    pub detection_runner_up_score: f64,
    /// The share of the face (the template within an IOD of its nose tip)
    /// that the scan shows at the detected pose, in [0, 1]; NaN without a
    /// detection.
    pub detection_face_coverage: f64,
}

impl From<&Registration> for mf_registration_metrics {
    fn from(r: &Registration) -> Self {
        let m = &r.metrics;
        mf_registration_metrics {
            struct_size: 0,
            iod: m.iod,
            feature_point_error: m.feature_point_error,
            feature_point_error_percent_iod: m.feature_point_error_percent_iod,
            point_to_surface_mean: m.point_to_surface_mean,
            point_to_surface_median: m.point_to_surface_median,
            point_to_surface_percent_iod: m.point_to_surface_percent_iod,
            corresponded: m.corresponded,
            scan_vertices_removed: r.scan_vertices_removed,
            iterations: r.log.len(),
            seconds_total: r.timings.total,
            seconds_correspondences: r.timings.correspondences,
            seconds_factorisation: r.timings.factorisation,
            seconds_solves: r.timings.solves,
            landmarks_detected: r.detection.is_some() as i32,
            detection_uncertain: r.detection.as_ref().is_some_and(|d| d.uncertain) as i32,
            detection_score: r.detection.as_ref().map_or(f64::NAN, |d| d.score),
            detection_runner_up_score: r.detection.as_ref().map_or(f64::NAN, |d| d.runner_up_score),
            detection_face_coverage: r.detection.as_ref().map_or(f64::NAN, |d| d.face_coverage),
        }
    }
}

versioned!(mf_registration_options, mf_registration_metrics);

impl From<RegisterError> for FfiError {
    fn from(e: RegisterError) -> Self {
        use super::status::{MF_ERROR_DEGENERATE, MF_ERROR_INVALID_ARGUMENT};
        let status = match &e {
            RegisterError::Scan(m) | RegisterError::Template(m) => FfiError::from(m.clone()).status,
            RegisterError::Landmarks(_) | RegisterError::ScanLandmarks(_) => MF_ERROR_DEGENERATE,
            RegisterError::LandmarkCount { .. } | RegisterError::Invalid(_) => MF_ERROR_INVALID_ARGUMENT,
            RegisterError::Solve(_) | RegisterError::Diverged { .. } => MF_ERROR_NOT_CONVERGED,
            RegisterError::NoOverlap
            | RegisterError::AllCorrespondencesRejected { .. }
            | RegisterError::NoFace { .. }
            | RegisterError::SeveralFaces { .. } => MF_ERROR_NO_OVERLAP,
            RegisterError::Cancelled => MF_ERROR_CANCELLED,
        };
        FfiError::new(status, e.to_string())
    }
}

impl From<crate::register::TemplateError> for FfiError {
    fn from(e: crate::register::TemplateError) -> Self {
        FfiError::new(super::status::MF_ERROR_INVALID_MESH, e.to_string())
    }
}

/// The built-in template: the ICT neutral face (centimetres, 9,409
/// vertices), its iBUG-68 landmark vertices, and the ICT shape prior.
///
/// # Safety
/// `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_template_create_default(out: *mut *mut mf_template) -> mf_status {
    boundary(|| {
        out_ptr(out, "out")?;
        let template = Template::default_ict()?;
        let prior = ShapePrior::default_ict()?;
        give(
            out,
            mf_template {
                template,
                prior: Some(prior),
            },
        )
    })
}

/// A template from a mesh (copied) and its landmark vertices (`count`
/// indices in iBUG-68 order, `UINT32_MAX` where the template has none). A
/// mesh with the ICT topology (the built-in template's vertices and
/// triangles) gets the built-in ICT shape prior; others have none (pass a
/// model as `prior_model` in the options to give them one).
///
/// # Safety
/// `mesh` valid; `landmark_vertices` holds `count` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_template_create(
    mesh: *const mf_mesh,
    landmark_vertices: *const u32,
    count: usize,
    out: *mut *mut mf_template,
) -> mf_status {
    boundary(|| {
        let m = &unsafe { borrow(mesh, "mesh") }?.mesh;
        out_ptr(out, "out")?;
        if count > 0 && landmark_vertices.is_null() {
            return Err(FfiError::null("landmark_vertices"));
        }
        let l = if count == 0 {
            Vec::new()
        } else {
            unsafe { std::slice::from_raw_parts(landmark_vertices, count) }.to_vec()
        };
        let template = Template::new(m.clone(), l)?;
        let prior = ShapePrior::auto_for(&template.mesh)?;
        give(out, mf_template { template, prior })
    })
}

/// Frees a template (NULL accepted).
///
/// # Safety
/// `template` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_template_destroy(template: *mut mf_template) {
    unsafe { destroy(template) }
}

/// A copy of the template's mesh, and its landmark count (either output may be NULL).
///
/// # Safety
/// `template` valid; outputs NULL or writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_template_get_mesh(
    template: *const mf_template,
    mesh: *mut *mut mf_mesh,
    landmarks: *mut usize,
) -> mf_status {
    boundary(|| {
        let t = unsafe { borrow(template, "template") }?;
        if !mesh.is_null() {
            give(
                mesh,
                mf_mesh {
                    mesh: t.template.mesh.clone(),
                },
            )?;
        }
        if !landmarks.is_null() {
            unsafe { *landmarks = t.template.landmarks.len() };
        }
        Ok(())
    })
}

/// Deprecated (until 1.0): the former name of `mf_template_get_mesh`.
///
/// # Safety
/// As for `mf_template_get_mesh`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_template_get_mesh")]
pub unsafe extern "C" fn mf_template_mesh(
    template: *const mf_template,
    mesh: *mut *mut mf_mesh,
    landmarks: *mut usize,
) -> mf_status {
    unsafe { mf_template_get_mesh(template, mesh, landmarks) }
}

/// The defaults of `mf_registration_options` (the whole structure of this version).
fn registration_options_defaults() -> mf_registration_options {
    let d = RegistrationOptions::default();
    mf_registration_options {
        struct_size: std::mem::size_of::<mf_registration_options>() as u32,
        use_prior: 1,
        stiffness_first: 0.0,
        stiffness_last: 0.0,
        stages: 0,
        iterations_per_stage: 0,
        neck_plane: -1,
        back_shell: d.back_shell as i32,
        mouth_curve: d.mouth_curve as i32,
        progress: None,
        user_data: std::ptr::null_mut(),
        prior_model: std::ptr::null(),
    }
}

/// Initialises `options` (`struct_size`: `sizeof(mf_registration_options)` in the caller's header) with the defaults: prior on, the library's stage schedule for the path
/// taken (stiffness, stages, iterations per stage and neck plane 0 or negative; with a
/// prior of at least 30 identity modes: stiffness 100 and 3 in 2 stages of 5
/// iterations, neck plane on; without one, or with a prior of fewer modes such as a model
/// built from a few registrations: 10000 to 3 in 8 stages of 5 iterations, neck plane
/// off), back-of-head shell on, mouth
/// curve off (it folds the ICT template's lips), no callback. Scans much denser than the
/// template are resampled to 0.6 template edges before the fit, with every registration
/// (the Rust `RegistrationOptions::scan_resolution`).
///
/// # Safety
/// `options` NULL or writable for `struct_size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_registration_options_init(
    options: *mut mf_registration_options,
    struct_size: u32,
) -> mf_status {
    boundary(|| unsafe { versioned::init(options, struct_size, registration_options_defaults()) })
}

/// Deprecated (until 1.0): `mf_registration_options_init(options, sizeof *options)`, which
/// writes no more than the caller's structure holds.
///
/// # Safety
/// `options` NULL or writable for this version's `sizeof(mf_registration_options)`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_registration_options_init(options, sizeof *options)")]
pub unsafe extern "C" fn mf_registration_options_default(options: *mut mf_registration_options) -> mf_status {
    unsafe { mf_registration_options_init(options, std::mem::size_of::<mf_registration_options>() as u32) }
}

/// Registers the template onto `scan` (its own frame and units) given the
/// scan's landmarks in the template's landmark order (NaN for missing ones;
/// at least 3, not collinear). An empty `scan_landmarks` view (count 0, data
/// NULL, e.g. zero-initialised) registers without landmarks: the face, its units, pose and
/// landmarks are found in the scan first, as `mf_detect_landmarks` does
/// (`MF_ERROR_NO_OVERLAP` when the scan shows no face or more than one).
/// `options` NULL means defaults. On success `*out` owns the result.
///
/// # Safety
/// Handles valid; `scan_landmarks` as documented; `options` NULL or initialised.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_register(
    template: *const mf_template,
    scan: *const mf_mesh,
    scan_landmarks: mf_points_view,
    options: *const mf_registration_options,
    out: *mut *mut mf_registration,
) -> mf_status {
    boundary(|| {
        let t = unsafe { borrow(template, "template") }?;
        let s = &unsafe { borrow(scan, "scan") }?.mesh;
        let out = out_ptr(out, "out")?;
        // A zero-initialised view (count 0, data NULL): no landmarks.
        let lm = if scan_landmarks.count == 0 && scan_landmarks.data.is_null() {
            Vec::new()
        } else {
            unsafe { read_points(&scan_landmarks, "scan_landmarks") }?
        };
        let mut opts = RegistrationOptions::default();
        let mut use_prior = true;
        let mut prior_model: *const mf_model = std::ptr::null();
        let mut callback: mf_progress_fn = None;
        let mut user_data = std::ptr::null_mut();
        if !options.is_null() {
            let o = unsafe { versioned::read(options, registration_options_defaults()) }?;
            use_prior = o.use_prior != 0;
            // The caller's overrides go into both schedules: which one runs
            // depends on whether the template has a prior.
            let ok = |x: f64| x.is_finite() && x > 0.0;
            let stiffness_given = o.stiffness_first != 0.0 || o.stiffness_last != 0.0 || o.stages != 0;
            if stiffness_given && (!ok(o.stiffness_first) || !ok(o.stiffness_last) || o.stages == 0 || o.stages > 100) {
                return Err(FfiError::invalid(
                    "stiffness_first, stiffness_last and stages must be all 0 (the library's schedule) or positive, with stages in 1..=100",
                ));
            }
            if o.iterations_per_stage > 100 {
                return Err(FfiError::invalid(
                    "iterations_per_stage must be in 0..=100 (0: the library's)",
                ));
            }
            for schedule in [&mut opts.with_prior, &mut opts.without_prior] {
                if stiffness_given {
                    let k = o.stages as usize;
                    schedule.stiffness = (0..k)
                        .map(|i| geometric([o.stiffness_first, o.stiffness_last], progress(i, k)))
                        .collect();
                }
                if o.iterations_per_stage != 0 {
                    schedule.iterations_per_stage = o.iterations_per_stage as usize;
                }
                if o.neck_plane >= 0 {
                    schedule.neck_plane = o.neck_plane != 0;
                }
            }
            opts.back_shell = o.back_shell != 0;
            opts.mouth_curve = o.mouth_curve != 0;
            prior_model = o.prior_model;
            callback = o.progress;
            user_data = o.user_data;
        }
        let mut progress = |fraction: f64| match callback {
            // SAFETY: the caller supplied the callback and its data.
            Some(f) => unsafe { f(user_data, fraction) == 0 },
            None => true,
        };
        let model_prior = if use_prior && !prior_model.is_null() {
            let m = &unsafe { &*prior_model }.model;
            if m.vertex_count() != t.template.mesh.vertex_count() || m.triangles != t.template.mesh.triangles {
                return Err(FfiError::invalid(format!(
                    "options.prior_model has {} vertices and {} triangles, the template {} and {}: a prior needs the template's topology",
                    m.vertex_count(),
                    m.triangles.len(),
                    t.template.mesh.vertex_count(),
                    t.template.mesh.triangle_count()
                )));
            }
            Some(ShapePrior::from_model(m))
        } else {
            None
        };
        // model_prior is only ever set with use_prior.
        let prior = model_prior.as_ref().or(t.prior.as_ref().filter(|_| use_prior));
        // No landmarks: the face, its units and pose are found in the scan.
        let detection = DetectionOptions::default();
        let landmarks = if lm.is_empty() {
            ScanLandmarks::Detected(&detection)
        } else {
            ScanLandmarks::Given(&lm)
        };
        let input = RegistrationInput::new(&t.template, s, landmarks)
            .with_prior(prior)
            .with_options(opts)
            .with_progress(&mut progress);
        let result = register(input)?;
        give(out, mf_registration { result })
    })
}

/// Finds the face in `scan` (any frame, orientation and unit) and writes the
/// template's landmarks on it, in the scan's frame and units: `count` is the
/// capacity in landmarks, at least the template's landmark count (68 for the
/// built-in one); `points` receives 3 doubles per landmark (x, y, z per landmark, NaN where the scan does not show
/// it), `confidence` (may be NULL) one value per landmark in [0, 1] (the pose's
/// score times the share of the face the scan shows, lowered by the landmark's
/// distance from the scan: all small for a scan of the back of a head). The template's
/// shape prior (the built-in ICT prior for templates of its topology) is
/// fitted to read them off; a template without one is placed rigidly.
/// `MF_ERROR_NO_OVERLAP` when the scan shows no face or more than one.
///
/// # Safety
/// Handles valid; `points` writable for `3 * count` doubles, `confidence`
/// NULL or writable for `count`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_detect_landmarks(
    template: *const mf_template,
    scan: *const mf_mesh,
    points: *mut f64,
    confidence: *mut f64,
    count: usize,
) -> mf_status {
    boundary(|| {
        let t = unsafe { borrow(template, "template") }?;
        let s = &unsafe { borrow(scan, "scan") }?.mesh;
        let n = t.template.landmarks.len();
        let points = OutArray::new(points, count.saturating_mul(3), "points (3 doubles per landmark)");
        let confidence = OutArray::new(confidence, count, "confidence");
        // Checked before the search, which takes a while.
        points.check(3 * n)?;
        confidence.check(n)?;
        let d = detect_landmarks(&t.template, t.prior.as_ref(), s, &DetectionOptions::default())?;
        unsafe {
            points.write(d.landmarks.iter().flat_map(|p| [p.x, p.y, p.z]));
            confidence.write(d.confidence.iter().copied());
        }
        Ok(())
    })
}

/// Frees a registration result (NULL accepted).
///
/// # Safety
/// `registration` NULL or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_registration_destroy(registration: *mut mf_registration) {
    unsafe { destroy(registration) }
}

/// The registered mesh (template topology, scan frame and units) as a new mesh handle.
///
/// # Safety
/// `registration` valid; `out` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_registration_get_mesh(
    registration: *const mf_registration,
    out: *mut *mut mf_mesh,
) -> mf_status {
    boundary(|| {
        let r = unsafe { borrow(registration, "registration") }?;
        give(
            out,
            mf_mesh {
                mesh: r.result.mesh.clone(),
            },
        )
    })
}

/// Deprecated (until 1.0): the former name of `mf_registration_get_mesh`.
///
/// # Safety
/// As for `mf_registration_get_mesh`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_registration_get_mesh")]
pub unsafe extern "C" fn mf_registration_mesh(
    registration: *const mf_registration,
    out: *mut *mut mf_mesh,
) -> mf_status {
    unsafe { mf_registration_get_mesh(registration, out) }
}

/// Per template vertex: `flags[i]` = 1 when vertex `i` has a valid
/// correspondence at the end (`v_corresp`), and `distances[i]` its distance
/// to the scan surface (scan units). Either array may be NULL; each holds
/// `count` entries, at least the template's vertex count.
///
/// # Safety
/// `registration` valid; arrays NULL or writable for `count` entries.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_registration_get_vertices(
    registration: *const mf_registration,
    flags: *mut u8,
    distances: *mut f64,
    count: usize,
) -> mf_status {
    boundary(|| {
        let r = &unsafe { borrow(registration, "registration") }?.result;
        let flags = OutArray::new(flags, count, "flags");
        let distances = OutArray::new(distances, count, "distances");
        flags.check(r.corresponded.len())?;
        distances.check(r.distances.len())?;
        unsafe {
            flags.write(r.corresponded.iter().map(|&c| c as u8));
            distances.write(r.distances.iter().copied());
        }
        Ok(())
    })
}

/// Deprecated (until 1.0): the former name of `mf_registration_get_vertices`.
///
/// # Safety
/// As for `mf_registration_get_vertices`.
#[unsafe(no_mangle)]
#[deprecated(note = "use mf_registration_get_vertices")]
pub unsafe extern "C" fn mf_registration_vertices(
    registration: *const mf_registration,
    flags: *mut u8,
    distances: *mut f64,
    count: usize,
) -> mf_status {
    unsafe { mf_registration_get_vertices(registration, flags, distances, count) }
}

/// The quality metrics and timings of a registration.
///
/// # Safety
/// `registration` valid; `out` writable with `struct_size` set.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn mf_registration_get_metrics(
    registration: *const mf_registration,
    out: *mut mf_registration_metrics,
) -> mf_status {
    boundary(|| {
        let r = &unsafe { borrow(registration, "registration") }?.result;
        let out = out_ptr(out, "out")?;
        let metrics = mf_registration_metrics::from(r);
        unsafe { versioned::write(out, metrics) }
    })
}
