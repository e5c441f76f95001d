//! `farm status` and `farm report`: what ran, and the table behind the paper's Fig. 5.

use super::UsageError;
use crate::farm::store::{JobRow, Store};
use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The SQLite store.
    #[arg(long, default_value = "results/farm.sqlite")]
    db: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    /// A Markdown table.
    Md,
    /// Comma-separated values with a header.
    Csv,
    /// One JSON array of objects.
    Json,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The SQLite store.
    #[arg(long, default_value = "results/farm.sqlite")]
    db: PathBuf,
    /// The sweep (default: every sweep in the store).
    #[arg(long)]
    sweep: Option<String>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Md)]
    format: Format,
    /// Group by these, comma-separated: grid axis paths (`appo.arms`, `env.difficulty`)
    /// or columns (`variant`, `algorithm`, `env`, `difficulty`, `arms`, `seed`). Default:
    /// the variant and every grid axis except `seed`.
    #[arg(long, value_delimiter = ',')]
    group_by: Option<Vec<String>>,
}

fn open_existing(db: &Path) -> Result<Store> {
    if !db.exists() {
        bail!(UsageError(format!(
            "no store at {}: run `farm run MANIFEST --db {}` first",
            db.display(),
            db.display()
        )));
    }
    Ok(Store::open(db)?)
}

pub fn status(args: &StatusArgs) -> Result<()> {
    let store = open_existing(&args.db)?;
    let mut out = std::io::stdout().lock();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    for sweep in store.sweeps()? {
        let jobs = store.jobs(&sweep)?;
        let count = |s: &str| jobs.iter().filter(|j| j.status == s).count();
        let steps: i64 = jobs.iter().map(|j| j.env_steps).sum();
        writeln!(
            out,
            "{sweep}: {} jobs — {} done, {} running, {} pending, {} failed; {} env steps stored",
            jobs.len(),
            count("done"),
            count("running"),
            count("pending"),
            count("failed"),
            steps
        )?;
        // Throughput of the finished jobs, and an ETA for the rest at that rate per job.
        let finished: Vec<&JobRow> = jobs.iter().filter(|j| j.summary.is_some()).collect();
        let first_start = jobs
            .iter()
            .filter_map(|j| j.started_at)
            .fold(f64::INFINITY, f64::min);
        let last_end = jobs
            .iter()
            .filter_map(|j| j.finished_at)
            .fold(0.0f64, f64::max);
        if !finished.is_empty() && last_end > first_start {
            // Up to now while jobs run; up to the last finish once the sweep is idle.
            let end = if count("running") > 0 { now } else { last_end };
            let rate = steps as f64 / (end - first_start).max(1e-9);
            let per_job: f64 = finished
                .iter()
                .map(|j| j.summary.as_ref().unwrap().wall_seconds)
                .sum::<f64>()
                / finished.len() as f64;
            let left = count("pending") + count("running");
            writeln!(
                out,
                "  throughput {:.0} env steps/s overall; {:.1} s per job; {} left ≈ {:.0} s of worker time",
                rate,
                per_job,
                left,
                per_job * left as f64
            )?;
        }
        for job in jobs.iter().filter(|j| j.status == "failed") {
            writeln!(
                out,
                "  failed {} {} seed {} ({}), attempt {}: {}",
                job.algorithm,
                job.env,
                job.seed,
                &job.key[..12],
                job.attempts,
                job.error.as_deref().unwrap_or("no reason stored")
            )?;
        }
    }
    Ok(())
}

/// The value of grouping dimension `name` for `job`.
fn dimension(job: &JobRow, name: &str) -> Value {
    match name {
        "variant" => json!(job.variant.as_deref().unwrap_or("-")),
        "algorithm" => json!(job.algorithm),
        "env" => json!(job.env),
        "difficulty" => json!(job.difficulty),
        "arms" => json!(job.arms),
        "seed" => json!(job.seed),
        axis => job.axes.get(axis).cloned().unwrap_or(Value::Null),
    }
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n;
    let std = if values.len() > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (mean, std)
}

