//! `farm compare`: paired comparisons between a sweep's groups, in windows of training
//! episodes and on held-out layouts, with permutation p-values and Holm's correction.

use super::UsageError;
use super::common::{BootstrapArgs, chosen_sweeps, dimensions, open_existing};
use super::eval_cmd::{held_out_evaluation, stored_job_in};
use super::report_cmd::{Format, interval_columns, write_table};
use crate::env::{EnvConfig, Outcome};
use crate::farm::store::JobRow;
use crate::report::compare::{self, Comparison, GroupScores, RunScore, Window, WindowScore};
use crate::report::{self, stats::Interval};
use anyhow::{Result, bail};
use clap::Args;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The SQLite store.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// The sweep (default: every sweep in the store).
    #[arg(long)]
    sweep: Option<String>,
    /// Group by these, comma-separated (as `farm report --group-by`); every other
    /// non-seed axis is a task, and runs pair by task and seed.
    #[arg(long, value_delimiter = ',')]
    group_by: Option<Vec<String>>,
    /// Compare every group with this one only (a label as `farm report --stats` prints
    /// it), instead of every pair of groups: a smaller family, a milder correction.
    #[arg(long, value_name = "LABEL")]
    baseline: Option<String>,
    /// Which episodes score a run: `A-B` (0-based, inclusive), `last100`, or
    /// `held-out:OFFSET` (the evaluations `farm eval --held-out OFFSET --store` stored);
    /// give it again for more windows (default: last100). Every window's comparisons join
    /// one family.
    #[arg(long = "window", value_name = "A-B|last100|held-out:OFFSET")]
    windows: Vec<String>,
    /// Also compare on held-out layouts: each final policy evaluated on layouts drawn from
    /// seed S + the run's seed, which no run of a sweep whose seeds are all below S
    /// trained on (paired runs share them).
    #[arg(long, value_name = "S")]
    held_out: Option<u64>,
    /// Episodes of each held-out evaluation.
    #[arg(long, default_value_t = 100)]
    held_out_episodes: usize,
    /// Also compare the variance of the runs' returns in each window (the paper's
    /// "lowest variance", C4): more columns, and a Holm family of its own.
    #[arg(long)]
    variance: bool,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Md)]
    format: Format,
    #[command(flatten)]
    bootstrap: BootstrapArgs,
}

/// The score of each finished job of `jobs` in `window`, in job order (`None`: no
/// episode of the job falls in the window).
fn window_scores(
    store: &crate::farm::store::Store,
    jobs: &[&JobRow],
    window: Window,
) -> Result<Vec<Option<WindowScore>>> {
    jobs.iter()
        .map(|job| {
            if let Window::HeldOut { offset } = window {
                return held_out_score(store, job, offset);
            }
            let episodes = store.episodes(&job.key)?;
            let returns: Vec<f64> = episodes.iter().map(|e| e.episode_return).collect();
            let successes: Vec<bool> = episodes
                .iter()
                .map(|e| e.outcome == Outcome::Goal)
                .collect();
            Ok(window.score(&returns, &successes))
        })
        .collect()
}

/// A job's stored held-out evaluation on layouts from its seed + `offset`, scored.
fn held_out_score(
    store: &crate::farm::store::Store,
    job: &JobRow,
    offset: u64,
) -> Result<Option<WindowScore>> {
    let layout_seed = job.seed as u64 + offset;
    let episodes = store.held_out_evaluation(&job.key, layout_seed)?;
    if episodes.is_empty() {
        bail!(UsageError(format!(
            "job {} has no stored held-out evaluation on layout seed {layout_seed} (its seed + {offset}): `farm eval --db STORE --sweep SWEEP --held-out {offset} --store` evaluates and stores them",
            job.key
        )));
    }
    let returns: Vec<f64> = episodes.iter().map(|e| e.episode_return).collect();
    Ok(WindowScore::of(
        &returns,
        episodes.iter().map(|e| e.outcome == Outcome::Goal),
    ))
}

/// A sweep's groups by `group_by` (or the default dimensions), and the dimensions that
/// are tasks (every other non-seed one): runs pair by task and seed.
pub(crate) fn groups_and_tasks<'a>(
    jobs: &'a [JobRow],
    group_by: &Option<Vec<String>>,
) -> Result<(Vec<report::Group<'a>>, Vec<String>)> {
    let dims = dimensions(jobs, group_by)?;
    let task_dimensions: Vec<String> = report::default_dimensions(jobs)
        .into_iter()
        .filter(|d| !dims.contains(d))
        .collect();
    Ok((report::group(jobs, &dims), task_dimensions))
}

/// Each group's finished jobs.
fn finished<'a>(groups: &[report::Group<'a>]) -> Vec<Vec<&'a JobRow>> {
    groups
        .iter()
        .map(|g| {
            g.jobs
                .iter()
                .copied()
                .filter(|j| j.summary.is_some())
                .collect()
        })
        .collect()
}

