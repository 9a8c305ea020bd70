//! The `morphface` command-line program.

use clap::{Parser, Subcommand, ValueEnum};
use morphface::io::{self, WriteOptions};
use morphface::mesh::TriMesh;
use morphface::mesh::geometry::{self, UnitGuess};
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use morphface::mesh::repair::{RepairOptions, repair};
use morphface::mesh::topology::{self, Edges};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod batch;
mod model;
mod plot;
mod table;

#[derive(Parser)]
#[command(
    name = "morphface",
    version,
    about = "3D morphable face models: meshes, registration, models"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print the command's report as JSON on standard output (the one-line
    /// summary still goes to standard error).
    #[arg(long, global = true)]
    json: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Mesh statistics and problems: counts, bounding box, unit guess,
    /// boundary loops, components, non-manifold and degenerate elements,
    /// and what a repair would change.
    ///
    /// Example: morphface inspect scan.ply --json
    Inspect {
        /// Mesh file (.ply, .obj, .off, .stl, .wrl).
        mesh: PathBuf,
    },
    /// Writes the Laplacian of a mesh as read (no repair, vertex order kept)
    /// in Matrix Market coordinate format (1-based, all entries listed).
    /// Off-diagonal entries are the positive edge weights, the diagonal is
    /// minus their sum.
    ///
    /// Example: morphface laplacian --mesh face.ply --kind cotangent --out L.mtx
    Laplacian {
        #[arg(long)]
        mesh: PathBuf,
        #[arg(long, value_enum, default_value_t = Kind::Cotangent)]
        kind: Kind,
        #[arg(long)]
        out: PathBuf,
    },
    /// For each query point (one `x y z` per line), the closest point of the
    /// mesh surface: one output line `x y z distance face_id` (face_id is the
    /// triangle index in the mesh as read; `nan nan nan nan -1` for a
    /// non-finite query).
    ///
    /// Example: morphface closest --mesh scan.ply --points template_vertices.txt --out closest.txt
    Closest {
        #[arg(long)]
        mesh: PathBuf,
        #[arg(long)]
        points: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Simulates a range scan of an ICT face with known ground truth: writes
    /// scan.ply, landmarks.txt (68, iBUG order, noisy), truth.ply (the true
    /// face in template topology, scan frame and units) and visible.txt (the
    /// template vertices the scanner saw, one index per line).
    ///
    /// Example: morphface synth --model ict_face_only.npz --out case1 --expression happy --views 2 --occluder hand
    Synth {
        /// The ICT model archive (ict_face_only.npz).
        #[arg(long)]
        model: PathBuf,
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
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Writes a registration prior (mean, identity modes, expression shapes;
    /// 16-bit) from the ICT model archive. The built-in prior is
    /// data/template/ict_prior_{identity,expression}.npz, made by the example.
    ///
    /// Example: morphface make-prior --model ict_face_only.npz --identity-modes 100 --min-step 1e-4 --out ict_prior_identity.npz --expression-out ict_prior_expression.npz
    MakePrior {
        #[arg(long)]
        model: PathBuf,
        #[arg(long, default_value_t = 100)]
        identity_modes: usize,
        #[arg(long)]
        out: PathBuf,
        /// Write the expression shapes to this second archive instead of --out.
        #[arg(long)]
        expression_out: Option<PathBuf>,
        /// Finest quantisation step of the identity modes, in the model's units (0: full 16-bit resolution).
        #[arg(long, default_value_t = 0.0)]
        min_step: f32,
    },
    /// Registers the face template onto a scan (the paper's method): the
    /// template is brought into dense correspondence with the scan and
    /// written in template topology, in the scan's frame and units.
    ///
    /// Scan landmarks: one `x y z` per line in iBUG-68 order (`nan nan nan`
    /// for a missing point). Template landmarks: one vertex index per line.
    /// Without --template, the built-in ICT neutral face is used, with the
    /// built-in ICT shape prior.
    ///
    /// Example: morphface register --scan S.ply --scan-landmarks S.txt --out R.ply --report R.json
    Register {
        #[arg(long)]
        scan: PathBuf,
        /// Without it, the face, its units, pose and landmarks are found in
        /// the scan itself (see `morphface landmarks`).
        #[arg(long)]
        scan_landmarks: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, requires = "template_landmarks")]
        template: Option<PathBuf>,
        #[arg(long)]
        template_landmarks: Option<PathBuf>,
        /// Write the metrics, v_corresp count and timings as JSON.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Also write the indices of the corresponded vertices (v_corresp), one per line.
        #[arg(long)]
        corresponded: Option<PathBuf>,
        /// Shape prior the fit starts from: `auto` (the built-in ICT prior
        /// when the template has the ICT topology, else none), `none` (the
        /// plain method: the landmark-aligned template), or a file: a prior
        /// from make-prior, a model from build-model (.npz) or a BFM 2017 /
        /// statismo .h5, on the template's topology.
        #[arg(long, default_value = "auto")]
        prior: String,
        /// laplacian (the paper's, default) or nicp (Amberg's optimal-step NICP).
        #[arg(long, default_value = "laplacian")]
        method: String,
        /// Scans much denser than this mean edge length, in mean template
        /// edges, are resampled to it first, so that the cost stops growing
        /// with the scan (default: the library's, 0.6); `none` fits every
        /// scan triangle.
        #[arg(long)]
        scan_resolution: Option<String>,
    },
    /// Writes a synthetic training set in the ICT topology (millimetres):
    /// people drawn from the ICT identity distribution with personal shape
    /// detail outside its span, each in the chosen expressions, as PLY files
    /// under DIR/faces and the manifest DIR/train.csv that build-model reads.
    ///
    /// Example: morphface synth-faces --model ict_face_only.npz --out train/ --identities 60
    SynthFaces {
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
    },
    /// Registers every scan of a manifest (CSV with the header
    /// `scan,landmarks,identity,expression`, paths relative to the manifest),
    /// several at once, with a progress bar. Writes OUT/registered/NAME.ply,
    /// NAME.corresponded.txt, OUT/logs/NAME.json (the report; written last,
    /// it marks the scan done), a metrics table OUT/metrics.csv and a
    /// manifest OUT/registered.csv for build-model. A failing scan is logged
    /// (OUT/logs/NAME.error.txt) and skipped; a rerun redoes only the scans
    /// without a report; `--shard K/N` takes every N-th row from the K-th,
    /// so N machines split a set with no coordination (their outputs and
    /// tables, suffixed `.shard-K-of-N`, together are the unsharded run's).
    ///
    /// Example: morphface batch --manifest scans.csv --out registered/ --shard 1/4
    Batch {
        #[arg(long)]
        manifest: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// `K/N`: this machine's part, K in 1..=N.
        #[arg(long)]
        shard: Option<String>,
        /// Scans registered at once (0: half the cores, at least 1).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// laplacian (default) or nicp.
        #[arg(long, default_value = "laplacian")]
        method: String,
        /// Shape prior, as for `register --prior` (a model built from an
        /// earlier round's registrations bootstraps the next round).
        #[arg(long, default_value = "auto")]
        prior: String,
        /// No progress bar (logs only).
        #[arg(long)]
        no_progress: bool,
    },
    /// Per-vertex distances of a mesh from a reference: to the vertex of the
    /// same index when both share a topology (e.g. a registration against
    /// its ground truth), else (or with --surface) to the reference's
    /// surface. Writes one distance per line; prints mean, median and max.
    ///
    /// Example: morphface compare --mesh registered.ply --reference truth.ply --out error.txt
    Compare {
        #[arg(long)]
        mesh: PathBuf,
        #[arg(long)]
        reference: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Distance to the reference surface even when the topologies match.
        #[arg(long)]
        surface: bool,
        /// Multiply the distances (e.g. 1000 for metres to millimetres).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Also write the mesh coloured by its distances (PLY vertex colours, for MeshLab).
        #[arg(long)]
        coloured: Option<PathBuf>,
        /// Colour range `LOW,HIGH` of --coloured (default: 0 to the 95th percentile).
        #[arg(long)]
        range: Option<String>,
    },
    /// Random faces from a model (coefficients ~ N(0, 1)), or one expression
    /// animated: frames from the neutral face of a random person to the
    /// expression of a given face of the model's topology.
    ///
    /// Example: morphface sample --model model.npz --count 10 --out samples/
    Sample {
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
    },
    /// Animates a face: fits the model to FACE and to EXPRESSION (meshes in
    /// the model's topology), then writes frames from FACE's person in
    /// neutral to FACE's person with EXPRESSION's expression (expression transfer).
    ///
    /// Example: morphface animate --model model.npz --face alice.ply --expression bob_smile.ply --frames 12 --out frames/
    Animate {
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
    },
    /// A caricature of a face in the model's topology: the model is fitted
    /// (with a pose), its identity's distance from the mean face scaled by
    /// FACTOR, its expression kept, and the face written in the input's frame.
    ///
    /// Example: morphface caricature --model model.npz --mesh registered.ply --factor 1.8 --out caricature.ply
    Caricature {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        mesh: PathBuf,
        #[arg(long, default_value_t = 1.8)]
        factor: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Repairs a mesh (unreferenced, duplicate and degenerate elements,
    /// non-manifold edges, bow-tie vertices) and writes it; prints what changed.
    ///
    /// Example: morphface repair scan.ply scan_repaired.ply --json
    Repair { input: PathBuf, output: PathBuf },
    /// Finds the face in a scan (any frame, orientation and unit) and writes
    /// its 68 iBUG landmarks in the scan's frame and units, one `x y z` per
    /// line, `nan nan nan` where the scan does not show one; the report has
    /// a confidence per landmark. With --check, flags the landmarks of a
    /// file (placed by hand, say) farther than --check-distance from the
    /// detected ones.
    ///
    /// Example: morphface landmarks --scan S.ply --out S_landmarks.txt --json
    Landmarks {
        #[arg(long)]
        scan: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// The shape prior fitted to find the landmarks: `auto`, `none` or a file, as for `register`.
        #[arg(long, default_value = "auto")]
        prior: String,
        /// Landmarks to check against the detected ones.
        #[arg(long)]
        check: Option<PathBuf>,
        /// Distance beyond which a checked landmark is flagged, in the
        /// scan's units (default: a tenth of the detected inter-ocular distance).
        #[arg(long)]
        check_distance: Option<f64>,
    },
    /// Moves a scan into the template's frame and units by the similarity
    /// from its landmarks (robust to wrong ones), writing the moved scan and
    /// its landmarks; prints the transform, the scale (units) and the flagged landmarks.
    ///
    /// Example: morphface align --scan S.ply --scan-landmarks S.txt --out S_aligned.ply --json
    Align {
        #[arg(long)]
        scan: PathBuf,
        #[arg(long)]
        scan_landmarks: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Denoises a scan by registration (paper §5.1): the registered template
    /// is the smooth version of the scan (template topology, the scan's frame).
    ///
    /// Example: morphface denoise --scan noisy.ply --scan-landmarks noisy.txt --out smooth.ply
    Denoise {
        #[arg(long)]
        scan: PathBuf,
        #[arg(long)]
        scan_landmarks: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Draws meshes side by side into a PNG, shaded from a chosen view, each
    /// optionally coloured by per-vertex values (an error heatmap, posterior
    /// standard deviations, a 0/1 correspondence mask) with a colour bar.
    /// All panels are framed as the first mesh.
    ///
    /// Example: morphface render --mesh scan.ply --title scan --mesh reg.ply --title registered --mesh reg.ply --title "error (mm)" --scalar 3:error.txt --out panel.png
    Render {
        /// A mesh per panel (repeat).
        #[arg(long = "mesh", required = true)]
        meshes: Vec<PathBuf>,
        /// A title per panel (repeat; default: the file name).
        #[arg(long = "title")]
        titles: Vec<String>,
        /// `PANEL:FILE`: colour panel PANEL (1-based) by FILE's values, one per vertex per line.
        #[arg(long = "scalar")]
        scalars: Vec<String>,
        /// Colour range `LOW,HIGH` (default: 0 to the 95th percentile of the values).
        #[arg(long)]
        range: Option<String>,
        /// The colour bar's label.
        #[arg(long, default_value = "value")]
        scalar_label: String,
        /// Camera rotation about the vertical axis, degrees (0: frontal for the ICT template's frame).
        #[arg(long, default_value_t = 0.0)]
        yaw: f64,
        /// Camera rotation about the horizontal axis, degrees.
        #[arg(long, default_value_t = 0.0)]
        pitch: f64,
        /// Panel width in pixels.
        #[arg(long, default_value_t = 420)]
        size: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Builds the two-PCA morphable model from registered faces: identity
    /// PCA on the neutral faces, expression PCA on each expressive face's
    /// offset from its identity's neutral face. The manifest is CSV with the
    /// header `mesh,identity,expression`, mesh paths relative to the
    /// manifest, `neutral` marking each identity's neutral face (exactly
    /// one). All meshes must share the first neutral face's topology. The
    /// faces stream from disk, so large sets need little memory.
    ///
    /// Example: morphface build-model --manifest train.csv --out model.npz --identity-components 40 --expression-components 40
    BuildModel {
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
    },
    /// Fits the model to a mesh in the model's topology (e.g. a registered
    /// scan) from the observed vertices only, identity and expression
    /// jointly, and writes the full reconstructed face. `--observed` lists
    /// the observed vertex indices, one per line (all vertices without it),
    /// e.g. the `--corresponded` list of `register`.
    ///
    /// Example: morphface fit --model model.npz --mesh registered.ply --observed corresponded.txt --out face.ply --report fit.json
    Fit {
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
    },
    /// Reconstructs the occluded parts of a registered face: fits the model
    /// to the observed vertices and replaces the others with the model,
    /// blended over a few rings of vertices at the seam.
    ///
    /// Example: morphface reconstruct --model model.npz --mesh registered.ply --observed corresponded.txt --out reconstructed.ply
    Reconstruct {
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
    },
    /// Writes a model in another format: bfm2017-h5 (the Basel Face Model
    /// 2017 / statismo HDF5 layout, for Scalismo and statismo) or npz.
    ///
    /// Example: morphface export-model --model model.npz --format bfm2017-h5 --out model.h5
    ExportModel {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        format: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Reads a model from another format into the native one: bfm2017-h5,
    /// or ict-npz (the ICT face model archive: 100 identity directions and
    /// its 53 expression shapes, weights taken as N(0, sd²)).
    ///
    /// Example: morphface import-model --format ict-npz --in ict_face_only.npz --out ict_model.npz
    ImportModel {
        #[arg(long)]
        format: String,
        #[arg(long = "in")]
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Standard deviation given to the ICT blendshape weights.
        #[arg(long, default_value_t = 0.5)]
        expression_sd: f64,
    },
    /// Model quality from a training manifest (as build-model's): compactness,
    /// leave-one-identity-out generalisation and specificity, as CSV files in DIR.
    ///
    /// Example: morphface evaluate --manifest train.csv --out eval/ --folds 10
    Evaluate {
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
    },
    /// Converts between mesh formats (by extension). The input may also be an
    /// ICT-style .npz archive, whose neutral face is read.
    ///
    /// Example: morphface convert scan.obj scan.ply --repair
    Convert {
        input: PathBuf,
        output: PathBuf,
        /// Write ASCII PLY/STL instead of binary.
        #[arg(long)]
        ascii: bool,
        /// Write PLY positions as 32-bit floats.
        #[arg(long)]
        float32: bool,
        /// Repair the mesh (degenerate, duplicate, non-manifold, unreferenced) first.
        #[arg(long)]
        repair: bool,
        /// With an .npz input: also write its landmark vertex indices, one per line.
        #[arg(long)]
        landmark_indices: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Uniform,
    Cotangent,
}

type Result<T> = std::result::Result<T, String>;

/// What a command prints besides its files.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Output {
    /// A one-line summary on stderr.
    Normal,
    /// Also the report as JSON on stdout.
    Json,
    /// Nothing (batch workers).
    Quiet,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let json = cli.json;
    let result = match cli.command {
        Command::Inspect { mesh } => inspect(&mesh, json),
        Command::Laplacian { mesh, kind, out } => emit(json, write_laplacian(&mesh, kind, &out)),
        Command::Closest { mesh, points, out } => emit(json, closest(&mesh, &points, &out)),
        Command::Register {
            scan,
            scan_landmarks,
            out,
            template,
            template_landmarks,
            report,
            corresponded,
            prior,
            method,
            scan_resolution,
        } => register(
            &scan,
            scan_landmarks.as_deref(),
            &out,
            template.as_deref(),
            template_landmarks.as_deref(),
            report.as_deref(),
            corresponded.as_deref(),
            &prior,
            &method,
            scan_resolution.as_deref(),
            if json { Output::Json } else { Output::Normal },
        ),
        Command::MakePrior {
            model,
            identity_modes,
            out,
            expression_out,
            min_step,
        } => emit(
            json,
            morphface::model::ict::IctModel::load(&model)
                .and_then(|m| {
                    morphface::model::prior::ShapePrior::from_ict(&m, identity_modes).save_parts(
                        &out,
                        expression_out.as_deref(),
                        min_step,
                    )
                })
                .map(|()| serde_json::json!({"out": out, "expression_out": expression_out, "identity_modes": identity_modes}))
                .map_err(|e| e.to_string()),
        ),
        Command::Synth {
            model,
            out,
            expression,
            views,
            unit,
            occluder,
            outliers,
            landmark_noise_mm,
            crop_mm,
            detail_mm,
            resolution_mm,
            noise_mm,
            seed,
        } => emit(
            json,
            synth(
                &model,
                &out,
                &expression,
                views,
                &unit,
                &occluder,
                SynthDefects {
                    outliers,
                    landmark_noise_mm,
                    crop_mm,
                    detail_mm,
                    resolution_mm,
                    noise_mm,
                },
                seed,
            ),
        ),
        Command::Batch {
            manifest,
            out,
            shard,
            jobs,
            method,
            prior,
            no_progress,
        } => emit(
            json,
            batch::run(&manifest, &out, shard.as_deref(), jobs, &method, &prior, !no_progress),
        ),
        Command::Compare {
            mesh,
            reference,
            out,
            surface,
            scale,
            coloured,
            range,
        } => compare(
            &mesh,
            &reference,
            &out,
            surface,
            scale,
            coloured.as_deref(),
            range.as_deref(),
            json,
        ),
        Command::Sample {
            model: m,
            out,
            count,
            spread,
            neutral,
            seed,
        } => emit(json, model::sample(&m, &out, count, spread, neutral, seed)),
        Command::Animate {
            model: m,
            face,
            expression,
            frames,
            out,
        } => emit(json, model::animate(&m, &face, &expression, frames, &out)),
        Command::Caricature {
            model: m,
            mesh,
            factor,
            out,
        } => emit(json, model::caricature(&m, &mesh, factor, &out)),
        Command::Repair { input, output } => repair_command(&input, &output, json),
        Command::Landmarks {
            scan,
            out,
            prior,
            check,
            check_distance,
        } => landmarks_command(&scan, &out, &prior, check.as_deref(), check_distance, json),
        Command::Align {
            scan,
            scan_landmarks,
            out,
        } => align_command(&scan, &scan_landmarks, &out, json),
        Command::Denoise {
            scan,
            scan_landmarks,
            out,
            report,
        } => register(
            &scan,
            Some(&scan_landmarks),
            &out,
            None,
            None,
            report.as_deref(),
            None,
            "auto",
            "laplacian",
            None,
            if json { Output::Json } else { Output::Normal },
        ),
        Command::Render {
            meshes,
            titles,
            scalars,
            range,
            scalar_label,
            yaw,
            pitch,
            size,
            out,
        } => emit(
            json,
            render_command(
                &meshes,
                &titles,
                &scalars,
                range.as_deref(),
                &scalar_label,
                yaw,
                pitch,
                size,
                &out,
            ),
        ),
        Command::SynthFaces {
            model: m,
            out,
            identities,
            first_identity,
            expressions,
            detail_mm,
            seed,
        } => emit(
            json,
            model::synth_faces(
                &m,
                &out,
                first_identity..first_identity + identities,
                &expressions,
                detail_mm,
                seed,
            ),
        ),
        Command::BuildModel {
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
        } => model::build(model::BuildArgs {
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
        }),
        Command::Fit {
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
        } => model::fit(model::FitArgs {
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
        }),
        Command::Reconstruct {
            model: m,
            mesh,
            observed,
            out,
            blend_rings,
            no_pose,
            report,
            uncertainty,
        } => model::fit(model::FitArgs {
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
        }),
        Command::ExportModel { model: m, format, out } => emit(json, model::export(&m, &format, &out)),
        Command::ImportModel {
            format,
            input,
            out,
            expression_sd,
        } => emit(json, model::import(&format, &input, &out, expression_sd)),
        Command::Evaluate {
            manifest,
            out,
            folds,
            samples,
        } => emit(json, model::evaluate(&manifest, &out, folds, samples)),
        Command::Convert {
            input,
            output,
            ascii,
            float32,
            repair,
            landmark_indices,
        } => emit(
            json,
            convert(
                &input,
                &output,
                WriteOptions {
                    binary: !ascii,
                    single_precision: float32,
                },
                repair,
                landmark_indices.as_deref(),
            ),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("morphface: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Prints a command's report on standard output when `--json` was given.
fn emit(json: bool, report: Result<serde_json::Value>) -> Result<()> {
    let report = report?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    }
    Ok(())
}

/// A scan's landmark file, checked against the template's `count` landmarks.
/// Fewer landmarks than the template's (e.g. 51 = iBUG 17-67 without the
/// jaw): a file of 51 points for a 68-point template is taken as 17-67.
fn read_scan_landmarks(path: &Path, count: usize) -> Result<Vec<nalgebra::Point3<f64>>> {
    let mut points = io::landmarks::read_landmarks(path).map_err(|e| e.to_string())?.points;
    if count == morphface::face::LANDMARKS {
        if let Some(full) = morphface::face::to_68(&points) {
            points = full;
        }
    }
    if points.len() != count {
        return Err(format!(
            "{}: {} landmarks, but the template has {count} (give all in iBUG-68 order, nan nan nan for missing ones)",
            path.display(),
            points.len()
        ));
    }
    Ok(points)
}

fn load(path: &Path) -> Result<TriMesh> {
    io::read_mesh(path).map_err(|e| e.to_string())
}

#[derive(Serialize)]
struct Inspection {
    file: String,
    vertices: usize,
    triangles: usize,
    attributes: Vec<&'static str>,
    bounding_box: Option<[[f64; 3]; 2]>,
    units_guess: UnitGuess,
    mean_edge_length: f64,
    surface_area: f64,
    edges: usize,
    boundary_edges: usize,
    boundary_loop_lengths: Vec<usize>,
    components: usize,
    largest_component_triangles: usize,
    euler_characteristic: i64,
    problems: Problems,
    repair_would_change: morphface::mesh::repair::RepairReport,
}

#[derive(Serialize)]
struct Problems {
    non_finite_vertices: usize,
    unreferenced_vertices: usize,
    degenerate_triangles: usize,
    non_manifold_edges: usize,
    non_manifold_vertices: usize,
    inconsistently_oriented_edges: usize,
}

fn inspect(path: &Path, json: bool) -> Result<()> {
    let mesh = load(path)?;
    let edges = Edges::new(&mesh);
    let non_finite = mesh
        .positions
        .iter()
        .filter(|p| !p.iter().all(|x| x.is_finite()))
        .count();
    let finite_mesh = non_finite == 0;
    let mut repaired = mesh.clone();
    let report = repair(&mut repaired, &RepairOptions::default()).map_err(|e| e.to_string())?;
    let components = topology::connected_components(&mesh);
    let mut attributes = Vec::new();
    if mesh.normals.is_some() {
        attributes.push("normals");
    }
    if mesh.colors.is_some() {
        attributes.push("colours");
    }
    if mesh.uvs.is_some() {
        attributes.push("texture coordinates");
    }
    let r = Inspection {
        file: path.display().to_string(),
        vertices: mesh.vertex_count(),
        triangles: mesh.triangle_count(),
        attributes,
        bounding_box: if finite_mesh {
            geometry::bounding_box(&mesh).map(|(lo, hi)| [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]])
        } else {
            geometry::bounding_box(&repaired).map(|(lo, hi)| [[lo.x, lo.y, lo.z], [hi.x, hi.y, hi.z]])
        },
        units_guess: geometry::guess_units(&repaired),
        mean_edge_length: geometry::mean_edge_length(&repaired, &Edges::new(&repaired)),
        surface_area: geometry::face_areas(&repaired).iter().sum(),
        edges: edges.len(),
        boundary_edges: edges.boundary_edges().len(),
        boundary_loop_lengths: topology::boundary_loops(&mesh).iter().map(Vec::len).collect(),
        components: components.count(),
        largest_component_triangles: components.triangle_counts.first().copied().unwrap_or(0),
        euler_characteristic: topology::euler_characteristic(&mesh, &edges),
        problems: Problems {
            non_finite_vertices: non_finite,
            unreferenced_vertices: topology::unreferenced_vertices(&mesh).len(),
            degenerate_triangles: report.degenerate_triangles_removed,
            non_manifold_edges: edges.non_manifold_edges().len(),
            non_manifold_vertices: topology::non_manifold_vertices(&mesh).len(),
            inconsistently_oriented_edges: topology::inconsistently_oriented_edges(&mesh, &edges).len(),
        },
        repair_would_change: report,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?);
        return Ok(());
    }
    println!("{}", r.file);
    println!(
        "  vertices {}, triangles {}, edges {}",
        r.vertices, r.triangles, r.edges
    );
    if !r.attributes.is_empty() {
        println!("  attributes: {}", r.attributes.join(", "));
    }
    if let Some([lo, hi]) = r.bounding_box {
        println!(
            "  bounding box [{:.6}, {:.6}, {:.6}] .. [{:.6}, {:.6}, {:.6}]",
            lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
        );
    }
    println!("  units (guess from size): {:?}", r.units_guess);
    println!(
        "  mean edge length {:.6}, surface area {:.6}",
        r.mean_edge_length, r.surface_area
    );
    println!(
        "  boundary: {} edges in {} loops {:?}",
        r.boundary_edges,
        r.boundary_loop_lengths.len(),
        &r.boundary_loop_lengths[..r.boundary_loop_lengths.len().min(12)]
    );
    println!(
        "  components {} (largest {} triangles), Euler characteristic {}",
        r.components, r.largest_component_triangles, r.euler_characteristic
    );
    let p = &r.problems;
    println!(
        "  problems: {} non-finite vertices, {} unreferenced vertices, {} degenerate triangles, {} non-manifold edges, {} non-manifold vertices, {} inconsistently oriented edges",
        p.non_finite_vertices,
        p.unreferenced_vertices,
        p.degenerate_triangles,
        p.non_manifold_edges,
        p.non_manifold_vertices,
        p.inconsistently_oriented_edges
    );
    let c = &r.repair_would_change;
    if c.is_clean() {
        println!("  repair: nothing to change");
    } else {
        println!(
            "  repair would: remove {} non-finite vertices, {} degenerate and {} duplicate triangles, detach {} triangles from {} non-manifold edges, split {} vertices, remove {} unreferenced vertices -> {} vertices, {} triangles",
            c.non_finite_vertices_removed,
            c.degenerate_triangles_removed,
            c.duplicate_triangles_removed,
            c.triangles_detached,
            c.non_manifold_edges,
            c.non_manifold_vertices_split,
            c.unreferenced_vertices_removed,
            c.vertices_out,
            c.triangles_out
        );
    }
    Ok(())
}

fn write_laplacian(mesh_path: &Path, kind: Kind, out: &Path) -> Result<serde_json::Value> {
    let mesh = load(mesh_path)?;
    let kind = match kind {
        Kind::Uniform => LaplacianKind::Uniform,
        Kind::Cotangent => LaplacianKind::Cotangent,
    };
    let l = laplacian(&mesh, kind).map_err(|e| format!("{}: {e}", mesh_path.display()))?;
    io::write_atomically(out, |w| {
        let e = |r: std::io::Result<()>| {
            r.map_err(|source| io::IoError::Os {
                path: out.to_path_buf(),
                source,
            })
        };
        e(writeln!(w, "%%MatrixMarket matrix coordinate real general"))?;
        e(writeln!(
            w,
            "% {:?} Laplacian of {} (morphface {})",
            kind,
            mesh_path.display(),
            env!("CARGO_PKG_VERSION")
        ))?;
        e(writeln!(w, "{} {} {}", l.rows(), l.cols(), l.nnz()))?;
        for (v, (i, j)) in l.iter() {
            e(writeln!(w, "{} {} {}", i + 1, j + 1, v))?;
        }
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    eprintln!(
        "wrote {} ({}x{}, {} entries)",
        out.display(),
        l.rows(),
        l.cols(),
        l.nnz()
    );
    Ok(serde_json::json!({"out": out, "kind": format!("{kind:?}"), "rows": l.rows(), "entries": l.nnz()}))
}

fn convert(
    input: &Path,
    output: &Path,
    options: WriteOptions,
    do_repair: bool,
    landmark_indices: Option<&Path>,
) -> Result<serde_json::Value> {
    let is_npz = input.extension().is_some_and(|e| e.eq_ignore_ascii_case("npz"));
    let (mut mesh, landmarks) = if is_npz {
        let (m, l) = io::npz::read_ict_template(input).map_err(|e| e.to_string())?;
        (m, Some(l))
    } else {
        (load(input)?, None)
    };
    let mut map: Option<Vec<u32>> = None;
    let mut repair_report = None;
    if do_repair {
        let report = repair(&mut mesh, &RepairOptions::default()).map_err(|e| e.to_string())?;
        eprintln!("repair: {}", serde_json::to_string(&report).map_err(|e| e.to_string())?);
        map = Some(report.vertex_map.clone());
        repair_report = Some(report);
    }
    io::write_mesh(output, &mesh, options).map_err(|e| e.to_string())?;
    match (landmark_indices, landmarks) {
        (Some(path), Some(l)) => {
            let l: Vec<u32> = match &map {
                Some(m) => l.iter().map(|&v| m[v as usize]).collect(),
                None => l,
            };
            if l.contains(&u32::MAX) {
                return Err("a landmark vertex was removed by the repair".into());
            }
            io::write_atomically(path, |w| {
                for v in &l {
                    writeln!(w, "{v}").map_err(|source| io::IoError::Os {
                        path: path.to_path_buf(),
                        source,
                    })?;
                }
                Ok(())
            })
            .map_err(|e| e.to_string())?;
        }
        (Some(_), None) => return Err("--landmark-indices needs an .npz input".into()),
        _ => {}
    }
    eprintln!(
        "converted {} -> {} ({} vertices, {} triangles)",
        input.display(),
        output.display(),
        mesh.vertex_count(),
        mesh.triangle_count()
    );
    Ok(serde_json::json!({
        "input": input,
        "output": output,
        "vertices": mesh.vertex_count(),
        "triangles": mesh.triangle_count(),
        "repair": repair_report,
    }))
}

fn closest(mesh_path: &Path, points: &Path, out: &Path) -> Result<serde_json::Value> {
    let mesh = load(mesh_path)?;
    let index = morphface::spatial::SurfaceIndex::new(&mesh).map_err(|e| format!("{}: {e}", mesh_path.display()))?;
    let queries = io::landmarks::read_landmarks_from(
        std::io::BufReader::new(std::fs::File::open(points).map_err(|e| format!("{}: {e}", points.display()))?),
        io::landmarks::LandmarkFormat::Text,
    )
    .map_err(|e| format!("{}: {e}", points.display()))?;
    let hits = index.closest_points(&queries.points, f64::INFINITY);
    io::write_atomically(out, |w| {
        let e = |r: std::io::Result<()>| {
            r.map_err(|source| io::IoError::Os {
                path: out.to_path_buf(),
                source,
            })
        };
        for h in &hits {
            match h {
                Some(h) => e(writeln!(
                    w,
                    "{} {} {} {} {}",
                    h.point.x, h.point.y, h.point.z, h.distance, h.triangle
                ))?,
                None => e(writeln!(w, "nan nan nan nan -1"))?,
            }
        }
        Ok(())
    })
    .map_err(|e| e.to_string())?;
    eprintln!("wrote {} closest points to {}", hits.len(), out.display());
    let distances: Vec<f64> = hits.iter().flatten().map(|h| h.distance).collect();
    Ok(serde_json::json!({
        "out": out,
        "queries": hits.len(),
        "non_finite_queries": hits.len() - distances.len(),
        "mean_distance": distances.iter().sum::<f64>() / distances.len().max(1) as f64,
        "max_distance": distances.iter().copied().fold(0.0, f64::max),
    }))
}

/// The simulated scan's defects (see `morphface synth --help`).
struct SynthDefects {
    outliers: f64,
    landmark_noise_mm: f64,
    crop_mm: Option<f64>,
    detail_mm: f64,
    resolution_mm: f64,
    noise_mm: f64,
}

#[allow(clippy::too_many_arguments)] // one argument per CLI flag group
fn synth(
    model_path: &Path,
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
    use morphface::model::ict::{Expression, IctModel};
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
    let model = IctModel::load(model_path).map_err(|e| e.to_string())?;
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
        seed,
        ..Default::default()
    };
    let s = simulate(&model, &spec);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    io::write_mesh(out.join("scan.ply"), &s.scan, WriteOptions::default()).map_err(|e| e.to_string())?;
    let truth = TriMesh::new(s.truth.clone(), model.neutral.triangles.clone());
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

/// The shape prior `--prior` names for `template` (see `register --help`).
fn load_prior(
    which: &str,
    template: &morphface::register::Template,
) -> Result<Option<morphface::model::prior::ShapePrior>> {
    use morphface::model::prior::ShapePrior;
    match which {
        "none" => Ok(None),
        "auto" => ShapePrior::auto_for(&template.mesh).map_err(|e| e.to_string()),
        path => {
            let prior = ShapePrior::load_any(path).map_err(|e| format!("prior {path}: {e}"))?;
            if prior.mean.len() != template.mesh.vertex_count() {
                return Err(format!(
                    "prior {path}: {} vertices, the template has {} (a prior must have the template's topology)",
                    prior.mean.len(),
                    template.mesh.vertex_count()
                ));
            }
            Ok(Some(prior))
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn register(
    scan_path: &Path,
    scan_landmarks: Option<&Path>,
    out: &Path,
    template: Option<&Path>,
    template_landmarks: Option<&Path>,
    report: Option<&Path>,
    corresponded: Option<&Path>,
    prior: &str,
    method: &str,
    scan_resolution: Option<&str>,
    output: Output,
) -> Result<()> {
    use morphface::register::{
        DetectionOptions, Method, RegisterError, RegistrationInput, RegistrationOptions, ScanLandmarks, Template,
    };
    let scan_resolution = match scan_resolution {
        None => RegistrationOptions::default().scan_resolution,
        Some("none") => None,
        Some(text) => match text.parse::<f64>() {
            Ok(k) if k.is_finite() && k > 0.0 => Some(k),
            _ => {
                return Err(format!(
                    "--scan-resolution must be a positive number of template edges or `none`, got '{text}'"
                ));
            }
        },
    };
    let method = match method {
        "laplacian" => Method::Laplacian,
        "nicp" => Method::Nicp,
        m => return Err(format!("unknown method '{m}' (laplacian, nicp)")),
    };
    let template = match (template, template_landmarks) {
        (Some(m), Some(l)) => Template::from_files(m, l).map_err(|e| format!("template: {e}"))?,
        _ => Template::default_ict().map_err(|e| e.to_string())?,
    };
    let prior = load_prior(prior, &template)?;
    let mut scan = load(scan_path)?;
    let repair = morphface::mesh::repair::repair(&mut scan, &RepairOptions::default()).map_err(|e| e.to_string())?;
    let given = match scan_landmarks {
        Some(path) => Some(read_scan_landmarks(path, template.landmarks.len())?),
        None => None,
    };
    let detection_options = DetectionOptions::default();
    let landmarks = match &given {
        Some(points) => ScanLandmarks::Given(points),
        None => ScanLandmarks::Detected(&detection_options),
    };
    let options = RegistrationOptions {
        method,
        scan_resolution,
        ..Default::default()
    };
    let input = RegistrationInput::new(&template, &scan, landmarks)
        .with_prior(prior.as_ref())
        .with_options(options);
    let r = morphface::register::register(input).map_err(|e| match e {
        e @ (RegisterError::NoFace { .. } | RegisterError::SeveralFaces { .. }) if given.is_none() => {
            format!("landmark detection failed: {e}")
        }
        e => format!("registration failed: {e}"),
    })?;
    io::write_mesh(out, &r.mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
    if let Some(path) = corresponded {
        let text: String = r
            .corresponded
            .iter()
            .enumerate()
            .filter(|(_, c)| **c)
            .map(|(i, _)| format!("{i}\n"))
            .collect();
        io::write_atomically(path, |w| w.write_all(text.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    #[derive(Serialize)]
    struct Report<'a> {
        scan: String,
        scan_repair: &'a morphface::mesh::repair::RepairReport,
        scan_vertices_removed_as_non_face: usize,
        scan_triangles_resampled: usize,
        scan_triangles_reoriented: usize,
        landmark_inliers: usize,
        landmarks_given: usize,
        corresponded_vertices: usize,
        template_vertices: usize,
        metrics: &'a morphface::register::Metrics,
        timings: &'a morphface::register::Timings,
        iterations: &'a [morphface::register::IterationLog],
        used_prior: bool,
        /// `given` (the scan's landmark file) or `detected` (see `detection`).
        landmarks: &'static str,
        detection: Option<&'a morphface::register::detect::Detection>,
    }
    let rep = Report {
        scan: scan_path.display().to_string(),
        scan_repair: &repair,
        scan_vertices_removed_as_non_face: r.scan_vertices_removed,
        scan_triangles_resampled: r.scan_triangles_resampled,
        scan_triangles_reoriented: r.scan_triangles_reoriented,
        landmark_inliers: r.landmark_inliers.iter().filter(|x| **x).count(),
        landmarks_given: r.landmarks.iter().filter(|p| p.iter().all(|x| x.is_finite())).count(),
        corresponded_vertices: r.metrics.corresponded,
        template_vertices: r.mesh.vertex_count(),
        metrics: &r.metrics,
        timings: &r.timings,
        iterations: &r.log,
        used_prior: prior.is_some(),
        landmarks: if r.detection.is_some() { "detected" } else { "given" },
        detection: r.detection.as_ref(),
    };
    let json = serde_json::to_string_pretty(&rep).map_err(|e| e.to_string())?;
    if let Some(path) = report {
        io::write_atomically(path, |w| w.write_all(json.as_bytes()).map_err(io::IoError::stream))
            .map_err(|e| e.to_string())?;
    }
    match output {
        Output::Quiet => return Ok(()),
        Output::Json => println!("{json}"),
        Output::Normal => {}
    }
    eprintln!(
        "registered {} -> {}: {} corresponded vertices, feature-point error {:.3} ({:.2} % IOD), point-to-surface mean {:.4} ({:.2} % IOD), {:.2} s",
        scan_path.display(),
        out.display(),
        r.metrics.corresponded,
        r.metrics.feature_point_error,
        r.metrics.feature_point_error_percent_iod,
        r.metrics.point_to_surface_mean,
        r.metrics.point_to_surface_percent_iod,
        r.timings.total
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)] // one argument per CLI flag
fn render_command(
    meshes: &[PathBuf],
    titles: &[String],
    scalars: &[String],
    range: Option<&str>,
    label: &str,
    yaw: f64,
    pitch: f64,
    size: usize,
    out: &Path,
) -> Result<serde_json::Value> {
    if !(64..=4096).contains(&size) {
        return Err(format!("--size must be in 64..=4096 pixels, got {size}"));
    }
    let mut panels = Vec::new();
    for (i, m) in meshes.iter().enumerate() {
        let mesh = load(m)?;
        let title = titles.get(i).cloned().unwrap_or_else(|| {
            m.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        panels.push(plot::Panel {
            mesh,
            title,
            values: None,
        });
    }
    let mut all = Vec::new();
    for s in scalars {
        let (panel, file) = s
            .split_once(':')
            .ok_or_else(|| format!("--scalar takes PANEL:FILE, got '{s}'"))?;
        let k: usize = panel
            .parse()
            .ok()
            .filter(|&k| k >= 1 && k <= panels.len())
            .ok_or_else(|| format!("--scalar panel '{panel}' is not in 1..={}", panels.len()))?;
        let text = std::fs::read_to_string(file).map_err(|e| format!("{file}: {e}"))?;
        let values: Vec<f64> = text
            .split_whitespace()
            .map(|t| t.parse::<f64>().map_err(|_| format!("{file}: '{t}' is not a number")))
            .collect::<Result<_>>()?;
        let n = panels[k - 1].mesh.vertex_count();
        if values.len() != n {
            return Err(format!(
                "{file}: {} values for the {n} vertices of panel {k}",
                values.len()
            ));
        }
        all.extend(values.iter().copied().filter(|v| v.is_finite()));
        panels[k - 1].values = Some(values);
    }
    let range = match range {
        Some(r) => parse_range(r)?,
        None => {
            all.sort_by(f64::total_cmp);
            let hi = all.get((all.len() as f64 * 0.95) as usize).copied().unwrap_or(1.0);
            [0.0, if hi > 0.0 { hi } else { 1.0 }]
        }
    };
    plot::render_panels(out, &panels, range, label, yaw, pitch, size)?;
    eprintln!("rendered {} panel(s) to {}", panels.len(), out.display());
    Ok(serde_json::json!({
        "out": out,
        "panels": panels.iter().map(|p| serde_json::json!({
            "title": p.title,
            "vertices": p.mesh.vertex_count(),
            "coloured": p.values.is_some(),
        })).collect::<Vec<_>>(),
        "range": range,
        "width_px": size * panels.len(),
    }))
}

fn parse_range(r: &str) -> Result<[f64; 2]> {
    let v: Vec<f64> = r.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    match v[..] {
        [lo, hi] if lo.is_finite() && hi.is_finite() && hi > lo => Ok([lo, hi]),
        _ => Err(format!("--range takes LOW,HIGH with LOW < HIGH, got '{r}'")),
    }
}

#[allow(clippy::too_many_arguments)] // one argument per CLI flag
fn compare(
    mesh: &Path,
    reference: &Path,
    out: &Path,
    surface: bool,
    scale: f64,
    coloured: Option<&Path>,
    range: Option<&str>,
    json: bool,
) -> Result<()> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(format!("--scale must be positive, got {scale}"));
    }
    let m = load(mesh)?;
    let r = load(reference)?;
    let distances: Vec<f64> = if !surface && m.vertex_count() == r.vertex_count() {
        m.positions
            .iter()
            .zip(&r.positions)
            .map(|(a, b)| scale * (a - b).norm())
            .collect()
    } else {
        let index = morphface::spatial::SurfaceIndex::new(&r).map_err(|e| format!("{}: {e}", reference.display()))?;
        index
            .closest_points(&m.positions, f64::INFINITY)
            .into_iter()
            .map(|h| h.map_or(f64::NAN, |h| scale * h.distance))
            .collect()
    };
    let text: String = distances.iter().map(|d| format!("{d}\n")).collect();
    io::write_atomically(out, |w| w.write_all(text.as_bytes()).map_err(io::IoError::stream))
        .map_err(|e| e.to_string())?;
    let mut sorted: Vec<f64> = distances.iter().copied().filter(|d| d.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len().max(1);
    if let Some(path) = coloured {
        let [lo, hi] = match range {
            Some(r) => parse_range(r)?,
            None => [
                0.0,
                sorted.get(n * 95 / 100).copied().filter(|v| *v > 0.0).unwrap_or(1.0),
            ],
        };
        let mut m = m.clone();
        m.colors = Some(
            distances
                .iter()
                .map(|&d| {
                    let [r, g, b] = morphface::render::colour_map((d - lo) / (hi - lo));
                    if d.is_finite() {
                        [r, g, b, 255]
                    } else {
                        [128, 128, 128, 255]
                    }
                })
                .collect(),
        );
        io::write_mesh(path, &m, WriteOptions::default()).map_err(|e| e.to_string())?;
    }
    let (mean, median, max) = (
        sorted.iter().sum::<f64>() / n as f64,
        sorted.get(n / 2).copied().unwrap_or(f64::NAN),
        sorted.last().copied().unwrap_or(f64::NAN),
    );
    if json {
        let report = serde_json::json!({
            "mesh": mesh.display().to_string(),
            "reference": reference.display().to_string(),
            "vertices": sorted.len(),
            "mean": mean,
            "median": median,
            "max": max,
        });
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    } else {
        println!(
            "{}: mean {mean:.4}, median {median:.4}, max {max:.4} over {} vertices",
            mesh.display(),
            sorted.len()
        );
    }
    Ok(())
}

fn repair_command(input: &Path, output: &Path, json: bool) -> Result<()> {
    let mut mesh = load(input)?;
    let report = repair(&mut mesh, &RepairOptions::default()).map_err(|e| e.to_string())?;
    io::write_mesh(output, &mesh, WriteOptions::default()).map_err(|e| e.to_string())?;
    let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    if json {
        println!("{text}");
    } else {
        eprintln!("repaired {} -> {}: {text}", input.display(), output.display());
    }
    Ok(())
}

fn landmarks_command(
    scan_path: &Path,
    out: &Path,
    prior: &str,
    check: Option<&Path>,
    check_distance: Option<f64>,
    json: bool,
) -> Result<()> {
    use morphface::register::detect::{DetectionOptions, detect_landmarks};
    if let Some(d) = check_distance {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!("--check-distance must be a positive distance, got {d}"));
        }
    }
    let template = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
    let prior = load_prior(prior, &template)?;
    let checked = check
        .map(|path| read_scan_landmarks(path, template.landmarks.len()))
        .transpose()?;
    let mut scan = load(scan_path)?;
    morphface::mesh::repair::repair(&mut scan, &RepairOptions::default()).map_err(|e| e.to_string())?;
    let d = detect_landmarks(&template, prior.as_ref(), &scan, &DetectionOptions::default())
        .map_err(|e| format!("landmark detection failed: {e}"))?;
    io::landmarks::write_landmarks_text(out, &d.landmarks).map_err(|e| e.to_string())?;
    let iod = morphface::face::inter_ocular_distance(&d.fitted_landmarks);
    // Each checked landmark's distance to the detected one (None where either is missing).
    let distances: Vec<Option<f64>> = checked
        .iter()
        .flat_map(|c| c.iter().zip(&d.landmarks))
        .map(|(p, q)| {
            let e = (p - q).norm();
            e.is_finite().then_some(e)
        })
        .collect();
    let limit = check_distance.unwrap_or(0.1 * iod);
    let flagged: Vec<usize> = (0..distances.len())
        .filter(|&i| distances[i].is_some_and(|e| e > limit))
        .collect();
    #[derive(Serialize)]
    struct LandmarksReport<'a> {
        scan: String,
        landmarks_shown: usize,
        inter_ocular_distance: f64,
        detection: &'a morphface::register::detect::Detection,
        #[serde(skip_serializing_if = "Option::is_none")]
        check: Option<CheckReport<'a>>,
    }
    #[derive(Serialize)]
    struct CheckReport<'a> {
        limit: f64,
        distances: &'a [Option<f64>],
        flagged: &'a [usize],
    }
    let report = LandmarksReport {
        scan: scan_path.display().to_string(),
        landmarks_shown: d.landmarks.iter().filter(|p| p.x.is_finite()).count(),
        inter_ocular_distance: iod,
        detection: &d,
        check: checked.as_ref().map(|_| CheckReport {
            limit,
            distances: &distances,
            flagged: &flagged,
        }),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    }
    eprintln!(
        "found the face in {} (score {:.2}, runner-up {:.2}, scale {:.4} scan units per cm): {} of {} landmarks shown -> {}{}",
        scan_path.display(),
        d.score,
        d.runner_up_score,
        d.scale,
        report.landmarks_shown,
        d.landmarks.len(),
        out.display(),
        if checked.is_some() {
            format!(
                "; {} checked landmarks farther than {limit:.4}: {flagged:?}",
                flagged.len()
            )
        } else {
            String::new()
        }
    );
    Ok(())
}

fn align_command(scan_path: &Path, landmarks_path: &Path, out: &Path, json: bool) -> Result<()> {
    let template = morphface::register::Template::default_ict().map_err(|e| e.to_string())?;
    let mut scan = load(scan_path)?;
    let points = read_scan_landmarks(landmarks_path, template.landmarks.len())?;
    let template_points = template.landmark_points(&template.mesh.positions);
    let a = morphface::rigid::align_landmarks_robust(&points, &template_points, true)
        .map_err(|e| format!("alignment failed: {e}"))?;
    scan.positions.iter_mut().for_each(|p| *p = a.transform.apply(p));
    io::write_mesh(out, &scan, WriteOptions::default()).map_err(|e| e.to_string())?;
    let moved: Vec<_> = points.iter().map(|p| a.transform.apply(p)).collect();
    io::landmarks::write_landmarks_text(out.with_extension("landmarks.txt"), &moved).map_err(|e| e.to_string())?;
    let m = a.transform.to_matrix();
    #[derive(Serialize)]
    struct AlignReport {
        scale: f64,
        matrix: [[f64; 4]; 4],
        inlier_rms: f64,
        flagged_landmarks: Vec<usize>,
    }
    let report = AlignReport {
        scale: a.transform.scale,
        matrix: [0, 1, 2, 3].map(|i| [0, 1, 2, 3].map(|j| m[(i, j)])),
        inlier_rms: a.inlier_rms,
        flagged_landmarks: (0..a.inliers.len())
            .filter(|&i| !a.inliers[i] && points[i].iter().all(|x| x.is_finite()))
            .collect(),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    }
    eprintln!(
        "aligned {} into the template's frame (scale {:.5}: scan units to centimetres), landmark RMS {:.3} cm, {} flagged -> {}",
        scan_path.display(),
        report.scale,
        report.inlier_rms,
        report.flagged_landmarks.len(),
        out.display()
    );
    Ok(())
}
