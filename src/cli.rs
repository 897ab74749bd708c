//! `gimbald sweep run` and `gimbald sweep merge`: sweeps from the command line, one shard per
//! process, for the machine at hand or a cluster's array jobs (README, "Sweeps").

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::time::{Duration, Instant};

use clap::Subcommand;

use crate::http::wire::sweep::SweepSpec;
use crate::sweep::table::{self, ShardInfo};
use crate::sweep::{Status, run_parallel};

/// The `sweep` commands.
#[derive(Debug, Subcommand)]
pub enum SweepAction {
    /// Compute a sweep (or one shard of it) and write DIR/part-I.parquet.
    Run {
        /// The sweep spec (JSON, the body `POST /v1/sweeps` takes).
        spec: PathBuf,
        /// Directory for the part file (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// `I/N`: compute shard I of N; `N`: shard count only, I from `JOB_COMPLETION_INDEX`
        /// (Kubernetes Indexed Jobs) or `SLURM_ARRAY_TASK_ID` (Slurm arrays). Default `0/1`.
        #[arg(long)]
        shard: Option<String>,
        /// Worker threads (default: one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
    },
    /// Check that every shard of a sweep is in DIR exactly once and merge them, in run order.
    Merge {
        /// The directory holding the part files (every `*.parquet` in it).
        dir: PathBuf,
        /// The merged file.
        #[arg(long)]
        out: PathBuf,
        /// `parquet` or `csv` (default: from the file's extension, else parquet).
        #[arg(long)]
        format: Option<String>,
    },
}

/// Which shard: from `--shard I/N`, or `--shard N` with the index from the environment.
pub fn resolve_shard(
    arg: Option<&str>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<(u64, u64), String> {
    let Some(arg) = arg else {
        return Ok((0, 1));
    };
    let parse = |s: &str, what: &str| {
        s.trim()
            .parse::<u64>()
            .map_err(|_| format!("--shard: {what} `{s}` is not a whole number"))
    };
    let (i, n) = match arg.split_once('/') {
        Some((i, n)) => (parse(i, "index")?, parse(n, "count")?),
        None => {
            let n = parse(arg, "count")?;
            let i = if let Some(i) = env("JOB_COMPLETION_INDEX") {
                parse(&i, "JOB_COMPLETION_INDEX")?
            } else if let Some(i) = env("SLURM_ARRAY_TASK_ID") {
                let min = match env("SLURM_ARRAY_TASK_MIN") {
                    Some(m) => parse(&m, "SLURM_ARRAY_TASK_MIN")?,
                    None => 0,
                };
                parse(&i, "SLURM_ARRAY_TASK_ID")?
                    .checked_sub(min)
                    .ok_or("--shard: SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?
            } else {
                return Err(format!(
                    "--shard {n} gives the shard count only, and neither JOB_COMPLETION_INDEX \
                     nor SLURM_ARRAY_TASK_ID is set: give --shard I/{n}"
                ));
            };
            (i, n)
        }
    };
    if n == 0 || i >= n {
        return Err(format!("--shard: need 0 <= I < N, got {i}/{n}"));
    }
    Ok((i, n))
}

/// Run a `sweep` command; the error is the message to print.
pub fn sweep(action: SweepAction) -> Result<(), String> {
    match action {
        SweepAction::Run {
            spec,
            out,
            shard,
            threads,
        } => run(&spec, &out, shard.as_deref(), threads),
        SweepAction::Merge { dir, out, format } => merge(&dir, &out, format.as_deref()),
    }
}

fn run(spec_path: &Path, out: &Path, shard: Option<&str>, threads: usize) -> Result<(), String> {
    let text =
        std::fs::read_to_string(spec_path).map_err(|e| format!("{}: {e}", spec_path.display()))?;
    let at = |e: &dyn std::fmt::Display| format!("{}: {e}", spec_path.display());
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| at(&e))?;
    // The same contract as `POST /v1/sweeps`: the published schema first, then the parse.
    crate::http::contract::install(crate::http::openapi_value);
    crate::http::contract::check::<SweepSpec>("post", "/v1/sweeps", &value)
        .map_err(|e| at(&e.detail()))?;
    let spec: SweepSpec = serde_json::from_value(value).map_err(|e| at(&e))?;
    let plan = spec
        .plan()
        .map_err(|e| format!("{}: {}", spec_path.display(), e.detail()))?;
    let (index, count) = resolve_shard(shard, |k| std::env::var(k).ok())?;
    let range = plan.shard(index, count);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let total = range.end - range.start;
    eprintln!(
        "sweep {}: shard {index}/{count}, runs {}..{} ({total} of {})",
        &plan.spec_sha256[..12],
        range.start,
        range.end,
        plan.runs
    );
    let (cancel, done) = (AtomicBool::new(false), AtomicU64::new(0));
    let finished = AtomicBool::new(false);
    let started = Instant::now();
    let rows = std::thread::scope(|s| {
        let reporter = s.spawn(|| report(total, &done, &finished));
        let rows = run_parallel(&plan, range.clone(), threads, &cancel, &done);
        finished.store(true, Relaxed);
        let _ = reporter.join();
        rows
    })?;
    let secs = started.elapsed().as_secs_f64();
    let batch = table::batch(&plan, &rows)?;
    let info = ShardInfo {
        spec_sha256: plan.spec_sha256.clone(),
        index,
        count,
        runs: plan.runs,
    };
    let bytes = table::parquet_bytes(table::schema(&plan), &[batch], &info)?;
    let file = out.join(format!("part-{index}.parquet"));
    write_atomically(&file, &bytes)?;
    let ok = rows.iter().filter(|r| r.status == Status::Ok).count();
    eprintln!(
        "wrote {} ({total} runs in {secs:.2} s, {:.1} runs/s; {ok} ok, {} not)",
        file.display(),
        total as f64 / secs.max(1e-9),
        rows.len() - ok
    );
    Ok(())
}

/// Progress on stderr until `finished`: a bar on a terminal, a line every 10 s otherwise.
fn report(total: u64, done: &AtomicU64, finished: &AtomicBool) {
    if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs, {per_sec}, ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        while !finished.load(Relaxed) {
            bar.set_position(done.load(Relaxed));
            std::thread::sleep(Duration::from_millis(100));
        }
        bar.finish_and_clear();
        return;
    }
    let started = Instant::now();
    let mut last = Instant::now();
    while !finished.load(Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
        if last.elapsed() >= Duration::from_secs(10) {
            last = Instant::now();
            let d = done.load(Relaxed);
            let rate = d as f64 / started.elapsed().as_secs_f64();
            let eta = (total - d.min(total)) as f64 / rate.max(1e-9);
            eprintln!("{d}/{total} runs, {rate:.1} runs/s, ETA {eta:.0} s");
        }
    }
}

