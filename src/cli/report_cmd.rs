//! `farm status` and `farm report`: what ran, and the table behind the paper's Fig. 5.

use super::common::{BootstrapArgs, chosen_sweeps, dimensions, open_existing};
use crate::algo::eval::mean_sample_std;
use crate::farm::store::{JobRow, Store};
use crate::page;
use crate::plot::{self, FigureOptions};
use crate::report::bandit::RunPulls;
use crate::report::stats::{Bootstrap, Interval};
use crate::report::{self, Statistics};
use anyhow::Result;
use clap::{Args, ValueEnum};
use serde_json::{Value, json};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The SQLite store.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Format {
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
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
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
    /// Add per-group mean, median and interquartile mean of the final scores with
    /// stratified bootstrap intervals, and the probability of improvement between groups.
    #[arg(long)]
    stats: bool,
    /// Add what APPO's bandit did per group: the concentration of its pulls over the
    /// second half of each run, and each arm's pulls and mean reward with an interval.
    #[arg(long)]
    bandit: bool,
    /// Add the learners' diagnostics per group: each run's mean over its last 10 % of
    /// updates (approx-KL, clip fraction, entropy, explained variance, …; SAC: Q losses,
    /// α, mean Q, …), averaged over the group's runs.
    #[arg(long, visible_alias = "updates")]
    diagnostics: bool,
    #[command(flatten)]
    bootstrap: BootstrapArgs,
    /// Also write one self-contained HTML page (manifest, tables, statistics, figures).
    #[arg(long, value_name = "PATH")]
    html: Option<PathBuf>,
    /// Reward-curve smoothing window of the HTML page's figures (episodes).
    #[arg(long, default_value_t = 20)]
    smoothing: usize,
}

