//! `morphface convert`.

use crate::{Result, emit, load};
use morphface::io::{self, WriteOptions};
use morphface::mesh::repair::{RepairOptions, repair};
use std::path::{Path, PathBuf};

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
