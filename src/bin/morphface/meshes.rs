//! Commands on meshes themselves: inspection, Laplacians, closest points, repair and conversion.

use super::{Result, emit, load};
use clap::ValueEnum;
use morphface::io::{self, WriteOptions};
use morphface::mesh::geometry::{self, UnitGuess};
use morphface::mesh::laplacian::{LaplacianKind, laplacian};
use morphface::mesh::repair::{RepairOptions, repair};
use morphface::mesh::topology::{self, Edges};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// `morphface inspect`.
#[derive(clap::Args)]
pub(crate) struct InspectArgs {
    /// Mesh file (.ply, .obj, .off, .stl, .wrl).
    mesh: PathBuf,
}

impl InspectArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let InspectArgs { mesh } = self;
        inspect(&mesh, json)
    }
}

/// `morphface laplacian`.
#[derive(clap::Args)]
pub(crate) struct LaplacianArgs {
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long, value_enum, default_value_t = Kind::Cotangent)]
    kind: Kind,
    #[arg(long)]
    out: PathBuf,
}

impl LaplacianArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let LaplacianArgs { mesh, kind, out } = self;
        emit(json, write_laplacian(&mesh, kind, &out))
    }
}

/// `morphface closest`.
#[derive(clap::Args)]
pub(crate) struct ClosestArgs {
    #[arg(long)]
    mesh: PathBuf,
    #[arg(long)]
    points: PathBuf,
    #[arg(long)]
    out: PathBuf,
}

impl ClosestArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ClosestArgs { mesh, points, out } = self;
        emit(json, closest(&mesh, &points, &out))
    }
}

/// `morphface repair`.
#[derive(clap::Args)]
pub(crate) struct RepairArgs {
    input: PathBuf,
    output: PathBuf,
}

impl RepairArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let RepairArgs { input, output } = self;
        repair_command(&input, &output, json)
    }
}

/// `morphface convert`.
#[derive(clap::Args)]
pub(crate) struct ConvertArgs {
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
}

impl ConvertArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let ConvertArgs {
            input,
            output,
            ascii,
            float32,
            repair,
            landmark_indices,
        } = self;
        emit(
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
        )
    }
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

#[derive(Clone, Copy, ValueEnum)]
enum Kind {
    Uniform,
    Cotangent,
}
