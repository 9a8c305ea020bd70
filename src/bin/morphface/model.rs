//! What the model commands (`commands/{build_model,fit,reconstruct,
//! export_model,import_model,evaluate,...}.rs`) share: training manifests,
//! mesh loading, landmark lists, JSON reports, and the fit behind both fit
//! and reconstruct.

use super::{Result, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::model::build::TrainingFace;
use morphface::model::fit::{FitOptions, ModelFit, fit_colour, fit_mesh};
use morphface::model::morphable::{ModelError, MorphableModel};
use nalgebra::Point3;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A training manifest: CSV with the header `mesh,identity,expression`
/// (paths relative to the manifest; `neutral` marks each identity's neutral face).
pub(crate) struct Manifest {
    pub meshes: Vec<PathBuf>,
    pub faces: Vec<TrainingFace>,
}

pub(crate) fn read_manifest(path: &Path) -> Result<Manifest> {
    let base = path.parent().unwrap_or(Path::new("."));
    let mut manifest = Manifest {
        meshes: Vec::new(),
        faces: Vec::new(),
    };
    for (line, mut fields) in crate::table::read_columns(path, &["mesh", "identity", "expression"])? {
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
pub(crate) fn mesh_loader(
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

/// Reads the vertex colours of training mesh `i` (RGB in [0, 1]), `None` without.
pub(crate) fn colour_loader(
    meshes: &[PathBuf],
) -> impl Fn(usize) -> std::result::Result<Option<Vec<[f64; 3]>>, ModelError> + Sync + '_ {
    move |i| {
        let m = io::read_mesh(&meshes[i]).map_err(ModelError::Io)?;
        Ok(m.colors.map(|c| c.into_iter().map(morphface::mesh::rgb_unit).collect()))
    }
}

pub(crate) fn landmarks_for(vertex_count: usize, path: Option<&Path>) -> Result<Vec<u32>> {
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

pub(crate) fn write_json(path: Option<&Path>, value: &impl Serialize, print: bool) -> Result<()> {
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

pub(crate) struct FitRequest<'a> {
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
pub(crate) struct FitReport<'a> {
    model: String,
    mesh: String,
    observed_vertices: usize,
    vertices: usize,
    coefficients: &'a morphface::model::morphable::Coefficients,
    rms_residual: f64,
    /// RMS colour difference at the observed vertices (RGB in [0, 1]), when
    /// the model has colour and the mesh vertex colours.
    #[serde(skip_serializing_if = "Option::is_none")]
    colour_rms_residual: Option<f64>,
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

pub(crate) fn fit(a: FitRequest) -> Result<()> {
    let t = std::time::Instant::now();
    let model = MorphableModel::open(a.model).map_err(|e| e.to_string())?;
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
    let (mut fit, positions): (ModelFit, Vec<Point3<f64>>) = match a.reconstruct_blend_rings {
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
    // The colour, when both the model and the mesh have it, fitted at the same vertices.
    let colour_fit = match (&model.colour, &mesh.colors) {
        (Some(_), Some(c)) => {
            let rgb: Vec<[f64; 3]> = c.iter().map(|&k| morphface::mesh::rgb_unit(k)).collect();
            Some(fit_colour(&model, &rgb, observed.as_deref(), None).map_err(|e| format!("colour fit failed: {e}"))?)
        }
        _ => None,
    };
    let fit_seconds = t_fit.elapsed().as_secs_f64();
    let mut out_mesh = TriMesh::new(positions, model.triangles.clone());
    out_mesh.colors = match &colour_fit {
        // A reconstruction keeps the observed vertices' own colours, as it keeps their positions.
        Some(f) if a.reconstruct_blend_rings.is_some() => {
            let mut keep = vec![observed.is_none(); mesh.vertex_count()];
            observed.iter().flatten().for_each(|&v| keep[v as usize] = true);
            let own = mesh.colors.as_ref().expect("the colour fit read them");
            Some(
                f.colours
                    .iter()
                    .enumerate()
                    .map(|(v, &c)| {
                        if keep[v] {
                            own[v]
                        } else {
                            morphface::mesh::rgba_from_unit(c)
                        }
                    })
                    .collect(),
            )
        }
        Some(f) => Some(f.colours.iter().map(|&c| morphface::mesh::rgba_from_unit(c)).collect()),
        // The model's mean colour when the mesh has none.
        None => model
            .colour_instance(&fit.coefficients)
            .map_err(|e| e.to_string())?
            .map(|rgb| rgb.into_iter().map(morphface::mesh::rgba_from_unit).collect()),
    };
    if let Some(f) = &colour_fit {
        fit.coefficients.colour.clone_from(&f.coefficients);
    }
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
        colour_rms_residual: colour_fit.as_ref().map(|f| f.rms_residual),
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

#[cfg(not(feature = "hdf5"))]
pub(crate) const NO_HDF5: &str = "this morphface was built without HDF5 support; rebuild with the default features (HDF5 compiled in) or `--features hdf5` (the system libhdf5-dev)";
