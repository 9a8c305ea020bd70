//! The `morphface` command-line program.

use clap::{Parser, Subcommand};
use morphface::mesh::TriMesh;
use std::path::Path;
use std::process::ExitCode;

mod commands;
mod model;
mod plot;
mod registration;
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
    Inspect(commands::inspect::InspectArgs),
    /// Writes the Laplacian of a mesh as read (no repair, vertex order kept)
    /// in Matrix Market coordinate format (1-based, all entries listed).
    /// Off-diagonal entries are the positive edge weights, the diagonal is
    /// minus their sum.
    ///
    /// Example: morphface laplacian --mesh face.ply --kind cotangent --out L.mtx
    Laplacian(commands::laplacian::LaplacianArgs),
    /// For each query point (one `x y z` per line), the closest point of the
    /// mesh surface: one output line `x y z distance face_id` (face_id is the
    /// triangle index in the mesh as read; `nan nan nan nan -1` for a
    /// non-finite query).
    ///
    /// Example: morphface closest --mesh scan.ply --points template_vertices.txt --out closest.txt
    Closest(commands::closest::ClosestArgs),
    /// Simulates a range scan of an ICT face with known ground truth: writes
    /// scan.ply, landmarks.txt (68, iBUG order, noisy), truth.ply (the true
    /// face in template topology, scan frame and units) and visible.txt (the
    /// template vertices the scanner saw, one index per line).
    ///
    /// Example: morphface synth --model ict_face_only.npz --out case1 --expression happy --views 2 --occluder hand
    Synth(commands::synth::SynthArgs),
    /// Writes a registration prior (mean, identity modes, expression shapes;
    /// 16-bit) from the ICT model archive. The built-in prior is
    /// data/template/ict_prior_{identity,expression}.npz, made by the example.
    ///
    /// Example: morphface make-prior --model ict_face_only.npz --identity-modes 100 --min-step 1e-4 --out ict_prior_identity.npz --expression-out ict_prior_expression.npz
    MakePrior(commands::make_prior::MakePriorArgs),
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
    Register(commands::register::RegisterArgs),
    /// Writes a synthetic training set in the ICT topology (millimetres):
    /// people drawn from the ICT identity distribution with personal shape
    /// detail outside its span, each in the chosen expressions, as PLY files
    /// under DIR/faces and the manifest DIR/train.csv that build-model reads.
    ///
    /// Example: morphface synth-faces --model ict_face_only.npz --out train/ --identities 60
    SynthFaces(commands::synth_faces::SynthFacesArgs),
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
    Batch(commands::batch::BatchArgs),
    /// Per-vertex distances of a mesh from a reference: to the vertex of the
    /// same index when both share a topology (e.g. a registration against
    /// its ground truth), else (or with --surface) to the reference's
    /// surface. Writes one distance per line; prints mean, median and max.
    ///
    /// Example: morphface compare --mesh registered.ply --reference truth.ply --out error.txt
    Compare(commands::compare::CompareArgs),
    /// Random faces from a model (coefficients ~ N(0, 1)), or one expression
    /// animated: frames from the neutral face of a random person to the
    /// expression of a given face of the model's topology.
    ///
    /// Example: morphface sample --model model.npz --count 10 --out samples/
    Sample(commands::sample::SampleArgs),
    /// Animates a face: fits the model to FACE and to EXPRESSION (meshes in
    /// the model's topology), then writes frames from FACE's person in
    /// neutral to FACE's person with EXPRESSION's expression (expression transfer).
    ///
    /// Example: morphface animate --model model.npz --face alice.ply --expression bob_smile.ply --frames 12 --out frames/
    Animate(commands::animate::AnimateArgs),
    /// A caricature of a face in the model's topology: the model is fitted
    /// (with a pose), its identity's distance from the mean face scaled by
    /// FACTOR, its expression kept, and the face written in the input's frame.
    ///
    /// Example: morphface caricature --model model.npz --mesh registered.ply --factor 1.8 --out caricature.ply
    Caricature(commands::caricature::CaricatureArgs),
    /// Repairs a mesh (unreferenced, duplicate and degenerate elements,
    /// non-manifold edges, bow-tie vertices) and writes it; prints what changed.
    ///
    /// Example: morphface repair scan.ply scan_repaired.ply --json
    Repair(commands::repair::RepairArgs),
    /// Finds the face in a scan (any frame, orientation and unit) and writes
    /// its 68 iBUG landmarks in the scan's frame and units, one `x y z` per
    /// line, `nan nan nan` where the scan does not show one; the report has
    /// a confidence per landmark. With --check, flags the landmarks of a
    /// file (placed by hand, say) farther than --check-distance from the
    /// detected ones.
    ///
    /// Example: morphface landmarks --scan S.ply --out S_landmarks.txt --json
    Landmarks(commands::landmarks::LandmarksArgs),
    /// Moves a scan into the template's frame and units by the similarity
    /// from its landmarks (robust to wrong ones), writing the moved scan and
    /// its landmarks; prints the transform, the scale (units) and the flagged landmarks.
    ///
    /// Example: morphface align --scan S.ply --scan-landmarks S.txt --out S_aligned.ply --json
    Align(commands::align::AlignArgs),
    /// Denoises a scan by registration (paper §5.1): the registered template
    /// is the smooth version of the scan (template topology, the scan's frame).
    ///
    /// Example: morphface denoise --scan noisy.ply --scan-landmarks noisy.txt --out smooth.ply
    Denoise(commands::denoise::DenoiseArgs),
    /// Draws meshes side by side into a PNG, shaded from a chosen view, each
    /// optionally coloured by per-vertex values (an error heatmap, posterior
    /// standard deviations, a 0/1 correspondence mask) with a colour bar.
    /// All panels are framed as the first mesh.
    ///
    /// Example: morphface render --mesh scan.ply --title scan --mesh reg.ply --title registered --mesh reg.ply --title "error (mm)" --scalar 3:error.txt --out panel.png
    Render(commands::render::RenderArgs),
    /// Builds the two-PCA morphable model from registered faces: identity
    /// PCA on the neutral faces, expression PCA on each expressive face's
    /// offset from its identity's neutral face. The manifest is CSV with the
    /// header `mesh,identity,expression`, mesh paths relative to the
    /// manifest, `neutral` marking each identity's neutral face (exactly
    /// one). All meshes must share the first neutral face's topology. The
    /// faces stream from disk, so large sets need little memory.
    ///
    /// Example: morphface build-model --manifest train.csv --out model.npz --identity-components 40 --expression-components 40
    BuildModel(commands::build_model::BuildModelArgs),
    /// Fits the model to a mesh in the model's topology (e.g. a registered
    /// scan) from the observed vertices only, identity and expression
    /// jointly, and writes the full reconstructed face. `--observed` lists
    /// the observed vertex indices, one per line (all vertices without it),
    /// e.g. the `--corresponded` list of `register`.
    ///
    /// Example: morphface fit --model model.npz --mesh registered.ply --observed corresponded.txt --out face.ply --report fit.json
    Fit(commands::fit::FitArgs),
    /// Reconstructs the occluded parts of a registered face: fits the model
    /// to the observed vertices and replaces the others with the model,
    /// blended over a few rings of vertices at the seam.
    ///
    /// Example: morphface reconstruct --model model.npz --mesh registered.ply --observed corresponded.txt --out reconstructed.ply
    Reconstruct(commands::reconstruct::ReconstructArgs),
    /// Writes a model in another format: bfm2017-h5 (the Basel Face Model
    /// 2017 / statismo HDF5 layout, for Scalismo and statismo) or npz.
    ///
    /// Example: morphface export-model --model model.npz --format bfm2017-h5 --out model.h5
    ExportModel(commands::export_model::ExportModelArgs),
    /// Reads a model from another format into the native one: bfm2017-h5,
    /// or ict-npz (the ICT face model archive: 100 identity directions and
    /// its 53 expression shapes, weights taken as N(0, sd²)).
    ///
    /// Example: morphface import-model --format ict-npz --in ict_face_only.npz --out ict_model.npz
    ImportModel(commands::import_model::ImportModelArgs),
    /// Model quality from a training manifest (as build-model's): compactness,
    /// leave-one-identity-out generalisation and specificity, as CSV files in DIR.
    ///
    /// Example: morphface evaluate --manifest train.csv --out eval/ --folds 10
    Evaluate(commands::evaluate::EvaluateArgs),
    /// Converts between mesh formats (by extension). The input may also be an
    /// ICT-style .npz archive, whose neutral face is read.
    ///
    /// Example: morphface convert scan.obj scan.ply --repair
    Convert(commands::convert::ConvertArgs),
}