fn write_atomically(file: &Path, bytes: &[u8]) -> Result<(), String> {
    let name = file.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    // Unique per process, so that two tasks of one index (a retried pod beside its
    // predecessor) never write into one temporary file; synced before it takes the name.
    let tmp = file.with_file_name(format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        uuid::Uuid::new_v4().simple()
    ));
    let write = || -> std::io::Result<()> {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", tmp.display()));
    }
    std::fs::rename(&tmp, file).map_err(|e| format!("{}: {e}", file.display()))
}

fn merge(dir: &Path, out: &Path, format: Option<&str>) -> Result<(), String> {
    let csv = match format {
        Some("csv") => true,
        Some("parquet") => false,
        Some(f) => return Err(format!("--format: `parquet` or `csv`, got `{f}`")),
        None => out.extension().is_some_and(|e| e == "csv"),
    };
    let out_abs = std::fs::canonicalize(out).ok();
    let mut parts = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        let hidden = path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with('.'));
        if hidden || path.extension().is_none_or(|e| e != "parquet") {
            continue;
        }
        if out_abs.is_some() && std::fs::canonicalize(&path).ok() == out_abs {
            continue;
        }
        let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        parts.push((path.display().to_string(), bytes));
    }
    parts.sort_by(|a, b| a.0.cmp(&b.0));
    let n = parts.len();
    let (info, schema, batches) = table::merge(parts)?;
    let bytes = if csv {
        table::csv_bytes(&schema, &batches)
    } else {
        table::parquet_bytes(schema, &batches, &info)?
    };
    write_atomically(out, &bytes)?;
    let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
    eprintln!(
        "merged {n} shard{} ({rows} runs) into {}",
        if n == 1 { "" } else { "s" },
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_come_from_the_flag_or_the_cluster_engines_index() {
        let none = |_: &str| None;
        assert_eq!(resolve_shard(None, none), Ok((0, 1)));
        assert_eq!(resolve_shard(Some("2/4"), none), Ok((2, 4)));
        assert!(resolve_shard(Some("4/4"), none).is_err());
        assert!(
            resolve_shard(Some("4"), none)
                .unwrap_err()
                .contains("JOB_COMPLETION_INDEX")
        );
        let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "3".to_string());
        assert_eq!(resolve_shard(Some("4"), k8s), Ok((3, 4)));
        let slurm = |k: &str| match k {
            "SLURM_ARRAY_TASK_ID" => Some("5".to_string()),
            "SLURM_ARRAY_TASK_MIN" => Some("1".to_string()),
            _ => None,
        };
        assert_eq!(resolve_shard(Some("8"), slurm), Ok((4, 8)));
    }
}
