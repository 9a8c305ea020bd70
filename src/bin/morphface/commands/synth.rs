//! The scanner simulator: scans with known correspondence from the ICT model.

use crate::{Result, emit};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use std::path::{Path, PathBuf};

/// `morphface synth`.
#[derive(clap::Args)]
pub(crate) struct SynthArgs {
    /// The ICT model archive (ict_face_only.npz); without it, the built-in
    /// model (the template with the prior's 100 identity modes and 53
    /// expression shapes: the same faces to within 0.05 mm).
    #[arg(long)]
    model: Option<PathBuf>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value = "neutral")]
    expression: String,
    /// 1: frontal; 2: two views at ±35°.
    #[arg(long, default_value_t = 1)]
    views: usize,
    #[arg(long, default_value = "mm")]
    unit: String,
    /// hand, glasses, eye-sphere, hair (repeatable).
    #[arg(long)]
    occluder: Vec<String>,
    #[command(flatten)]
    defects: SynthDefects,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl SynthArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let SynthArgs {
            model,
            out,
            expression,
            views,
            unit,
            occluder,
            defects,
            seed,
        } = self;
        emit(
            json,
            synth(
                model.as_deref(),
                &out,
                &expression,
                views,
                &unit,
                &occluder,
                defects,
                seed,
            ),
        )
    }
}

/// The ICT model from its archive, or the built-in one.
pub(crate) fn load_ict(path: Option<&Path>) -> Result<morphface::model::ict::IctModel> {
    use morphface::model::ict::IctModel;
    match path {
        Some(p) => IctModel::load(p).map_err(|e| e.to_string()),
        None => IctModel::built_in().map_err(|e| format!("built-in ICT model: {e}")),
    }
}

/// The simulated scan's defects (`morphface synth` flags).
#[derive(clap::Args)]
struct SynthDefects {
    #[arg(long, default_value_t = 0.0)]
    outliers: f64,
    #[arg(long, default_value_t = 2.0)]
    landmark_noise_mm: f64,
    #[arg(long)]
    crop_mm: Option<f64>,
    /// Amplitude of personal shape detail outside the ICT model's span (mm).
    #[arg(long, default_value_t = 1.5)]
    detail_mm: f64,
    /// Scanner grid spacing (mm): 0.7 gives two-view scans of 130k-170k vertices.
    #[arg(long, default_value_t = 0.8)]
    resolution_mm: f64,
    /// Depth noise along the view ray, standard deviation (mm).
    #[arg(long, default_value_t = 0.15)]
    noise_mm: f64,
    /// Vertex colours: the person's synthetic albedo (the library's
    /// `synth::synthetic_albedo`, seeded by --seed, so one person has one
    /// skin in every expression); truth.ply carries the true colours.
    #[arg(long)]
    colour: bool,
}

#[allow(clippy::too_many_arguments)] // one argument per CLI flag group
fn synth(
    model_path: Option<&Path>,
    out: &Path,
    expression: &str,
    views: usize,
    unit: &str,
    occluders: &[String],
    defects: SynthDefects,
    seed: u64,
) -> Result<serde_json::Value> {
    for (name, v) in [
        ("--detail-mm", defects.detail_mm),
        ("--noise-mm", defects.noise_mm),
        ("--landmark-noise-mm", defects.landmark_noise_mm),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("{name} must be a finite non-negative number, got {v}"));
        }
    }
    if !(defects.resolution_mm.is_finite() && defects.resolution_mm >= 0.2) {
        return Err(format!(
            "--resolution-mm must be at least 0.2, got {}",
            defects.resolution_mm
        ));
    }
    if !(0.0..=1.0).contains(&defects.outliers) {
        return Err(format!("--outliers is a fraction in [0, 1], got {}", defects.outliers));
    }
    use morphface::model::ict::Expression;
    use morphface::synth::{Occluder, ScanSpec, Unit, simulate};
    let expression = Expression::ALL
        .into_iter()
        .find(|e| e.name() == expression)
        .ok_or_else(|| {
            format!("unknown expression '{expression}' (neutral, happy, sad, surprise, anger, disgust, fear)")
        })?;
    let unit = match unit {
        "mm" => Unit::Millimetres,
        "cm" => Unit::Centimetres,
        "m" => Unit::Metres,
        u => return Err(format!("unknown unit '{u}' (mm, cm, m)")),
    };
    let occluders = occluders
        .iter()
        .map(|o| match o.as_str() {
            "hand" => Ok(Occluder::Hand),
            "glasses" => Ok(Occluder::Glasses),
            "eye-sphere" => Ok(Occluder::EyeSphere),
            "hair" => Ok(Occluder::Hair),
            o => Err(format!("unknown occluder '{o}' (hand, glasses, eye-sphere, hair)")),
        })
        .collect::<Result<Vec<_>>>()?;
    let views_deg = match views {
        1 => vec![0.0],
        2 => vec![-35.0, 35.0],
        v => return Err(format!("--views must be 1 or 2, got {v}")),
    };
    let model = load_ict(model_path)?;
    let identity = morphface::synth::seeded_identity(seed, model.identity.len());
    let spec = ScanSpec {
        identity,
        expression,
        views_deg,
        unit,
        occluders,
        outlier_fraction: defects.outliers,
        landmark_noise_mm: defects.landmark_noise_mm,
        crop_radius_mm: defects.crop_mm,
        detail_mm: defects.detail_mm,
        resolution_mm: defects.resolution_mm,
        noise_mm: defects.noise_mm,
        rotation_deg: [5.0, -8.0, 3.0],
        translation_mm: [10.0, -20.0, 400.0],
        colour_seed: defects.colour.then_some(seed),
        seed,
        ..Default::default()
    };
    let s = simulate(&model, &spec);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    io::write_mesh(out.join("scan.ply"), &s.scan, WriteOptions::default()).map_err(|e| e.to_string())?;
    let mut truth = TriMesh::new(s.truth.clone(), model.neutral.triangles.clone());
    truth.colors = s
        .colours
        .as_ref()
        .map(|c| c.iter().map(|&k| morphface::mesh::rgba_from_unit(k)).collect());
    io::write_mesh(out.join("truth.ply"), &truth, WriteOptions::default()).map_err(|e| e.to_string())?;
    io::landmarks::write_landmarks_text(out.join("landmarks.txt"), &s.landmarks).map_err(|e| e.to_string())?;
    let visible: String = s
        .visible
        .iter()
        .enumerate()
        .filter(|(_, v)| **v)
        .map(|(i, _)| format!("{i}\n"))
        .collect();
    std::fs::write(out.join("visible.txt"), visible).map_err(|e| e.to_string())?;
    eprintln!(
        "{}: {} vertices, {} triangles; {} of {} template vertices visible; IOD {:.4}",
        out.display(),
        s.scan.vertex_count(),
        s.scan.triangle_count(),
        s.visible.iter().filter(|v| **v).count(),
        s.visible.len(),
        s.iod
    );
    Ok(serde_json::json!({
        "out": out,
        "scan_vertices": s.scan.vertex_count(),
        "scan_triangles": s.scan.triangle_count(),
        "visible_template_vertices": s.visible.iter().filter(|v| **v).count(),
        "template_vertices": s.visible.len(),
        "inter_ocular_distance": s.iod,
    }))
}
