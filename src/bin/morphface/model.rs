//! The model commands: build-model, fit, reconstruct, export-model,
//! import-model, evaluate, synth-faces, sample, animate, caricature.

use super::{Result, emit, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::model::build::{BuildOptions, PcaMethod, TrainingFace, Truncation, build_model};
use morphface::model::fit::{FitOptions, ModelFit, fit_mesh};
use morphface::model::morphable::{ModelError, MorphableModel};
use nalgebra::Point3;
use serde::Serialize;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Euclidean norm of coefficients in standard-deviation units.
fn norm(c: &[f64]) -> f64 {
    c.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A training manifest: CSV with the header `mesh,identity,expression`
/// (paths relative to the manifest; `neutral` marks each identity's neutral face).
pub struct Manifest {
    pub meshes: Vec<PathBuf>,
    pub faces: Vec<TrainingFace>,
}

pub fn read_manifest(path: &Path) -> Result<Manifest> {
    let base = path.parent().unwrap_or(Path::new("."));
    let mut manifest = Manifest {
        meshes: Vec::new(),
        faces: Vec::new(),
    };
    for (line, mut fields) in super::table::read_columns(path, &["mesh", "identity", "expression"])? {
        if fields[0].is_empty() {
            return Err(format!("{}: row {line} has no mesh path", path.display()));
        }
        let expression = fields.pop().unwrap_or_default();
        let identity = fields.pop().unwrap_or_default();
        manifest.meshes.push(base.join(&fields[0]));
        manifest.faces.push(TrainingFace { identity, expression });
    }
    if manifest.faces.is_empty() {
        return Err(format!("{}: no faces listed", path.display()));
    }
    Ok(manifest)
}

/// Loads meshes of a manifest, each checked against the first's topology.
fn mesh_loader(
    meshes: &[PathBuf],
    triangles: Vec<[u32; 3]>,
) -> impl Fn(usize) -> std::result::Result<Vec<Point3<f64>>, ModelError> + Sync + '_ {
    move |i| {
        let m = io::read_mesh(&meshes[i]).map_err(ModelError::Io)?;
        if m.triangles != triangles {
            return Err(ModelError::Training(format!(
                "{} does not have the topology of the first neutral face ({} vertices, {} triangles; expected {} triangles, the same ones)",
                meshes[i].display(),
                m.vertex_count(),
                m.triangle_count(),
                triangles.len()
            )));
        }
        Ok(m.positions)
    }
}

fn landmarks_for(vertex_count: usize, path: Option<&Path>) -> Result<Vec<u32>> {
    match path {
        Some(p) => morphface::io::landmarks::read_vertex_indices(p).map_err(|e| e.to_string()),
        None => {
            let t = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
            Ok(if t.mesh.vertex_count() == vertex_count {
                t.landmarks.clone()
            } else {
                Vec::new()
            })
        }
    }
}

fn write_json(path: Option<&Path>, value: &impl Serialize, print: bool) -> Result<()> {
    let json = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    if let Some(p) = path {
        io::write_atomically(p, |w| w.write_all(json.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    if print {
        println!("{json}");
    }
    Ok(())
}

pub struct BuildRequest<'a> {
    pub manifest: &'a Path,
    pub out: &'a Path,
    pub identity_components: usize,
    pub expression_components: usize,
    pub retained_variance: Option<f64>,
    pub method: &'a str,
    pub landmarks: Option<&'a Path>,
    pub memory_budget: usize,
    pub align: &'a str,
    pub report: Option<&'a Path>,
    pub plot: Option<&'a Path>,
    pub json: bool,
}

pub fn build(a: BuildRequest) -> Result<()> {
    let manifest = read_manifest(a.manifest)?;
    let first_neutral = manifest
        .faces
        .iter()
        .position(|f| f.expression == "neutral")
        .ok_or_else(|| format!("{}: no face is marked neutral", a.manifest.display()))?;
    let first = load(&manifest.meshes[first_neutral])?;
    let method = match a.method {
        "auto" => PcaMethod::Auto,
        "exact" => PcaMethod::Exact,
        "randomized" => PcaMethod::Randomized {
            oversampling: 10,
            power_iterations: 3,
        },
        m => return Err(format!("unknown --method '{m}' (auto, exact, randomized)")),
    };
    let truncation = |count: usize| match a.retained_variance {
        Some(f) => Truncation::Variance(f),
        None => Truncation::Count(count),
    };
    let options = BuildOptions {
        identity: truncation(a.identity_components),
        expression: truncation(a.expression_components),
        method,
        memory_budget: a.memory_budget,
        alignment: match a.align {
            "none" => morphface::model::Alignment::None,
            "rigid" => morphface::model::Alignment::Rigid,
            "similarity" => morphface::model::Alignment::Similarity,
            m => return Err(format!("unknown --align '{m}' (none, rigid, similarity)")),
        },
        ..BuildOptions::default()
    };
    let landmarks = landmarks_for(first.vertex_count(), a.landmarks)?;
    let loader = mesh_loader(&manifest.meshes, first.triangles.clone());
    let (model, report) = build_model(&manifest.faces, &loader, first.triangles.clone(), landmarks, &options)
        .map_err(|e| format!("building the model: {e}"))?;
    model.save(a.out).map_err(|e| e.to_string())?;
    if let Some(p) = a.plot {
        use morphface::model::evaluate::compactness;
        let (ci, ce) = (compactness(&model.identity), compactness(&model.expression));
        super::plot::curves(
            p,
            "Compactness",
            "components",
            "fraction of the variance retained",
            &[
                super::plot::Series {
                    name: "identity",
                    points: &ci,
                },
                super::plot::Series {
                    name: "expression",
                    points: &ce,
                },
            ],
        )?;
    }
    eprintln!(
        "built {}: {} identities, {} expressive faces -> {} identity ({:.1} % variance) and {} expression components ({:.1} %), PCA: {}, {:.2} s",
        a.out.display(),
        report.identities,
        report.expression_samples,
        report.identity_components,
        100.0 * report.identity_retained,
        report.expression_components,
        100.0 * report.expression_retained,
        report.method,
        report.seconds
    );
    write_json(a.report, &report, a.json)
}

pub struct FitRequest<'a> {
    pub model: &'a Path,
    pub mesh: &'a Path,
    pub observed: Option<&'a Path>,
    pub out: &'a Path,
    pub report: Option<&'a Path>,
    pub uncertainty: Option<&'a Path>,
    pub rigid: bool,
    pub robust: bool,
    pub identity_components: Option<usize>,
    pub expression_components: Option<usize>,
    pub reconstruct_blend_rings: Option<usize>,
    pub json: bool,
}

#[derive(Serialize)]
struct FitReport<'a> {
    model: String,
    mesh: String,
    observed_vertices: usize,
    vertices: usize,
    coefficients: &'a morphface::model::morphable::Coefficients,
    rms_residual: f64,
    noise_sd: f64,
    pose_scale: f64,
    pose_rotation: [[f64; 3]; 3],
    pose_translation: [f64; 3],
    posterior_sd_mean_observed: f64,
    posterior_sd_mean_unobserved: Option<f64>,
    /// The fit alone (posterior included), without reading and writing files.
    fit_seconds: f64,
    seconds: f64,
}

pub fn fit(a: FitRequest) -> Result<()> {
    let t = std::time::Instant::now();
    let model = MorphableModel::load(a.model).map_err(|e| e.to_string())?;
    let mesh = load(a.mesh)?;
    if mesh.vertex_count() != model.vertex_count() {
        return Err(format!(
            "{} has {} vertices, the model {} (fit takes a mesh in the model's topology, e.g. a registered scan)",
            a.mesh.display(),
            mesh.vertex_count(),
            model.vertex_count()
        ));
    }
    let observed: Option<Vec<u32>> = match a.observed {
        Some(p) => Some(io::landmarks::read_vertex_indices(p).map_err(|e| e.to_string())?),
        None => None,
    };
    let options = FitOptions {
        rigid: a.rigid,
        robust: a.robust,
        identity_components: a.identity_components,
        expression_components: a.expression_components,
        ..FitOptions::default()
    };
    let t_fit = std::time::Instant::now();
    let (fit, positions): (ModelFit, Vec<Point3<f64>>) = match a.reconstruct_blend_rings {
        Some(rings) => {
            let all: Vec<u32> = (0..mesh.vertex_count() as u32).collect();
            let r = morphface::apps::reconstruct_occluded(
                &model,
                &mesh.positions,
                observed.as_deref().unwrap_or(&all),
                rings,
                &options,
            )
            .map_err(|e| format!("reconstruction failed: {e}"))?;
            (r.fit, r.positions)
        }
        None => {
            let f = fit_mesh(&model, &mesh.positions, observed.as_deref(), &options)
                .map_err(|e| format!("fit failed: {e}"))?;
            let p = f.positions.clone();
            (f, p)
        }
    };
    let fit_seconds = t_fit.elapsed().as_secs_f64();
    let out_mesh = TriMesh::new(positions, model.triangles.clone());
    io::write_mesh(a.out, &out_mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
    if let Some(p) = a.uncertainty {
        let text: String = fit.vertex_sd.iter().map(|s| format!("{s}\n")).collect();
        io::write_atomically(p, |w| w.write_all(text.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    let n = model.vertex_count();
    let mut is_observed = vec![observed.is_none(); n];
    for &v in observed.iter().flatten() {
        is_observed[v as usize] = true;
    }
    let mean_where = |want: bool| -> Option<f64> {
        let vals: Vec<f64> = (0..n)
            .filter(|&v| is_observed[v] == want)
            .map(|v| fit.vertex_sd[v])
            .collect();
        (!vals.is_empty()).then(|| vals.iter().sum::<f64>() / vals.len() as f64)
    };
    let r = fit.pose.rotation.matrix();
    let report = FitReport {
        model: a.model.display().to_string(),
        mesh: a.mesh.display().to_string(),
        observed_vertices: is_observed.iter().filter(|o| **o).count(),
        vertices: n,
        coefficients: &fit.coefficients,
        rms_residual: fit.rms_residual,
        noise_sd: fit.noise_sd,
        pose_scale: fit.pose.scale,
        pose_rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[(i, j)])),
        pose_translation: [fit.pose.translation.x, fit.pose.translation.y, fit.pose.translation.z],
        posterior_sd_mean_observed: mean_where(true).unwrap_or(0.0),
        posterior_sd_mean_unobserved: mean_where(false),
        fit_seconds,
        seconds: t.elapsed().as_secs_f64(),
    };
    eprintln!(
        "fitted {} to {} ({} of {} vertices observed): RMS residual {:.4}, noise sd {:.4} -> {}",
        a.model.display(),
        a.mesh.display(),
        report.observed_vertices,
        n,
        fit.rms_residual,
        fit.noise_sd,
        a.out.display()
    );
    write_json(a.report, &report, a.json)
}

pub fn export(model: &Path, format: &str, out: &Path) -> Result<Value> {
    let m = MorphableModel::load(model).map_err(|e| e.to_string())?;
    match format {
        "bfm2017-h5" => export_h5(&m, out),
        "npz" => m.save(out).map_err(|e| e.to_string()),
        f => Err(format!("unknown --format '{f}' (bfm2017-h5, npz)")),
    }?;
    eprintln!("exported {} -> {} ({format})", model.display(), out.display());
    Ok(json!({"model": model, "format": format, "out": out}))
}

#[cfg(feature = "hdf5")]
fn export_h5(m: &MorphableModel, out: &Path) -> Result<()> {
    morphface::model::hdf5::export_bfm2017(m, out).map_err(|e| e.to_string())
}

#[cfg(not(feature = "hdf5"))]
fn export_h5(_: &MorphableModel, _: &Path) -> Result<()> {
    Err(NO_HDF5.into())
}

#[cfg(not(feature = "hdf5"))]
const NO_HDF5: &str = "this morphface was built without HDF5 support; rebuild with `cargo build --release --features hdf5` (needs libhdf5-dev)";

#[cfg(feature = "hdf5")]
fn import_h5(input: &Path) -> Result<MorphableModel> {
    morphface::model::hdf5::import_bfm2017(input).map_err(|e| e.to_string())
}

#[cfg(not(feature = "hdf5"))]
fn import_h5(_: &Path) -> Result<MorphableModel> {
    Err(NO_HDF5.into())
}

pub fn import(format: &str, input: &Path, out: &Path, expression_sd: f64) -> Result<Value> {
    let m = match format {
        "bfm2017-h5" => import_h5(input)?,
        "ict-npz" => {
            let ict = morphface::model::ict::IctModel::load(input).map_err(|e| e.to_string())?;
            MorphableModel::from_ict(&ict, expression_sd).map_err(|e| e.to_string())?
        }
        f => return Err(format!("unknown --format '{f}' (bfm2017-h5, ict-npz)")),
    };
    m.save(out).map_err(|e| e.to_string())?;
    eprintln!(
        "imported {} ({format}) -> {}: {} vertices, {} identity and {} expression components",
        input.display(),
        out.display(),
        m.vertex_count(),
        m.identity.components(),
        m.expression.components()
    );
    Ok(json!({
        "input": input,
        "format": format,
        "out": out,
        "vertices": m.vertex_count(),
        "identity_components": m.identity.components(),
        "expression_components": m.expression.components(),
    }))
}

pub fn evaluate(manifest_path: &Path, out: &Path, folds: usize, samples: usize) -> Result<Value> {
    use morphface::model::evaluate::{compactness, generalisation, specificity, write_curve_csv};
    let manifest = read_manifest(manifest_path)?;
    let first_neutral = manifest
        .faces
        .iter()
        .position(|f| f.expression == "neutral")
        .ok_or_else(|| format!("{}: no face is marked neutral", manifest_path.display()))?;
    let first = load(&manifest.meshes[first_neutral])?;
    let loader = mesh_loader(&manifest.meshes, first.triangles.clone());
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let options = BuildOptions::default();
    let (model, _) = build_model(&manifest.faces, &loader, first.triangles.clone(), Vec::new(), &options)
        .map_err(|e| format!("building the model: {e}"))?;
    let err = |e: ModelError| e.to_string();
    write_curve_csv(&out.join("compactness_identity.csv"), &compactness(&model.identity)).map_err(err)?;
    write_curve_csv(&out.join("compactness_expression.csv"), &compactness(&model.expression)).map_err(err)?;
    let max = model.identity.components().max(1);
    let counts: Vec<usize> = [1, 2, 5, 10, 20, 30, 40, 60, 80]
        .into_iter()
        .filter(|&k| k < max)
        .chain([max])
        .collect();
    let g = generalisation(&manifest.faces, &loader, &first.triangles, &counts, folds, &options).map_err(err)?;
    write_curve_csv(&out.join("generalisation.csv"), &g).map_err(err)?;
    let neutrals: Vec<Vec<Point3<f64>>> = manifest
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| f.expression == "neutral")
        .map(|(i, _)| loader(i))
        .collect::<std::result::Result<_, _>>()
        .map_err(err)?;
    let s = specificity(&model, &neutrals, &counts, samples, 1).map_err(err)?;
    write_curve_csv(&out.join("specificity.csv"), &s).map_err(err)?;
    use super::plot::{Series, curves};
    let (ci, ce) = (compactness(&model.identity), compactness(&model.expression));
    curves(
        &out.join("compactness.png"),
        "Compactness",
        "components",
        "fraction of the variance retained",
        &[
            Series {
                name: "identity",
                points: &ci,
            },
            Series {
                name: "expression",
                points: &ce,
            },
        ],
    )?;
    curves(
        &out.join("generalisation.png"),
        &format!("Generalisation (leave one identity out, {folds} folds)"),
        "identity components",
        "mean vertex error (data units), ±1 sd",
        &[Series {
            name: "held-out faces",
            points: &g,
        }],
    )?;
    curves(
        &out.join("specificity.png"),
        &format!("Specificity ({samples} random faces)"),
        "identity components",
        "distance to the nearest training face, ±1 sd",
        &[Series {
            name: "random neutral faces",
            points: &s,
        }],
    )?;
    for (name, c) in [("generalisation", &g), ("specificity", &s)] {
        let line: Vec<String> = c.iter().map(|p| format!("{}: {:.3}", p.components, p.mean)).collect();
        eprintln!("{name} (components: mean vertex error): {}", line.join(", "));
    }
    eprintln!(
        "wrote compactness, generalisation and specificity as CSV and PNG to {}",
        out.display()
    );
    let curve = |c: &[morphface::model::evaluate::CurvePoint]| -> Vec<Value> {
        c.iter()
            .map(|p| json!({"components": p.components, "mean": p.mean, "sd": p.sd}))
            .collect()
    };
    Ok(json!({
        "out": out,
        "faces": manifest.faces.len(),
        "folds": folds,
        "samples": samples,
        "compactness_identity": curve(&ci),
        "compactness_expression": curve(&ce),
        "generalisation": curve(&g),
        "specificity": curve(&s),
    }))
}

pub fn synth_faces(
    model: &Path,
    out: &Path,
    identities: std::ops::Range<usize>,
    expressions: &str,
    detail_mm: f64,
    seed: u64,
) -> Result<Value> {
    use morphface::model::ict::{Expression, IctModel};
    if !(detail_mm.is_finite() && detail_mm >= 0.0) {
        return Err(format!(
            "--detail-mm must be a finite non-negative number, got {detail_mm}"
        ));
    }
    if identities.is_empty() {
        return Err("--identities must be at least 1".into());
    }
    let mut list = vec![Expression::Neutral];
    if expressions == "all" {
        list = Expression::ALL.to_vec();
    } else {
        for name in expressions.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            let e = Expression::ALL.into_iter().find(|e| e.name() == name).ok_or_else(|| {
                format!("unknown expression '{name}' (neutral, happy, sad, surprise, anger, disgust, fear)")
            })?;
            if !list.contains(&e) {
                list.push(e);
            }
        }
    }
    let ict = IctModel::load(model).map_err(|e| e.to_string())?;
    let dir = out.join("faces");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut csv = String::from("mesh,identity,expression\n");
    let count = identities.len();
    // One person at a time keeps memory flat for large sets.
    for person in identities {
        for f in morphface::synth::face_set(&ict, person..person + 1, &list, detail_mm, seed) {
            let name = format!("faces/p{:05}_{}.ply", f.identity, f.expression.name());
            let mesh = TriMesh::new(f.positions, ict.neutral.triangles.clone());
            io::write_mesh(
                out.join(&name),
                &mesh,
                WriteOptions {
                    binary: true,
                    single_precision: true,
                },
            )
            .map_err(|e| e.to_string())?;
            csv.push_str(&format!("{name},p{:05},{}\n", f.identity, f.expression.name()));
        }
    }
    let manifest = out.join("train.csv");
    io::write_atomically(&manifest, |w| w.write_all(csv.as_bytes()).map_err(io::IoError::stream))
        .map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {count} people x {} expressions to {} (manifest {})",
        list.len(),
        dir.display(),
        manifest.display()
    );
    Ok(json!({
        "identities": count,
        "expressions": list.iter().map(|e| e.name()).collect::<Vec<_>>(),
        "faces": count * list.len(),
        "manifest": manifest,
    }))
}

