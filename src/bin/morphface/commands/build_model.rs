//! `morphface build-model`.

use crate::model::{colour_loader, landmarks_for, mesh_loader, read_manifest, write_json};
use crate::{Result, load};
use morphface::model::build::{BuildOptions, ColourReport, PcaMethod, Truncation, build_colour_model, build_model};
use std::path::{Path, PathBuf};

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
    /// Components of the colour PCA, learnt from the neutral faces' vertex
    /// colours when at least two have them (0: no colour model).
    #[arg(long, default_value_t = 40)]
    colour_components: usize,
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
            colour_components,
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
            colour_components,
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

pub struct BuildRequest<'a> {
    pub manifest: &'a Path,
    pub out: &'a Path,
    pub identity_components: usize,
    pub expression_components: usize,
    pub colour_components: usize,
    pub retained_variance: Option<f64>,
    pub method: &'a str,
    pub landmarks: Option<&'a Path>,
    pub memory_budget: usize,
    pub align: &'a str,
    pub report: Option<&'a Path>,
    pub plot: Option<&'a Path>,
    pub json: bool,
}

fn build(a: BuildRequest) -> Result<()> {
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
        colour: truncation(a.colour_components),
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
    let (mut model, report) = build_model(&manifest.faces, &loader, first.triangles.clone(), landmarks, &options)
        .map_err(|e| format!("building the model: {e}"))?;
    let colour = if a.colour_components > 0 {
        let load_colour = colour_loader(&manifest.meshes);
        build_colour_model(&manifest.faces, &load_colour, &options)
            .map_err(|e| format!("building the colour model: {e}"))?
    } else {
        None
    };
    let colour_report = colour.map(|(subspace, r)| {
        model.colour = Some(subspace);
        r
    });
    model.save(a.out).map_err(|e| e.to_string())?;
    if let Some(p) = a.plot {
        use morphface::model::evaluate::compactness;
        let (ci, ce) = (compactness(&model.identity), compactness(&model.expression));
        crate::plot::curves(
            p,
            "Compactness",
            "components",
            "fraction of the variance retained",
            &[
                crate::plot::Series {
                    name: "identity",
                    points: &ci,
                },
                crate::plot::Series {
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
    match &colour_report {
        Some(c) => eprintln!(
            "colour: {} components ({:.1} % variance) from {} coloured neutral faces{}",
            c.components,
            100.0 * c.retained,
            c.samples,
            if c.without_colour > 0 {
                format!(" ({} without colour left out)", c.without_colour)
            } else {
                String::new()
            }
        ),
        None => eprintln!("colour: none (fewer than two neutral faces have vertex colours)"),
    }
    #[derive(serde::Serialize)]
    struct Report<'a> {
        #[serde(flatten)]
        shape: &'a morphface::model::build::BuildReport,
        colour: Option<&'a ColourReport>,
    }
    write_json(
        a.report,
        &Report {
            shape: &report,
            colour: colour_report.as_ref(),
        },
        a.json,
    )
}