pub fn status(args: &StatusArgs) -> Result<()> {
    let store = open_existing(&args.db)?;
    let mut out = std::io::stdout().lock();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let sweeps = store.sweeps()?;
    if sweeps.is_empty() {
        writeln!(
            out,
            "{}: no sweeps yet; `farm run MANIFEST --db {}` adds one",
            args.db.display(),
            args.db.display()
        )?;
    }
    for sweep in sweeps {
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
            // Wall time at the rate jobs have lately been finishing (all workers, claims
            // and writes included), which is what a person waits for.
            let finish_times: Vec<f64> = finished.iter().filter_map(|j| j.finished_at).collect();
            let wall = match crate::report::recent_job_rate(&finish_times) {
                Some(jobs_per_second) => format!(
                    "≈ {:.0} s of wall time at the rate of the last {} finishes ({:.3} jobs/s)",
                    left as f64 / jobs_per_second,
                    finish_times.len().min(crate::report::RATE_WINDOW),
                    jobs_per_second
                ),
                None => "wall time: estimating… (needs two finishes apart in time)".to_string(),
            };
            // Each job left at the mean time of finished jobs of its own algorithm (a SAC
            // job takes ten times a PPO one: the sweep's mean promised minutes for hours),
            // or of all finished jobs where none of its algorithm has finished.
            let mean_of = |algorithm: &str| {
                let times: Vec<f64> = finished
                    .iter()
                    .filter(|j| j.algorithm == algorithm)
                    .map(|j| j.summary.as_ref().unwrap().wall_seconds)
                    .collect();
                if times.is_empty() {
                    per_job
                } else {
                    times.iter().sum::<f64>() / times.len() as f64
                }
            };
            // A fold from +0: an empty f64 sum is −0, printed "-0 s".
            let worker_left = jobs
                .iter()
                .filter(|j| j.status == "pending" || j.status == "running")
                .map(|j| mean_of(&j.algorithm))
                .fold(0.0, |total, t| total + t);
            writeln!(
                out,
                "  throughput {:.0} env steps/s overall; {:.1} s per job; {} left ≈ {:.0} s of worker time (each at its algorithm's mean), {wall}",
                rate, per_job, left, worker_left,
            )?;
        }
        let checkpoints = super::common::checkpoint_dir(&args.db);
        for job in jobs.iter().filter(|j| j.status == "running") {
            let age = std::fs::metadata(crate::farm::checkpoint::path(&checkpoints, &job.key))
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| std::time::SystemTime::now().duration_since(t).ok());
            writeln!(
                out,
                "  running {} {} seed {} ({}): {} episodes stored; {}",
                job.algorithm,
                job.env,
                job.seed,
                &job.key[..12],
                job.episodes,
                age.map_or("no checkpoint yet".into(), |a| format!(
                    "checkpoint {:.0} s old",
                    a.as_secs_f64()
                ))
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
    let orphans = store.orphan_jobs()?;
    if !orphans.is_empty() {
        writeln!(
            out,
            "{} jobs belong to no sweep (left when a manifest changed; `farm gc --db {}` removes them)",
            orphans.len(),
            args.db.display()
        )?;
    }
    Ok(())
}

/// One row per group of `jobs`: the table behind the paper's Fig. 5.
pub(crate) fn table_rows(sweep: &str, jobs: &[JobRow], dims: &[String]) -> Vec<Value> {
    report::group(jobs, dims)
        .iter()
        .map(|g| {
            let done: Vec<_> = g.jobs.iter().filter_map(|j| j.summary.as_ref()).collect();
            let (mean, std) =
                mean_sample_std(&done.iter().map(|s| s.last100_mean).collect::<Vec<_>>());
            let (var, _) = mean_sample_std(&done.iter().map(|s| s.last100_var).collect::<Vec<_>>());
            let (success, _) =
                mean_sample_std(&done.iter().map(|s| s.success_rate).collect::<Vec<_>>());
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            for (d, v) in dims.iter().zip(&g.values) {
                row.insert(d.clone(), v.clone());
            }
            row.insert("seeds_done".into(), json!(done.len()));
            row.insert("jobs".into(), json!(g.jobs.len()));
            row.insert("last100_mean".into(), json!(mean));
            row.insert("last100_mean_std".into(), json!(std));
            row.insert("last100_var".into(), json!(var));
            row.insert("success_rate".into(), json!(success));
            row.insert(
                "env_steps".into(),
                json!(g.jobs.iter().map(|j| j.env_steps).sum::<i64>()),
            );
            row.insert(
                "eval_steps".into(),
                json!(done.iter().map(|s| s.eval_steps).sum::<u64>()),
            );
            row.insert(
                "wall_seconds".into(),
                // A fold from +0: an empty f64 sum is −0, which printed as "-0.00".
                json!(done.iter().fold(0.0, |total, s| total + s.wall_seconds)),
            );
            Value::Object(row)
        })
        .collect()
}

/// What the bandit did in each group of `jobs` that pulled arms: one row per group
/// (concentration over each run's second half), and one per group and arm.
pub(crate) fn bandit_rows(
    store: &Store,
    sweep: &str,
    jobs: &[JobRow],
    dims: &[String],
    bootstrap: &Bootstrap,
) -> Result<(Vec<Value>, Vec<Value>)> {
    let (mut groups, mut arms) = (Vec::new(), Vec::new());
    for g in report::group(jobs, dims) {
        let mut runs = Vec::new();
        for job in g.jobs.iter().filter(|j| j.summary.is_some()) {
            let pulls = store.bandit_pulls(&job.key)?;
            if !pulls.is_empty() {
                runs.push(RunPulls {
                    clips: pulls.iter().map(|p| p.clip).collect(),
                    rewards: pulls.iter().map(|p| p.reward).collect(),
                });
            }
        }
        let concentrations: Vec<_> = runs
            .iter()
            .filter_map(|r| report::bandit::concentration(&r.clips))
            .collect();
        if concentrations.is_empty() {
            continue;
        }
        let top: Vec<f64> = concentrations.iter().map(|c| c.top_share).collect();
        let entropy: Vec<f64> = concentrations.iter().map(|c| c.entropy_bits).collect();
        let mut row = serde_json::Map::new();
        row.insert("sweep".into(), json!(sweep));
        row.insert("group".into(), json!(g.label));
        row.insert("runs".into(), json!(concentrations.len()));
        row.insert(
            "pulls_per_run".into(),
            json!(runs.iter().map(|r| r.clips.len()).sum::<usize>() as f64 / runs.len() as f64),
        );
        row.insert("top_share".into(), json!(mean_sample_std(&top).0));
        row.insert(
            "top_share_min".into(),
            json!(top.iter().copied().fold(f64::INFINITY, f64::min)),
        );
        row.insert("entropy_bits".into(), json!(mean_sample_std(&entropy).0));
        row.insert(
            "top_clips".into(),
            json!(
                concentrations
                    .iter()
                    .map(|c| c.top_clip.to_string())
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
        );
        groups.push(Value::Object(row));
        for arm in report::bandit::arm_evidence(&runs, bootstrap) {
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            row.insert("group".into(), json!(g.label));
            // As text: the tables print numbers to two decimals, and arms6 has 0.005.
            row.insert("clip".into(), json!(arm.clip.to_string()));
            row.insert("pulls".into(), json!(arm.pulls));
            row.insert("share".into(), json!(arm.share));
            row.insert("share_second_half".into(), json!(arm.share_second_half));
            row.insert("reward".into(), json!(arm.reward.estimate));
            row.insert("reward_low".into(), json!(arm.reward.low));
            row.insert("reward_high".into(), json!(arm.reward.high));
            arms.push(Value::Object(row));
        }
    }
    Ok((groups, arms))
}

/// The diagnostics of each group of `jobs` whose runs stored update records, as rows:
/// PPO-family groups, then SAC groups (their columns differ); values to three
/// significant digits.
pub(crate) fn diagnostics_rows(
    store: &Store,
    sweep: &str,
    jobs: &[JobRow],
    dims: &[String],
) -> Result<(Vec<Value>, Vec<Value>)> {
    use crate::report::diagnostics::{Learner, TAIL, group_diagnostics, significant};
    let (mut ppo, mut sac) = (Vec::new(), Vec::new());
    for g in report::group(jobs, dims) {
        let runs = g
            .jobs
            .iter()
            .filter(|j| j.summary.is_some())
            .map(|j| store.updates(&j.key))
            .collect::<Result<Vec<_>, _>>()?;
        let Some(summary) = group_diagnostics(&runs, TAIL) else {
            continue;
        };
        let mut row = serde_json::Map::new();
        row.insert("sweep".into(), json!(sweep));
        row.insert("group".into(), json!(g.label));
        row.insert("runs".into(), json!(summary.runs));
        row.insert("updates_per_run".into(), json!(summary.records_per_run));
        for (name, value) in &summary.means {
            // NaN has no JSON form: an empty cell.
            let value = significant(*value, 3);
            row.insert(
                (*name).into(),
                if value.is_finite() {
                    json!(value)
                } else {
                    Value::Null
                },
            );
        }
        match summary.learner {
            Learner::Ppo => ppo.push(Value::Object(row)),
            Learner::Sac => sac.push(Value::Object(row)),
        }
    }
    Ok((ppo, sac))
}

/// The diagnostics columns of each learner's table, after sweep, group, runs and
/// updates per run (the counters per record are left out).
const PPO_DIAGNOSTICS: [&str; 10] = [
    "approx_kl",
    "old_approx_kl",
    "clip_fraction",
    "entropy",
    "policy_loss",
    "value_loss",
    "explained_variance",
    "grad_norm",
    "clip",
    "epochs",
];
const SAC_DIAGNOSTICS: [&str; 7] = [
    "qf1_loss",
    "qf2_loss",
    "actor_loss",
    "alpha",
    "alpha_loss",
    "mean_q",
    "mean_log_prob",
];

/// The statistics of one sweep as rows: one per group, then one per ordered pair.
pub(crate) fn statistics_rows(sweep: &str, statistics: &Statistics) -> (Vec<Value>, Vec<Value>) {
    let interval = |row: &mut serde_json::Map<String, Value>, name: &str, i: &Interval| {
        row.insert(name.into(), json!(i.estimate));
        row.insert(format!("{name}_low"), json!(i.low));
        row.insert(format!("{name}_high"), json!(i.high));
    };
    let groups = statistics
        .groups
        .iter()
        .map(|g| {
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            row.insert("group".into(), json!(g.label));
            row.insert("tasks".into(), json!(g.tasks));
            row.insert("runs".into(), json!(g.runs));
            interval(&mut row, "mean", &g.mean);
            interval(&mut row, "median", &g.median);
            interval(&mut row, "iqm", &g.iqm);
            interval(&mut row, "success", &g.success_mean);
            interval(&mut row, "success_iqm", &g.success_iqm);
            row.insert("success_min".into(), json!(g.success_min));
            row.insert("success_drop_max".into(), json!(g.success_drop_max));
            Value::Object(row)
        })
        .collect();
    let pairs = statistics
        .improvements
        .iter()
        .map(|p| {
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            row.insert("x".into(), json!(p.x));
            row.insert("y".into(), json!(p.y));
            row.insert("tasks".into(), json!(p.tasks));
            interval(&mut row, "p_x_greater_y", &p.probability);
            Value::Object(row)
        })
        .collect();
    (groups, pairs)
}

pub fn report(args: &ReportArgs) -> Result<()> {
    if let Some(path) = &args.html {
        super::output::check_output(path, Some(&args.db))?;
    }
    let store = open_existing(&args.db)?;
    let bootstrap = args.bootstrap.bootstrap()?;
    let mut rows: Vec<Value> = Vec::new();
    let mut group_stats: Vec<Value> = Vec::new();
    let mut pair_stats: Vec<Value> = Vec::new();
    let mut bandit_groups: Vec<Value> = Vec::new();
    let mut bandit_arms: Vec<Value> = Vec::new();
    let (mut ppo_diagnostics, mut sac_diagnostics) = (Vec::new(), Vec::new());
    let mut sections = Vec::new();
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs = store.jobs(&sweep)?;
        let dims = dimensions(&jobs, &args.group_by)?;
        let sweep_rows = table_rows(&sweep, &jobs, &dims);
        let statistics = if args.stats || args.html.is_some() {
            report::statistics(&jobs, &dims, &bootstrap)
        } else {
            Statistics::default()
        };
        if args.stats {
            let (groups, pairs) = statistics_rows(&sweep, &statistics);
            group_stats.extend(groups);
            pair_stats.extend(pairs);
        }
        if args.bandit {
            let (groups, arms) = bandit_rows(&store, &sweep, &jobs, &dims, &bootstrap)?;
            bandit_groups.extend(groups);
            bandit_arms.extend(arms);
        }
        if args.diagnostics {
            let (ppo, sac) = diagnostics_rows(&store, &sweep, &jobs, &dims)?;
            ppo_diagnostics.extend(ppo);
            sac_diagnostics.extend(sac);
        }
        if args.html.is_some() {
            let options = FigureOptions {
                group_by: dims.clone(),
                smoothing: args.smoothing,
                bootstrap,
            };
            let (figures, skipped) = plot::sweep_figures(&store, &sweep, &jobs, &options)?;
            sections.push(page::Section {
                manifest: store.manifest(&sweep)?.unwrap_or_default(),
                table_columns: table_columns(&sweep_rows, &args.group_by),
                table: sweep_rows.clone(),
                statistics,
                figures,
                skipped,
                sweep,
            });
        }
        rows.extend(sweep_rows);
    }
    let mut out = std::io::stdout().lock();
    match args.format {
        Format::Json if args.stats || args.bandit || args.diagnostics => {
            let mut object = serde_json::Map::new();
            object.insert("groups".into(), json!(rows));
            if args.stats {
                object.insert("statistics".into(), json!(group_stats));
                object.insert("improvements".into(), json!(pair_stats));
            }
            if args.bandit {
                object.insert("bandit".into(), json!(bandit_groups));
                object.insert("bandit_arms".into(), json!(bandit_arms));
            }
            if args.diagnostics {
                object.insert("diagnostics_ppo".into(), json!(ppo_diagnostics));
                object.insert("diagnostics_sac".into(), json!(sac_diagnostics));
            }
            writeln!(out, "{}", serde_json::to_string_pretty(&object)?)?
        }
        Format::Json => writeln!(out, "{}", serde_json::to_string_pretty(&rows)?)?,
        Format::Csv | Format::Md => {
            let markdown = args.format == Format::Md;
            let columns = table_columns(&rows, &args.group_by);
            let grouping: Vec<String> = columns
                .iter()
                .filter(|c| !TABLE_STATS.contains(&c.as_str()))
                .cloned()
                .collect();
            write_table(&mut out, &rows, &columns, markdown, &grouping)?;
            let mut blocks = Vec::new();
            if args.stats {
                blocks.extend([
                    (
                        format!(
                            "Final score (last-100 mean return) and last-100 success rate per group, {:.0} % stratified bootstrap intervals ({} resamples):",
                            100.0 * bootstrap.confidence,
                            bootstrap.resamples
                        ),
                        &group_stats,
                        [
                            interval_columns(
                                &["sweep", "group", "tasks", "runs"],
                                &["mean", "median", "iqm", "success", "success_iqm"],
                            ),
                            vec!["success_min".into(), "success_drop_max".into()],
                        ]
                        .concat(),
                    ),
                    (
                        "Probability of improvement P(X > Y), averaged over shared tasks:".into(),
                        &pair_stats,
                        interval_columns(&["sweep", "x", "y", "tasks"], &["p_x_greater_y"]),
                    ),
                ]);
            }
            if args.bandit {
                blocks.extend([
                    (
                        "Bandit pulls over the second half of each run: the most pulled arm's share (mean and lowest over runs), the entropy of the pull distribution (bits; uniform over 9 arms is 3.17) and each run's most pulled clip bound:".into(),
                        &bandit_groups,
                        ["sweep", "group", "runs", "pulls_per_run", "top_share", "top_share_min", "entropy_bits", "top_clips"]
                            .map(String::from)
                            .to_vec(),
                    ),
                    (
                        format!(
                            "Per arm, pooled over the group's runs: share of all pulls and of the second halves', and the mean reward paid with a {:.0} % bootstrap interval over pulls:",
                            100.0 * bootstrap.confidence
                        ),
                        &bandit_arms,
                        interval_columns(
                            &["sweep", "group", "clip", "pulls", "share", "share_second_half"],
                            &["reward"],
                        ),
                    ),
                ]);
            }
            let mut diagnostics_columns = Vec::new();
            if args.diagnostics {
                let leading = ["sweep", "group", "runs", "updates_per_run"];
                for (learner, rows, names) in [
                    ("PPO and APPO", &ppo_diagnostics, &PPO_DIAGNOSTICS[..]),
                    ("SAC", &sac_diagnostics, &SAC_DIAGNOSTICS[..]),
                ] {
                    if rows.is_empty() {
                        continue;
                    }
                    let columns: Vec<String> =
                        leading.iter().chain(names).map(|c| c.to_string()).collect();
                    diagnostics_columns.extend(names.iter().map(|c| c.to_string()));
                    blocks.push((
                        format!(
                            "{learner} diagnostics: each run's mean over its last {:.0} % of updates, averaged over the group's runs (docs/STORE.md, `updates`):",
                            100.0 * crate::report::diagnostics::TAIL
                        ),
                        rows,
                        columns,
                    ));
                }
                if ppo_diagnostics.is_empty() && sac_diagnostics.is_empty() {
                    writeln!(
                        out,
                        "\nNo update diagnostics: the store's jobs were finished by a farm that did not record them (schema < 7)."
                    )?;
                }
            }
            // Markdown captions each table; CSV separates the blocks by a blank line.
            for (caption, rows, columns) in blocks {
                if markdown {
                    writeln!(out, "\n{caption}\n")?;
                } else {
                    writeln!(out)?;
                }
                write_table(&mut out, rows, &columns, markdown, &diagnostics_columns)?;
            }
        }
    }
    if let Some(path) = &args.html {
        super::output::write_output(path, page::render(&sections).as_bytes(), Some(&args.db))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

const TABLE_STATS: [&str; 9] = [
    "seeds_done",
    "jobs",
    "last100_mean",
    "last100_mean_std",
    "last100_var",
    "success_rate",
    "env_steps",
    "eval_steps",
    "wall_seconds",
];

/// sweep, then the grouping dimensions in the order asked, then the statistics.
pub(crate) fn table_columns(rows: &[Value], group_by: &Option<Vec<String>>) -> Vec<String> {
    let mut columns: Vec<String> = vec!["sweep".into()];
    for row in rows {
        for key in row.as_object().expect("rows are objects").keys() {
            if key != "sweep" && !TABLE_STATS.contains(&key.as_str()) && !columns.contains(key) {
                columns.push(key.clone());
            }
        }
    }
    if let Some(dims) = group_by {
        columns[1..].sort_by_key(|c| dims.iter().position(|d| d == c).unwrap_or(usize::MAX));
    }
    columns.extend(TABLE_STATS.iter().map(|s| s.to_string()));
    columns
}

/// `leading` columns, then each interval statistic with its low and high end.
pub(crate) fn interval_columns(leading: &[&str], intervals: &[&str]) -> Vec<String> {
    let mut columns: Vec<String> = leading.iter().map(|c| c.to_string()).collect();
    for name in intervals {
        columns.extend([
            name.to_string(),
            format!("{name}_low"),
            format!("{name}_high"),
        ]);
    }
    columns
}

/// `rows` as a Markdown or CSV table of `columns`; numbers to two decimals, except in the
/// `as_written` columns (grouping values: a clip bound of 0.005 is not 0.01).
pub(crate) fn write_table(
    out: &mut impl Write,
    rows: &[Value],
    columns: &[String],
    markdown: bool,
    as_written: &[String],
) -> std::io::Result<()> {
    if columns.is_empty() {
        return Ok(());
    }
    if !markdown {
        // A real CSV writer: grid values such as [16, 16] hold commas and must be quoted.
        let mut csv = csv::Writer::from_writer(out);
        csv.write_record(columns)?;
        for row in rows {
            csv.write_record(columns.iter().map(|c| match &row[c] {
                Value::String(text) => text.clone(),
                Value::Null => String::new(),
                other => other.to_string(),
            }))?;
        }
        return csv.flush();
    }
    writeln!(out, "| {} |", columns.join(" | "))?;
    writeln!(
        out,
        "|{}|",
        columns.iter().map(|_| "---").collect::<Vec<_>>().join("|")
    )?;
    for row in rows {
        let cells: Vec<String> = columns
            .iter()
            .map(|c| {
                if as_written.contains(c) {
                    report::value_text(&row[c])
                } else {
                    report::cell_text(&row[c])
                }
            })
            .collect();
        writeln!(out, "| {} |", cells.join(" | "))?;
    }
    Ok(())
}
