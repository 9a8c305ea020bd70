//! Batch registration from a manifest: parallel, resumable, shardable.

use crate::{Result, emit};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Row {
    index: usize,
    scan: PathBuf,
    /// None: an empty column, the landmarks are detected.
    landmarks: Option<PathBuf>,
    identity: String,
    expression: String,
}

impl Row {
    /// The output name: row number, identity and expression, file-system safe.
    fn name(&self) -> String {
        let clean = |s: &str| -> String {
            s.chars()
                .map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' })
                .collect()
        };
        format!(
            "{:05}_{}_{}",
            self.index + 1,
            clean(&self.identity),
            clean(&self.expression)
        )
    }
}

fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let base = path.parent().unwrap_or(Path::new("."));
    let table = crate::table::read_columns(path, &["scan", "landmarks", "identity", "expression"])?;
    Ok(table
        .into_iter()
        .enumerate()
        .map(|(index, (_, f))| Row {
            index,
            scan: base.join(&f[0]),
            landmarks: (!f[1].trim().is_empty()).then(|| base.join(&f[1])),
            identity: f[2].clone(),
            expression: f[3].clone(),
        })
        .collect())
}

/// `K/N` → (K − 1, N).
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let bad = || format!("--shard takes K/N with 1 <= K <= N, got '{s}'");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || n == 0 || k > n {
        return Err(bad());
    }
    Ok((k - 1, n))
}

/// The shard of a Slurm array task, from its environment
/// (`SLURM_ARRAY_TASK_ID`, `_COUNT`, `_MIN`, `_STEP`), as (K − 1, N):
/// `--array=0-3`, `--array=1-4` and `--array=0-6:2` each give four shards.
/// `None` outside an array job.
fn slurm_shard(var: impl Fn(&str) -> Option<String>) -> Option<Result<(usize, usize)>> {
    let id = var("SLURM_ARRAY_TASK_ID")?;
    let number = |name: &str, default: Option<usize>| -> Result<usize> {
        match var(name) {
            Some(v) => v
                .trim()
                .parse()
                .map_err(|_| format!("{name}='{v}' is not a non-negative integer")),
            None => default.ok_or_else(|| format!("SLURM_ARRAY_TASK_ID is set but {name} is not")),
        }
    };
    Some((|| {
        let id: usize = id
            .trim()
            .parse()
            .map_err(|_| format!("SLURM_ARRAY_TASK_ID='{id}' is not a non-negative integer"))?;
        let count = number("SLURM_ARRAY_TASK_COUNT", None)?;
        let min = number("SLURM_ARRAY_TASK_MIN", Some(0))?;
        let step = number("SLURM_ARRAY_TASK_STEP", Some(1))?.max(1);
        if id < min || (id - min) % step != 0 || (id - min) / step >= count {
            return Err(format!(
                "the Slurm array task {id} is not one of {count} tasks from {min} in steps of {step} \
                 (an array with gaps, e.g. --array=1,5? give --shard K/N)"
            ));
        }
        Ok(((id - min) / step, count))
    })())
}

#[derive(Serialize)]
struct MetricsRow {
    name: String,
    scan: String,
    identity: String,
    expression: String,
    status: String,
    corresponded: u64,
    feature_point_error_percent_iod: f64,
    point_to_surface_percent_iod: f64,
    seconds: f64,
}