pub fn caricature(model_path: &Path, mesh_path: &Path, factor: f64, out: &Path) -> Result<Value> {
    if !factor.is_finite() {
        return Err(format!("--factor must be finite, got {factor}"));
    }
    let model = MorphableModel::load(model_path).map_err(|e| e.to_string())?;
    let mesh = load(mesh_path)?;
    let fit = fit_mesh(
        &model,
        &mesh.positions,
        None,
        &FitOptions {
            rigid: true,
            ..FitOptions::default()
        },
    )
    .map_err(|e| format!("fit failed: {e}"))?;
    let c = morphface::apps::model_caricature(&fit.coefficients, factor);
    let face = model.instance(&c).map_err(|e| e.to_string())?;
    // The person's detail outside the model's span is kept as it is.
    let positions: Vec<Point3<f64>> = face
        .iter()
        .zip(&fit.positions)
        .zip(&mesh.positions)
        .map(|((p, f), m)| fit.pose.apply(p) + (m - f))
        .collect();
    io::write_mesh(
        out,
        &TriMesh::new(positions, model.triangles.clone()),
        WriteOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    eprintln!("caricature x{factor} of {} -> {}", mesh_path.display(), out.display());
    Ok(json!({
        "mesh": mesh_path,
        "out": out,
        "factor": factor,
        "fit_rms_residual": fit.rms_residual,
        "identity_norm_sd": norm(&fit.coefficients.identity),
        "caricature_identity_norm_sd": norm(&c.identity),
    }))
}

pub fn sample(model_path: &Path, out: &Path, count: usize, spread: f64, neutral: bool, seed: u64) -> Result<Value> {
    if !(spread.is_finite() && spread >= 0.0) || count == 0 || count > 100_000 {
        return Err("--count must be in 1..=100000 and --spread finite and non-negative".into());
    }
    let model = MorphableModel::load(model_path).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut files = Vec::with_capacity(count);
    for i in 0..count {
        let mut c = model.random_coefficients(seed.wrapping_add(i as u64));
        c.identity.iter_mut().for_each(|x| *x *= spread);
        c.expression.iter_mut().for_each(|x| *x *= spread);
        if neutral {
            c.expression.clear();
        }
        let mesh = model.mesh(&c).map_err(|e| e.to_string())?;
        let path = out.join(format!("sample_{i:04}.ply"));
        io::write_mesh(&path, &mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
        files.push(json!({"file": path, "identity": c.identity, "expression": c.expression}));
    }
    eprintln!("wrote {count} random faces to {}", out.display());
    Ok(json!({"out": out, "count": count, "spread": spread, "neutral": neutral, "seed": seed, "samples": files}))
}

pub fn animate(model_path: &Path, face: &Path, expression: &Path, frames: usize, out: &Path) -> Result<Value> {
    if !(2..=10_000).contains(&frames) {
        return Err(format!("--frames must be in 2..=10000, got {frames}"));
    }
    let model = MorphableModel::load(model_path).map_err(|e| e.to_string())?;
    let options = FitOptions {
        rigid: true,
        ..FitOptions::default()
    };
    let fit = |p: &Path| -> Result<ModelFit> {
        let m = load(p)?;
        fit_mesh(&model, &m.positions, None, &options).map_err(|e| format!("{}: fit failed: {e}", p.display()))
    };
    let (person, expr) = (fit(face)?, fit(expression)?);
    let start = morphface::model::morphable::Coefficients {
        identity: person.coefficients.identity.clone(),
        expression: Vec::new(),
    };
    let end = expr.coefficients.with_identity_of(&person.coefficients);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    for f in 0..frames {
        let c = start.lerp(&end, f as f64 / (frames - 1) as f64);
        let positions: Vec<Point3<f64>> = model
            .instance(&c)
            .map_err(|e| e.to_string())?
            .iter()
            .map(|p| person.pose.apply(p))
            .collect();
        io::write_mesh(
            out.join(format!("frame_{f:04}.ply")),
            &TriMesh::new(positions, model.triangles.clone()),
            WriteOptions::default(),
        )
        .map_err(|e| e.to_string())?;
    }
    eprintln!(
        "wrote {frames} frames to {}: {}'s person from neutral to {}'s expression",
        out.display(),
        face.display(),
        expression.display()
    );
    Ok(json!({
        "out": out,
        "frames": frames,
        "face_fit_rms_residual": person.rms_residual,
        "expression_fit_rms_residual": expr.rms_residual,
        "identity": person.coefficients.identity,
        "expression": end.expression,
    }))
}

/// `morphface sample`.
#[derive(clap::Args)]
pub(crate) struct SampleArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 10)]
    count: usize,
    /// Scale of the coefficients (1: the model's distribution).
    #[arg(long, default_value_t = 1.0)]
    spread: f64,
    /// Neutral faces only.
    #[arg(long)]
    neutral: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SampleArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let SampleArgs {
            model: m,
            out,
            count,
            spread,
            neutral,
            seed,
        } = self;
        emit(json, sample(&m, &out, count, spread, neutral, seed))
    }
}

