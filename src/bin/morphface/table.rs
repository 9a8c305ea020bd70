//! CSV manifests: named columns, paths relative to the manifest.

use super::Result;
use std::path::Path;

/// The rows of the CSV file `path` as the fields of `columns` (in that
/// order, whatever the file's column order; trimmed), with the line number
/// of each row. A missing column is an error naming the expected header.
pub fn read_columns(path: &Path, columns: &[&str]) -> Result<Vec<(usize, Vec<String>)>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let headers = reader
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .clone();
    let index: Vec<usize> = columns
        .iter()
        .map(|name| {
            headers.iter().position(|h| h == *name).ok_or_else(|| {
                format!(
                    "{}: no '{name}' column (the header must be {})",
                    path.display(),
                    columns.join(",")
                )
            })
        })
        .collect::<Result<_>>()?;
    reader
        .records()
        .enumerate()
        .map(|(row, record)| {
            let r = record.map_err(|e| format!("{}: {e}", path.display()))?;
            Ok((
                row + 2,
                index.iter().map(|&k| r.get(k).unwrap_or("").to_string()).collect(),
            ))
        })
        .collect()
}