pub fn run(
    manifest: &Path,
    out: &Path,
    shard: Option<&str>,
    jobs: usize,
    method: &str,
    prior: &str,
    progress: bool,
) -> Result<serde_json::Value> {
    if !matches!(method, "laplacian" | "nicp") {
        return Err(format!("unknown method '{method}' (laplacian, nicp)"));
    }
    let rows = read_rows(manifest)?;
    let (part, parts) = match shard {
        Some(s) => parse_shard(s)?,
        None => slurm_shard(|name| std::env::var(name).ok())
            .transpose()?
            .unwrap_or((0, 1)),
    };
    let mine: Vec<&Row> = rows.iter().filter(|r| r.index % parts == part).collect();
    let (reg_dir, log_dir) = (out.join("registered"), out.join("logs"));
    for d in [&reg_dir, &log_dir] {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let done = |r: &Row| {
        log_dir.join(format!("{}.json", r.name())).exists() && reg_dir.join(format!("{}.ply", r.name())).exists()
    };
    let todo: Vec<&Row> = mine.iter().copied().filter(|r| !done(r)).collect();
    let jobs = if jobs == 0 {
        (std::thread::available_parallelism().map_or(2, |n| n.get()) / 2).max(1)
    } else {
        jobs
    };
    eprintln!(
        "batch: {} scans in the manifest, {} in this shard, {} already done, {} to register ({} at once)",
        rows.len(),
        mine.len(),
        mine.len() - todo.len(),
        todo.len(),
        jobs
    );
    let bar = if progress {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} scans  {per_sec}  elapsed {elapsed_precise}  left {eta_precise}  {msg}",
            )
            .expect("a valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(todo.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(row) = todo.get(i) else { break };
                    let name = row.name();
                    let mesh = reg_dir.join(format!("{name}.ply"));
                    let corr = reg_dir.join(format!("{name}.corresponded.txt"));
                    let report = log_dir.join(format!("{name}.json"));
                    let error_file = log_dir.join(format!("{name}.error.txt"));
                    // The report goes last: written (atomically) only once the mesh is complete.
                    let tmp_report = log_dir.join(format!("{name}.json.pending"));
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        crate::registration::register(
                            &row.scan,
                            row.landmarks.as_deref(),
                            &mesh,
                            None,
                            None,
                            Some(&tmp_report),
                            Some(&corr),
                            prior,
                            method,
                            None,
                            crate::registration::Output::Quiet,
                        )
                    }))
                    .unwrap_or_else(|_| Err("internal error (panic) while registering".into()));
                    match result.and_then(|()| {
                        std::fs::rename(&tmp_report, &report).map_err(|e| format!("{}: {e}", report.display()))
                    }) {
                        Ok(()) => {
                            let _ = std::fs::remove_file(&error_file);
                        }
                        Err(message) => {
                            let _ = std::fs::remove_file(&tmp_report);
                            let _ = std::fs::write(&error_file, format!("{}: {message}\n", row.scan.display()));
                            bar.suspend(|| eprintln!("failed: {} ({}): {message}", name, row.scan.display()));
                            failures.lock().expect("unpoisoned").push(name);
                        }
                    }
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    // Tables over the whole shard (this run's scans and earlier ones).
    let suffix = if parts > 1 {
        format!(".shard-{}-of-{parts}", part + 1)
    } else {
        String::new()
    };
    let mut metrics = csv::Writer::from_writer(Vec::new());
    let mut registered = String::from("mesh,identity,expression\n");
    let mut ok = 0;
    for r in &mine {
        let name = r.name();
        let report = log_dir.join(format!("{name}.json"));
        let row = match std::fs::read_to_string(&report)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        {
            Some(v) => {
                ok += 1;
                registered.push_str(&format!("registered/{name}.ply,{},{}\n", r.identity, r.expression));
                MetricsRow {
                    name,
                    scan: r.scan.display().to_string(),
                    identity: r.identity.clone(),
                    expression: r.expression.clone(),
                    status: "ok".into(),
                    corresponded: v["corresponded_vertices"].as_u64().unwrap_or(0),
                    feature_point_error_percent_iod: v["metrics"]["feature_point_error_percent_iod"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    point_to_surface_percent_iod: v["metrics"]["point_to_surface_percent_iod"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    seconds: v["timings"]["total"].as_f64().unwrap_or(f64::NAN),
                }
            }
            None => MetricsRow {
                name,
                scan: r.scan.display().to_string(),
                identity: r.identity.clone(),
                expression: r.expression.clone(),
                status: "failed".into(),
                corresponded: 0,
                feature_point_error_percent_iod: f64::NAN,
                point_to_surface_percent_iod: f64::NAN,
                seconds: f64::NAN,
            },
        };
        metrics.serialize(row).map_err(|e| e.to_string())?;
    }
    let table = metrics.into_inner().map_err(|e| e.to_string())?;
    let write = |path: PathBuf, bytes: &[u8]| -> Result<()> {
        morphface::io::write_atomically(&path, |w| w.write_all(bytes).map_err(morphface::io::IoError::stream))
            .map_err(|e| e.to_string())
    };
    write(out.join(format!("metrics{suffix}.csv")), &table)?;
    write(out.join(format!("registered{suffix}.csv")), registered.as_bytes())?;
    let failed = failures.into_inner().expect("unpoisoned");
    eprintln!(
        "batch: {ok} of {} scans registered, {} failed this run{}; tables in {}",
        mine.len(),
        failed.len(),
        if failed.is_empty() {
            String::new()
        } else {
            format!(" ({})", failed.join(", "))
        },
        out.display()
    );
    Ok(serde_json::json!({
        "manifest_scans": rows.len(),
        "shard_scans": mine.len(),
        "already_done": mine.len() - todo.len(),
        "registered_this_run": todo.len() - failed.len(),
        "registered_total": ok,
        "failed_this_run": failed,
        "metrics": out.join(format!("metrics{suffix}.csv")),
        "manifest_out": out.join(format!("registered{suffix}.csv")),
    }))
}

/// `morphface batch`.
#[derive(clap::Args)]
pub(crate) struct BatchArgs {
    #[arg(long)]
    manifest: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// `K/N`: this machine's part, K in 1..=N. Without it, a Slurm array
    /// task takes its part from `SLURM_ARRAY_TASK_ID` and
    /// `SLURM_ARRAY_TASK_COUNT`; `1/1` is the whole manifest everywhere.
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
}

impl BatchArgs {
    pub(crate) fn run(self, json: bool) -> Result<()> {
        let BatchArgs {
            manifest,
            out,
            shard,
            jobs,
            method,
            prior,
            no_progress,
        } = self;
        emit(
            json,
            run(&manifest, &out, shard.as_deref(), jobs, &method, &prior, !no_progress),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::slurm_shard;

    fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| pairs.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    #[test]
    fn slurm_arrays_from_0_from_1_and_with_steps_give_the_same_shards() {
        let shard = |pairs: &[(&str, &str)]| slurm_shard(env(pairs)).map(|r| r.unwrap());
        assert_eq!(shard(&[]), None);
        let zero = [("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "4")];
        assert_eq!(shard(&zero), Some((2, 4)));
        let one = [
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        assert_eq!(shard(&one), Some((2, 4)));
        let step = [
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        assert_eq!(shard(&step), Some((2, 4)));
    }

    #[test]
    fn an_inconsistent_slurm_environment_is_an_error_that_names_it() {
        let err = |pairs: &[(&str, &str)]| slurm_shard(env(pairs)).unwrap().unwrap_err();
        assert!(err(&[("SLURM_ARRAY_TASK_ID", "2")]).contains("SLURM_ARRAY_TASK_COUNT"));
        assert!(err(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "4")]).contains("'x'"));
        assert!(err(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_COUNT", "4")]).contains("--shard"));
        let gap = [
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ];
        assert!(err(&gap).contains("not one of 2 tasks"));
    }
}