/// `morphface animate`.
#[derive(clap::Args)]
pub(crate) struct AnimateArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    face: PathBuf,
    #[arg(long)]
    expression: PathBuf,
    #[arg(long, default_value_t = 12)]
    frames: usize,
    #[arg(long)]
    out: PathBuf,
}

impl AnimateArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let AnimateArgs {
            model: m,
            face,
            expression,
            frames,
            out,
        } = self;
        emit(json, animate(&m, &face, &expression, frames, &out))
    }
}

/// `morphface caricature`.
#[derive(clap::Args)]
pub(crate) struct CaricatureArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long, default_value_t = 1.8)]
    factor: f64,
    #[arg(long)]
    out: PathBuf,
}

impl CaricatureArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let CaricatureArgs {
            model: m,
            mesh,
            factor,
            out,
        } = self;
        emit(json, caricature(&m, &mesh, factor, &out))
    }
}

/// `morphface synth-faces`.
#[derive(clap::Args)]
pub(crate) struct SynthFacesArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 20)]
    identities: usize,
    /// Index of the first person (sets of different first indices do not share people).
    #[arg(long, default_value_t = 0)]
    first_identity: usize,
    /// Comma-separated expressions, or "all" (neutral is always included).
    #[arg(long, default_value = "all")]
    expressions: String,
    #[arg(long, default_value_t = 1.5)]
    detail_mm: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SynthFacesArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let SynthFacesArgs {
            model: m,
            out,
            identities,
            first_identity,
            expressions,
            detail_mm,
            seed,
        } = self;
        emit(
            json,
            synth_faces(
                &m,
                &out,
                first_identity..first_identity + identities,
                &expressions,
                detail_mm,
                seed,
            ),
        )
    }
}

