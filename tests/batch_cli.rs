//! `morphface batch`: a broken scan is reported and skipped, a killed run
//! resumes with only the unfinished scans, and two shards give exactly the
//! unsharded run's outputs.

mod common;

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn morphface(args: &[&str]) -> Output {
    morphface_with_env(args, &[])
}

fn morphface_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_morphface"));
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_STEP",
    ] {
        command.env_remove(var);
    }
    command
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("run morphface")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Five simulated scans and a broken one, with their manifest.
fn write_scans(dir: &Path) -> std::path::PathBuf {
    let model = common::synth_model_args();
    let mut csv = String::from("scan,landmarks,identity,expression\n");
    for (i, expression) in ["neutral", "happy", "surprise", "sad", "anger"].iter().enumerate() {
        let case = dir.join(format!("case{i}"));
        let seed = (i + 1).to_string();
        let mut args: Vec<&str> = vec!["synth"];
        args.extend(model.iter().map(String::as_str));
        args.extend([
            "--out",
            s(&case),
            "--expression",
            expression,
            "--seed",
            &seed,
            "--resolution-mm",
            "1.2",
        ]);
        let out = morphface(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        // The last row has no landmarks: they are detected.
        let landmarks = if i == 4 {
            String::new()
        } else {
            format!("case{i}/landmarks.txt")
        };
        csv.push_str(&format!("case{i}/scan.ply,{landmarks},person{},{expression}\n", i % 2));
    }
    std::fs::write(
        dir.join("broken.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n",
    )
    .unwrap();
    csv.push_str("broken.ply,case0/landmarks.txt,person9,neutral\n");
    let manifest = dir.join("scans.csv");
    std::fs::write(&manifest, csv).unwrap();
    manifest
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn batch_skips_failures_resumes_and_shards() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = write_scans(dir.path());
    // A run killed after its first finished scan.
    let full = dir.path().join("full");
    let mut child = Command::new(env!("CARGO_BIN_EXE_morphface"))
        .args([
            "batch",
            "--manifest",
            s(&manifest),
            "--out",
            s(&full),
            "--jobs",
            "1",
            "--no-progress",
        ])
        .spawn()
        .unwrap();
    let start = Instant::now();
    let logs = full.join("logs");
    loop {
        let finished = std::fs::read_dir(&logs)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
                    .count()
            })
            .unwrap_or(0);
        if finished >= 1 || start.elapsed() > Duration::from_secs(120) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let first: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    assert!(
        !first.is_empty() && first.len() < 6,
        "killed after {} scans",
        first.len()
    );
    let stamps: Vec<_> = first
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().modified().unwrap())
        .collect();
    // The resumed run redoes only the unfinished scans and reports the broken one.
    let out = morphface(&[
        "batch",
        "--manifest",
        s(&manifest),
        "--out",
        s(&full),
        "--no-progress",
        "--json",
    ]);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("batch --json prints JSON");
    assert_eq!(report["already_done"].as_u64(), Some(first.len() as u64));
    assert_eq!(report["registered_total"].as_u64(), Some(5));
    assert_eq!(report["failed_this_run"].as_array().map(Vec::len), Some(1));
    assert!(log.contains(&format!("{} already done", first.len())), "{log}");
    assert!(log.contains("5 of 6 scans registered, 1 failed"), "{log}");
    assert!(log.contains("broken.ply"), "the failure names the scan: {log}");
    for (p, t) in first.iter().zip(&stamps) {
        assert_eq!(
            std::fs::metadata(p).unwrap().modified().unwrap(),
            *t,
            "{} was redone",
            p.display()
        );
    }
    let metrics = String::from_utf8(read(&full.join("metrics.csv"))).unwrap();
    assert_eq!(metrics.lines().count(), 7, "{metrics}");
    assert_eq!(metrics.matches(",failed,").count(), 1, "{metrics}");
    assert!(read(&full.join("logs/00006_person9_neutral.error.txt")).len() > 10);
    let free: serde_json::Value = serde_json::from_slice(&read(&full.join("logs/00005_person0_anger.json"))).unwrap();
    assert_eq!(free["landmarks"], "detected", "the row without landmarks");
    let registered = String::from_utf8(read(&full.join("registered.csv"))).unwrap();
    assert_eq!(registered.lines().count(), 6, "{registered}");
    assert!(registered.starts_with("mesh,identity,expression\n"));
    // Two shards, the first by --shard, the second as task 2 of a Slurm
    // array 1-2: exactly the unsharded outputs.
    let sharded = dir.path().join("sharded");
    let batch = [
        "batch",
        "--manifest",
        s(&manifest),
        "--out",
        s(&sharded),
        "--no-progress",
    ];
    let out = morphface(&[&batch[..], &["--shard", "1/2"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "2"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
    ];
    let out = morphface_with_env(&batch, &slurm);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("3 in this shard"), "the Slurm task is shard 2 of 2: {log}");
    for i in 1..=5 {
        let name = std::fs::read_dir(full.join("registered"))
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .find(|n| n.starts_with(&format!("{i:05}_")) && n.ends_with(".ply"))
            .unwrap();
        assert_eq!(
            read(&full.join("registered").join(&name)),
            read(&sharded.join("registered").join(&name)),
            "{name} differs between the sharded and the unsharded run"
        );
    }
    let parts: usize = ["registered.shard-1-of-2.csv", "registered.shard-2-of-2.csv"]
        .iter()
        .map(|f| String::from_utf8(read(&sharded.join(f))).unwrap().lines().count() - 1)
        .sum();
    assert_eq!(parts, 5);
    let out = morphface(&[
        "batch",
        "--manifest",
        s(&manifest),
        "--out",
        s(&sharded),
        "--shard",
        "3/2",
    ]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("--shard takes K/N"));
}