type Result<T> = std::result::Result<T, String>;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let json = cli.json;
    let result = match cli.command {
        Command::Inspect(a) => a.run(json),
        Command::Laplacian(a) => a.run(json),
        Command::Closest(a) => a.run(json),
        Command::Synth(a) => a.run(json),
        Command::MakePrior(a) => a.run(json),
        Command::Register(a) => a.run(json),
        Command::SynthFaces(a) => a.run(json),
        Command::Batch(a) => a.run(json),
        Command::Compare(a) => a.run(json),
        Command::Sample(a) => a.run(json),
        Command::Animate(a) => a.run(json),
        Command::Caricature(a) => a.run(json),
        Command::Repair(a) => a.run(json),
        Command::Landmarks(a) => a.run(json),
        Command::Align(a) => a.run(json),
        Command::Denoise(a) => a.run(json),
        Command::Render(a) => a.run(json),
        Command::BuildModel(a) => a.run(json),
        Command::Fit(a) => a.run(json),
        Command::Reconstruct(a) => a.run(json),
        Command::ExportModel(a) => a.run(json),
        Command::ImportModel(a) => a.run(json),
        Command::Evaluate(a) => a.run(json),
        Command::Convert(a) => a.run(json),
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
    let mut points = morphface::io::landmarks::read_landmarks(path)
        .map_err(|e| e.to_string())?
        .points;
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
    morphface::io::read_mesh(path).map_err(|e| e.to_string())
}

/// A scan: a mesh, or a point cloud (`.pcd`, a mesh file without faces)
/// triangulated, with a line on stderr saying so unless `quiet`.
fn load_scan(path: &Path, quiet: bool) -> Result<TriMesh> {
    let options = morphface::mesh::cloud::CloudOptions::default();
    let (mesh, report) = morphface::io::read_scan(path, &options).map_err(|e| e.to_string())?;
    if let Some(r) = report.filter(|_| !quiet) {
        let kind = if r.organised {
            "an organised point cloud"
        } else {
            "a point cloud"
        };
        eprintln!(
            "{}: {kind}, triangulated: {} triangles over {} of its {} points ({} candidate triangles dropped as gaps or folds)",
            path.display(),
            r.triangles,
            r.points_used,
            r.points,
            r.triangles_rejected
        );
    }
    Ok(mesh)
}