/// `morphface build-model`.
#[derive(clap::Args)]
pub(crate) struct BuildModelArgs {
    #[arg(long)]
    manifest: PathBuf,
    /// The model file (.npz, see the library's model documentation).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 40)]
    identity_components: usize,
    #[arg(long, default_value_t = 40)]
    expression_components: usize,
    /// Keep the fewest components that retain this fraction of the variance instead of a count.
    #[arg(long)]
    retained_variance: Option<f64>,
    /// auto (exact while the faces fit in 2 GiB), exact, randomized (streaming).
    #[arg(long, default_value = "auto")]
    method: String,
    /// Landmark vertex indices, one per line (default: the ICT template's when the topology is ICT's).
    #[arg(long)]
    landmarks: Option<PathBuf>,
    /// Procrustes alignment of the faces first: none (they share a frame), rigid, or
    /// similarity (also one size: for faces in different units).
    #[arg(long, default_value = "rigid")]
    align: String,
    /// Faces are held in memory up to this many MiB (as f64) and streamed from disk beyond.
    #[arg(long, default_value_t = 2048)]
    memory_budget_mib: usize,
    /// Write the build report as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Draw the compactness curves (variance retained against components) into this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
}

impl BuildModelArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let BuildModelArgs {
            manifest,
            out,
            identity_components,
            expression_components,
            retained_variance,
            method,
            landmarks,
            align,
            memory_budget_mib,
            report,
            plot,
        } = self;
        build(BuildRequest {
            manifest: &manifest,
            out: &out,
            identity_components,
            expression_components,
            retained_variance,
            method: &method,
            landmarks: landmarks.as_deref(),
            memory_budget: memory_budget_mib << 20,
            align: &align,
            report: report.as_deref(),
            plot: plot.as_deref(),
            json,
        })
    }
}