/// A job's task: its values of the task dimensions, as text.
fn task_of(task_dimensions: &[String], job: &JobRow) -> String {
    let task: Vec<Value> = task_dimensions
        .iter()
        .map(|d| report::dimension(job, d))
        .collect();
    serde_json::to_string(&task).expect("serialises")
}

/// Per group, its finished runs' scores in `window`.
pub(crate) fn window_group_scores(
    store: &crate::farm::store::Store,
    groups: &[report::Group<'_>],
    task_dimensions: &[String],
    window: Window,
) -> Result<Vec<GroupScores>> {
    let mut per_group = Vec::new();
    for (g, jobs) in groups.iter().zip(finished(groups)) {
        let scores = window_scores(store, &jobs, window)?;
        per_group.push(GroupScores {
            label: g.label.clone(),
            runs: jobs
                .iter()
                .zip(scores)
                .filter_map(|(job, score)| {
                    Some(RunScore {
                        task: task_of(task_dimensions, job),
                        seed: job.seed,
                        score: score?,
                    })
                })
                .collect(),
        });
    }
    Ok(per_group)
}

pub fn run(args: &CompareArgs) -> Result<()> {
    let bootstrap = args.bootstrap.bootstrap()?;
    let mut windows: Vec<Window> = args
        .windows
        .iter()
        .map(|w| Window::parse(w).map_err(UsageError))
        .collect::<Result<_, _>>()?;
    if windows.is_empty() {
        windows.push(Window::Last100);
    }
    if args.held_out.is_some() && args.held_out_episodes == 0 {
        bail!(UsageError("--held-out-episodes must be at least 1".into()));
    }
    let store = open_existing(&args.db)?;
    let mut family: Vec<(String, Comparison)> = Vec::new();
    let mut levels: Vec<(String, compare::Level)> = Vec::new();
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs = store.jobs(&sweep)?;
        let (groups, task_dimensions) = groups_and_tasks(&jobs, &args.group_by)?;
        if let Some(baseline) = &args.baseline
            && !groups.iter().any(|g| &g.label == baseline)
        {
            bail!(UsageError(format!(
                "--baseline {baseline}: no such group in sweep {sweep}; its groups are: {}",
                groups
                    .iter()
                    .map(|g| g.label.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let done = finished(&groups);
        let task_of = |job: &JobRow| task_of(&task_dimensions, job);
        // Per window (and held-out), per group: the runs' scores.
        let mut scored: Vec<(String, Vec<GroupScores>)> = Vec::new();
        for window in &windows {
            scored.push((
                window.name(),
                window_group_scores(&store, &groups, &task_dimensions, *window)?,
            ));
        }
        if let Some(offset) = args.held_out {
            let highest = jobs.iter().map(|j| j.seed).max().unwrap_or(0);
            if offset as i64 <= highest {
                bail!(UsageError(format!(
                    "--held-out {offset}: sweep {sweep} trains on seeds up to {highest}, so layout seeds from {offset} on may be ones it trained on; give a number above {highest}"
                )));
            }
            let mut per_group = Vec::new();
            for (g, jobs) in groups.iter().zip(&done) {
                let policies = jobs
                    .iter()
                    .map(|job| stored_job_in(&store, &args.db, &job.key))
                    .collect::<Result<Vec<_>>>()?;
                if let Some((key, config, _)) = policies
                    .iter()
                    .find(|(_, c, _)| !matches!(c.env, EnvConfig::Auv(_)))
                {
                    bail!(UsageError(format!(
                        "--held-out: job {key} trained on {}, which has no layouts",
                        config.env.kind().as_str()
                    )));
                }
                let runs = policies
                    .par_iter()
                    .zip(jobs.par_iter())
                    .map(|((_, config, policy), job)| {
                        let again =
                            held_out_evaluation(config, policy, offset, args.held_out_episodes)?;
                        Ok(RunScore {
                            task: task_of(job),
                            seed: job.seed,
                            score: WindowScore::of(
                                &again.returns,
                                again.outcomes.iter().map(|&o| o == Outcome::Goal),
                            )
                            .expect("at least one held-out episode"),
                        })
                    })
                    .collect::<Result<Vec<_>, crate::config::ConfigError>>()?;
                per_group.push(GroupScores {
                    label: g.label.clone(),
                    runs,
                });
            }
            scored.push(("held-out".into(), per_group));
        }
        for (window, per_group) in &scored {
            levels.extend(
                per_group
                    .iter()
                    .filter_map(|g| compare::level(window, g, &bootstrap))
                    .map(|l| (sweep.clone(), l)),
            );
            for (i, x) in per_group.iter().enumerate() {
                for y in &per_group[i + 1..] {
                    let (x, y) = match &args.baseline {
                        Some(b) if &y.label == b => (x, y),
                        Some(b) if &x.label == b => (y, x),
                        Some(_) => continue,
                        None => (x, y),
                    };
                    if let Some(c) = compare::compare(window, x, y, &bootstrap) {
                        family.push((sweep.clone(), c));
                    }
                }
            }
        }
    }
    let mut comparisons: Vec<Comparison> = family.iter().map(|(_, c)| c.clone()).collect();
    compare::adjust(&mut comparisons);
    let json_output = args.format == Format::Json;
    let p_cell = |p: f64| {
        if json_output || p.is_nan() {
            json!(p)
        } else {
            json!(format!("{p:.4}"))
        }
    };
    let interval = |row: &mut serde_json::Map<String, Value>, name: &str, i: &Interval| {
        row.insert(name.into(), json!(i.estimate));
        row.insert(format!("{name}_low"), json!(i.low));
        row.insert(format!("{name}_high"), json!(i.high));
    };
    let level_rows: Vec<Value> = levels
        .iter()
        .map(|(sweep, l)| {
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            row.insert("window".into(), json!(l.window));
            row.insert("group".into(), json!(l.label));
            row.insert("runs".into(), json!(l.runs));
            interval(&mut row, "mean_return", &l.mean_return);
            interval(&mut row, "success", &l.success);
            if args.variance {
                interval(&mut row, "variance", &l.variance);
            }
            Value::Object(row)
        })
        .collect();
    let rows: Vec<Value> = family
        .iter()
        .zip(&comparisons)
        .map(|((sweep, _), c)| {
            let mut row = serde_json::Map::new();
            row.insert("sweep".into(), json!(sweep));
            row.insert("window".into(), json!(c.window));
            row.insert("x".into(), json!(c.x));
            row.insert("y".into(), json!(c.y));
            row.insert("pairs".into(), json!(c.pairs));
            row.insert("x_wins".into(), json!(c.x_wins));
            interval(&mut row, "return_diff", &c.return_difference);
            row.insert("p".into(), p_cell(c.return_p.p));
            row.insert("p_holm".into(), p_cell(c.return_p_holm));
            row.insert("p_unpaired".into(), p_cell(c.return_p_unpaired.p));
            row.insert(
                "p_exact".into(),
                json!(c.return_p.exact && c.return_p_unpaired.exact),
            );
            interval(&mut row, "success_diff", &c.success_difference);
            row.insert("success_p".into(), p_cell(c.success_p.p));
            row.insert("success_p_holm".into(), p_cell(c.success_p_holm));
            if args.variance {
                interval(&mut row, "variance_diff", &c.variance_difference);
                row.insert("variance_p".into(), p_cell(c.variance_p.p));
                row.insert("variance_p_holm".into(), p_cell(c.variance_p_holm));
                row.insert(
                    "variance_p_unpaired".into(),
                    p_cell(c.variance_p_unpaired.p),
                );
            }
            Value::Object(row)
        })
        .collect();
    let mut out = std::io::stdout().lock();
    if json_output {
        let object = json!({"levels": level_rows, "comparisons": rows});
        writeln!(out, "{}", serde_json::to_string_pretty(&object)?)?;
        return Ok(());
    }
    let markdown = args.format == Format::Md;
    let measured = if args.variance {
        "mean return, success rate and return variance"
    } else {
        "mean return and success rate"
    };
    if markdown {
        writeln!(
            out,
            "Per window and group: the runs' {measured}, with {:.0} % stratified bootstrap intervals:\n",
            100.0 * bootstrap.confidence
        )?;
    }
    let measures: &[&str] = if args.variance {
        &["mean_return", "success", "variance"]
    } else {
        &["mean_return", "success"]
    };
    let level_columns = interval_columns(&["sweep", "window", "group", "runs"], measures);
    let level_text: Vec<String> = ["window", "group", "runs"].map(String::from).to_vec();
    write_table(&mut out, &level_rows, &level_columns, markdown, &level_text)?;
    writeln!(out)?;
    if markdown {
        writeln!(
            out,
            "X − Y paired by task and seed: mean difference of the window's {measured} with {:.0} % stratified bootstrap intervals ({} resamples); two-sided permutation p-values, paired (sign flips) and unpaired, exact unless p_exact is false; Holm's correction across all {} comparisons below.\n",
            100.0 * bootstrap.confidence,
            bootstrap.resamples,
            rows.len()
        )?;
    }
    let mut columns = interval_columns(
        &["sweep", "window", "x", "y", "pairs", "x_wins"],
        &["return_diff"],
    );
    columns.extend(["p", "p_holm", "p_unpaired", "p_exact"].map(String::from));
    columns.extend(interval_columns(&[], &["success_diff"]));
    columns.extend(["success_p", "success_p_holm"].map(String::from));
    if args.variance {
        columns.extend(interval_columns(&[], &["variance_diff"]));
        columns.extend(["variance_p", "variance_p_holm", "variance_p_unpaired"].map(String::from));
    }
    let as_written: Vec<String> = [
        "window",
        "x",
        "y",
        "pairs",
        "x_wins",
        "p",
        "p_holm",
        "p_unpaired",
        "p_exact",
        "success_p",
        "success_p_holm",
        "variance_p",
        "variance_p_holm",
        "variance_p_unpaired",
    ]
    .map(String::from)
    .to_vec();
    write_table(&mut out, &rows, &columns, markdown, &as_written)?;
    Ok(())
}
