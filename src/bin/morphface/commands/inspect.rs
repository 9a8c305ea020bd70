//! `morphface inspect`.

use crate::{Result, load};
use morphface::mesh::geometry::{self, UnitGuess};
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