/// `morphface fit`.
#[derive(clap::Args)]
pub(crate) struct FitArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    observed: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    /// Write the coefficients, residual, noise and pose as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Write the posterior standard deviation of every vertex, one per line.
    #[arg(long)]
    uncertainty: Option<PathBuf>,
    /// Do not fit a pose (rotation and translation; scale from the mean
    /// face's alignment): the mesh is already in the model's frame.
    #[arg(long)]
    no_pose: bool,
    /// Down-weight outlying vertices (Huber, then Tukey's biweight).
    #[arg(long)]
    robust: bool,
    /// Identity components used (default: all).
    #[arg(long)]
    identity_components: Option<usize>,
    /// Expression components used (default: all).
    #[arg(long)]
    expression_components: Option<usize>,
}

impl FitArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let FitArgs {
            model: m,
            mesh,
            observed,
            out,
            report,
            uncertainty,
            no_pose,
            robust,
            identity_components,
            expression_components,
        } = self;
        fit(FitRequest {
            model: &m,
            mesh: &mesh,
            observed: observed.as_deref(),
            out: &out,
            report: report.as_deref(),
            uncertainty: uncertainty.as_deref(),
            rigid: !no_pose,
            robust,
            identity_components,
            expression_components,
            reconstruct_blend_rings: None,
            json,
        })
    }
}