pub fn report(args: &ReportArgs) -> Result<()> {
    let store = open_existing(&args.db)?;
    let sweeps = match &args.sweep {
        Some(name) => {
            let all = store.sweeps()?;
            if !all.contains(name) {
                bail!(UsageError(format!(
                    "no sweep `{name}` in {}; it has: {}",
                    args.db.display(),
                    all.join(", ")
                )));
            }
            vec![name.clone()]
        }
        None => store.sweeps()?,
    };
    let mut rows: Vec<Value> = Vec::new();
    for sweep in sweeps {
        let jobs = store.jobs(&sweep)?;
        let dims: Vec<String> = match &args.group_by {
            Some(dims) => dims.clone(),
            None => {
                let mut dims = vec!["variant".to_string(), "algorithm".to_string()];
                let mut axes: Vec<String> = jobs
                    .iter()
                    .flat_map(|j| j.axes.keys().cloned())
                    .filter(|k| k != "seed")
                    .collect();
                axes.sort();
                axes.dedup();
                dims.extend(axes);
                dims
            }
        };
        let mut groups: BTreeMap<String, (Vec<Value>, Vec<&JobRow>)> = BTreeMap::new();
        for job in &jobs {
            let values: Vec<Value> = dims.iter().map(|d| dimension(job, d)).collect();
            let key = serde_json::to_string(&values).expect("serialises");
            groups
                .entry(key)
                .or_insert_with(|| (values, Vec::new()))
                .1
                .push(job);
        }
        // Keep the manifest's order of first appearance.
        let mut ordered: Vec<&(Vec<Value>, Vec<&JobRow>)> = groups.values().collect();
        ordered.sort_by_key(|(_, members)| jobs.iter().position(|j| j.key == members[0].key));
        for (values, members) in ordered {
            let done: Vec<_> = members.iter().filter_map(|j| j.summary.as_ref()).collect();
            let (mean, std) = mean_std(&done.iter().map(|s| s.last100_mean).collect::<Vec<_>>());
            let (var, _) = mean_std(&done.iter().map(|s| s.last100_var).collect::<Vec<_>>());
            let (success, _) = mean_std(&done.iter().map(|s| s.success_rate).collect::<Vec<_>>());
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            for (d, v) in dims.iter().zip(values) {
                row.insert(d.clone(), v.clone());
            }
            row.insert("seeds_done".into(), json!(done.len()));
            row.insert("jobs".into(), json!(members.len()));
            row.insert("last100_mean".into(), json!(mean));
            row.insert("last100_mean_std".into(), json!(std));
            row.insert("last100_var".into(), json!(var));
            row.insert("success_rate".into(), json!(success));
            row.insert(
                "env_steps".into(),
                json!(members.iter().map(|j| j.env_steps).sum::<i64>()),
            );
            row.insert(
                "wall_seconds".into(),
                json!(done.iter().map(|s| s.wall_seconds).sum::<f64>()),
            );
            rows.push(Value::Object(row));
        }
    }
    let mut out = std::io::stdout().lock();
    match args.format {
        Format::Json => writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?,
        Format::Csv | Format::Md => {
            const STATS: [&str; 8] = [
                "seeds_done",
                "jobs",
                "last100_mean",
                "last100_mean_std",
                "last100_var",
                "success_rate",
                "env_steps",
                "wall_seconds",
            ];
            // sweep, then the grouping dimensions in the order asked, then the statistics.
            let mut columns: Vec<String> = vec!["sweep".into()];
            for row in &rows {
                for key in row.as_object().expect("rows are objects").keys() {
                    if key != "sweep" && !STATS.contains(&key.as_str()) && !columns.contains(key) {
                        columns.push(key.clone());
                    }
                }
            }
            if let Some(dims) = &args.group_by {
                columns[1..]
                    .sort_by_key(|c| dims.iter().position(|d| d == c).unwrap_or(usize::MAX));
            }
            columns.extend(STATS.iter().map(|s| s.to_string()));
            let cell = |v: &Value| match v {
                Value::String(s) => s.clone(),
                Value::Number(n) if n.is_f64() => format!("{:.2}", n.as_f64().unwrap()),
                Value::Null => "-".into(),
                other => other.to_string(),
            };
            if args.format == Format::Csv {
                writeln!(out, "{}", columns.join(","))?;
                for row in &rows {
                    let cells: Vec<String> = columns
                        .iter()
                        .map(|c| row[c].to_string().trim_matches('"').to_string())
                        .collect();
                    writeln!(out, "{}", cells.join(","))?;
                }
            } else {
                writeln!(out, "| {} |", columns.join(" | "))?;
                writeln!(
                    out,
                    "|{}|",
                    columns.iter().map(|_| "---").collect::<Vec<_>>().join("|")
                )?;
                for row in &rows {
                    let cells: Vec<String> = columns.iter().map(|c| cell(&row[c])).collect();
                    writeln!(out, "| {} |", cells.join(" | "))?;
                }
            }
        }
    }
    Ok(())
}