/// `morphface reconstruct`.
#[derive(clap::Args)]
pub(crate) struct ReconstructArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    observed: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Rings of observed vertices over which registered and model faces are blended.
    #[arg(long, default_value_t = 4)]
    blend_rings: usize,
    /// Do not fit a pose (rotation and translation; scale from the mean
    /// face's alignment): the mesh is already in the model's frame.
    #[arg(long)]
    no_pose: bool,
    #[arg(long)]
    report: Option<PathBuf>,
    #[arg(long)]
    uncertainty: Option<PathBuf>,
}

impl ReconstructArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ReconstructArgs {
            model: m,
            mesh,
            observed,
            out,
            blend_rings,
            no_pose,
            report,
            uncertainty,
        } = self;
        fit(FitRequest {
            model: &m,
            mesh: &mesh,
            observed: Some(&observed),
            out: &out,
            report: report.as_deref(),
            uncertainty: uncertainty.as_deref(),
            rigid: !no_pose,
            robust: false,
            identity_components: None,
            expression_components: None,
            reconstruct_blend_rings: Some(blend_rings),
            json,
        })
    }
}

/// `morphface export-model`.
#[derive(clap::Args)]
pub(crate) struct ExportModelArgs {
    #[arg(long)]
    model: PathBuf,
    #[arg(long)]
    format: String,
    #[arg(long)]
    out: PathBuf,
}

impl ExportModelArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ExportModelArgs { model: m, format, out } = self;
        emit(json, export(&m, &format, &out))
    }
}

/// `morphface import-model`.
#[derive(clap::Args)]
pub(crate) struct ImportModelArgs {
    #[arg(long)]
    format: String,
    #[arg(long = "in")]
    input: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Standard deviation given to the ICT blendshape weights.
    #[arg(long, default_value_t = 0.5)]
    expression_sd: f64,
}

impl ImportModelArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ImportModelArgs {
            format,
            input,
            out,
            expression_sd,
        } = self;
        emit(json, import(&format, &input, &out, expression_sd))
    }
}

/// `morphface evaluate`.
#[derive(clap::Args)]
pub(crate) struct EvaluateArgs {
    #[arg(long)]
    manifest: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// Identities left out in turn (spread over the set).
    #[arg(long, default_value_t = 10)]
    folds: usize,
    /// Random samples for specificity.
    #[arg(long, default_value_t = 100)]
    samples: usize,
}

impl EvaluateArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let EvaluateArgs {
            manifest,
            out,
            folds,
            samples,
        } = self;
        emit(json, evaluate(&manifest, &out, folds, samples))
    }
}
