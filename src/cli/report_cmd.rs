//! `farm status` and `farm report`: what ran, and the table behind the paper's Fig. 5.

use super::common::{BootstrapArgs, chosen_sweeps, dimensions, open_existing};
use crate::farm::runner::RunOptions;
use crate::farm::store::JobRow;
use crate::page;
use crate::plot::{self, FigureOptions};
use crate::report::tables::{
    self, BanditArmRow, BanditRow, DiagnosticsRow, GroupRow, GroupStats, ImprovementRow,
    StatisticsRow,
};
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
    /// For a search sweep: its rungs, every trial (its values, the budget it got, where it
    /// stopped, its score), the winner, and the compute spent against the full grid of
    /// the same trials. JSON: an array, one object per search, with whole keys.
    #[arg(long)]
    search: bool,
    #[command(flatten)]
    bootstrap: BootstrapArgs,
    /// Also write one self-contained HTML page (manifest, tables, statistics, figures).
    #[arg(long, value_name = "PATH")]
    html: Option<PathBuf>,
    /// The HTML page also shows the paper's Fig. 3 layout of these sweeps (one panel each,
    /// in order), in the first one's section.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "SWEEP,SWEEP,…",
        requires = "html"
    )]
    fig3_panels: Option<Vec<String>>,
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
        let search = super::search_view::view(&store, &sweep)?;
        // A search's trials stopped early are pending in the store but will not run.
        let stopped = search
            .as_ref()
            .map(|s| s.stopped_early())
            .unwrap_or_default();
        let waits = |j: &&JobRow| j.status == "pending" && !stopped.contains(&j.key);
        let count = |s: &str| jobs.iter().filter(|j| j.status == s).count();
        let pending = jobs.iter().filter(waits).count();
        let steps: i64 = jobs.iter().map(|j| j.env_steps).sum();
        writeln!(
            out,
            "{sweep}: {} jobs — {} done, {} running, {pending} pending, {}{} failed; {} env steps stored",
            jobs.len(),
            count("done"),
            count("running"),
            search.as_ref().map_or(String::new(), |s| format!(
                "{} {}, ",
                count("pending") - pending,
                s.stopped_name()
            )),
            count("failed"),
            steps
        )?;
        // Throughput of the finished jobs, and the time the rest will take.
        let finished: Vec<&JobRow> = jobs.iter().filter(|j| j.summary.is_some()).collect();
        if !finished.is_empty() {
            fn timed<'a>(j: &&'a JobRow) -> crate::report::TimedJob<'a> {
                crate::report::TimedJob {
                    algorithm: j.algorithm.as_str(),
                    variant: j.variant.as_deref(),
                    env_steps: j.env_steps as f64,
                    wall_seconds: j.summary.as_ref().map_or(0.0, |m| m.wall_seconds),
                }
            }
            // Per worker, from the finished jobs' own wall times: a span of start and
            // finish times would count the days between a shared or merged job and
            // this run's.
            let finished_steps: f64 = finished.iter().map(|j| j.env_steps as f64).sum();
            let finished_wall: f64 = finished.iter().map(|j| timed(j).wall_seconds).sum();
            let per_job = finished_wall / finished.len() as f64;
            let unfinished: Vec<&JobRow> = jobs
                .iter()
                .filter(|j| waits(j) || j.status == "running")
                .collect();
            let left = unfinished.len();
            let finished_timed: Vec<_> = finished.iter().map(timed).collect();
            let estimate =
                crate::report::worker_time_left(&finished_timed, unfinished.iter().map(timed));
            let unestimated: Vec<String> = estimate
                .unestimated
                .iter()
                .map(|(algorithm, n)| format!("{n} {algorithm}"))
                .collect();
            // Wall time if the workers running now go on: a job whose owner has not
            // been heard from within the runner's staleness limit has none.
            let stale_before = now - RunOptions::default().stale_after.as_secs_f64();
            let workers = jobs
                .iter()
                .filter(|j| j.status == "running" && j.heartbeat.is_some_and(|h| h >= stale_before))
                .count();
            let wall = match workers {
                _ if left == 0 => "nothing to wait for".to_string(),
                _ if !unestimated.is_empty() => "wall time: unknown".to_string(),
                0 => "no wall time: no job is running".to_string(),
                n => format!(
                    "≈ {:.0} s of wall time with the {n} job{} running now",
                    estimate.seconds / n as f64,
                    if n == 1 { "" } else { "s" }
                ),
            };
            const TIMED_BY: &str =
                "each at its variant's mean, or its algorithm's, less what it has run";
            let worker = if unestimated.is_empty() {
                format!("≈ {:.0} s of worker time ({TIMED_BY})", estimate.seconds)
            } else {
                let timed_jobs = left - estimate.unestimated.values().sum::<usize>();
                format!(
                    "≈ {:.0} s of worker time for {timed_jobs} of them ({TIMED_BY}) and unknown \
                     for {}, of algorithms none of whose jobs has finished yet",
                    estimate.seconds,
                    unestimated.join(", ")
                )
            };
            writeln!(
                out,
                "  throughput {:.0} env steps/s per worker (the finished jobs' steps over their wall time); {per_job:.1} s per job; {left} left {worker}, {wall}",
                finished_steps / finished_wall.max(1e-9)
            )?;
        }
        if let Some(search) = &search {
            search.status_lines(&search.stored_units(&jobs), &mut out)?;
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
        for job in jobs
            .iter()
            .filter(|j| j.status == "pending" && j.error.is_some())
        {
            writeln!(
                out,
                "  pending {} {} seed {} ({}), left by a run: {}",
                job.algorithm,
                job.env,
                job.seed,
                &job.key[..12],
                job.error.as_deref().unwrap_or_default()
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

/// `farm report --search`: every chosen sweep that is a search, or an error naming the
/// sweeps when none is.
fn search_report(store: &crate::farm::store::Store, args: &ReportArgs) -> Result<()> {
    let mut out = std::io::stdout().lock();
    let mut any = false;
    let mut objects = Vec::new();
    for sweep in chosen_sweeps(store, &args.db, &args.sweep)? {
        if let Some(search) = super::search_view::view(store, &sweep)? {
            if args.format == Format::Json {
                objects.push(search.report_json(&sweep));
            } else {
                if any {
                    writeln!(out)?;
                }
                search.report(&sweep, &mut out, args.format == Format::Md)?;
            }
            any = true;
        }
    }
    if args.format == Format::Json && any {
        writeln!(out, "{}", serde_json::to_string_pretty(&objects)?)?;
    }
    if !any {
        anyhow::bail!(super::UsageError(format!(
            "no search sweep in {}{}: --search reports manifests with a `search` section",
            args.db.display(),
            args.sweep
                .as_deref()
                .map(|s| format!(" named {s}"))
                .unwrap_or_default()
        )));
    }
    Ok(())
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

pub fn report(args: &ReportArgs) -> Result<()> {
    if let Some(path) = &args.html {
        super::output::check_output(path, Some(&args.db))?;
    }
    let store = open_existing(&args.db)?;
    if args.search {
        return search_report(&store, args);
    }
    let bootstrap = args.bootstrap.bootstrap()?;
    let mut rows: Vec<GroupRow> = Vec::new();
    let mut group_stats: Vec<StatisticsRow> = Vec::new();
    let mut pair_stats: Vec<ImprovementRow> = Vec::new();
    let mut bandit_groups: Vec<BanditRow> = Vec::new();
    let mut bandit_arms: Vec<BanditArmRow> = Vec::new();
    let (mut ppo_diagnostics, mut sac_diagnostics) = (Vec::new(), Vec::new());
    let mut sections = Vec::new();
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs = store.jobs(&sweep)?;
        let dims = dimensions(&jobs, &args.group_by)?;
        let sweep_rows = tables::group_rows(&sweep, &jobs, &dims);
        let statistics = if args.stats || args.html.is_some() {
            report::statistics(&jobs, &dims, &bootstrap)
        } else {
            Statistics::default()
        };
        if args.stats {
            let (groups, pairs) = tables::statistics_rows(&sweep, &statistics);
            group_stats.extend(groups);
            pair_stats.extend(pairs);
        }
        if args.bandit {
            let (groups, arms) = tables::bandit_rows(&store, &sweep, &jobs, &dims, &bootstrap)?;
            bandit_groups.extend(groups);
            bandit_arms.extend(arms);
        }
        if args.diagnostics {
            let (ppo, sac) = tables::diagnostics_rows(&store, &sweep, &jobs, &dims)?;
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
                table: tables::objects(&sweep_rows),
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
        Format::Json => writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&tables::objects(&rows))?
        )?,
        Format::Csv | Format::Md => {
            let markdown = args.format == Format::Md;
            let columns = table_columns(&rows, &args.group_by);
            let stats = tables::header::<GroupStats>();
            let grouping: Vec<String> = columns
                .iter()
                .filter(|c| !stats.contains(c))
                .cloned()
                .collect();
            write_table(
                &mut out,
                &tables::objects(&rows),
                &columns,
                markdown,
                &grouping,
            )?;
            let mut blocks = Vec::new();
            if args.stats {
                blocks.extend([
                    (
                        format!(
                            "Final score (last-100 mean return) and last-100 success rate per group, {:.0} % stratified bootstrap intervals ({} resamples):",
                            100.0 * bootstrap.confidence,
                            bootstrap.resamples
                        ),
                        tables::objects(&group_stats),
                        tables::header::<StatisticsRow>(),
                    ),
                    (
                        "Probability of improvement P(X > Y), averaged over shared tasks:".into(),
                        tables::objects(&pair_stats),
                        tables::header::<ImprovementRow>(),
                    ),
                ]);
            }
            if args.bandit {
                blocks.extend([
                    (
                        "Bandit pulls over the second half of each run: the most pulled arm's share (mean and lowest over runs), the entropy of the pull distribution (bits; uniform over 9 arms is 3.17) and each run's most pulled clip bound:".into(),
                        tables::objects(&bandit_groups),
                        tables::header::<BanditRow>(),
                    ),
                    (
                        format!(
                            "Per arm, pooled over the group's runs: share of all pulls and of the second halves', and the mean reward paid with a {:.0} % bootstrap interval over pulls:",
                            100.0 * bootstrap.confidence
                        ),
                        tables::objects(&bandit_arms),
                        tables::header::<BanditArmRow>(),
                    ),
                ]);
            }
            let mut diagnostics_columns = Vec::new();
            if args.diagnostics {
                let leading = tables::header::<DiagnosticsRow>();
                for (learner, rows, names) in [
                    ("PPO and APPO", &ppo_diagnostics, &PPO_DIAGNOSTICS[..]),
                    ("SAC", &sac_diagnostics, &SAC_DIAGNOSTICS[..]),
                ] {
                    if rows.is_empty() {
                        continue;
                    }
                    let columns: Vec<String> = leading
                        .iter()
                        .cloned()
                        .chain(names.iter().map(|c| c.to_string()))
                        .collect();
                    diagnostics_columns.extend(names.iter().map(|c| c.to_string()));
                    blocks.push((
                        format!(
                            "{learner} diagnostics: each run's mean over its last {:.0} % of updates, averaged over the group's runs (docs/STORE.md, `updates`):",
                            100.0 * crate::report::diagnostics::TAIL
                        ),
                        tables::objects(rows),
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
                write_table(&mut out, &rows, &columns, markdown, &diagnostics_columns)?;
            }
        }
    }
    if let Some(path) = &args.html {
        if let Some(sweeps) = &args.fig3_panels {
            let figure =
                super::plot_cmd::fig3_panels(&store, &args.db, sweeps, args.smoothing, bootstrap)?;
            // In the first panel's section, before that sweep's own figures.
            if let Some(section) = sections.iter_mut().find(|s| s.sweep == sweeps[0]) {
                section.figures.insert(0, figure);
            } else {
                anyhow::bail!(super::UsageError(format!(
                    "--fig3-panels: the page has no section for {}; add `--sweep {}` or drop --sweep",
                    sweeps[0], sweeps[0]
                )));
            }
        }
        super::output::write_output(path, page::render(&sections).as_bytes(), Some(&args.db))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

/// sweep, then the grouping dimensions in the order asked, then the statistics.
pub(crate) fn table_columns(rows: &[GroupRow], group_by: &Option<Vec<String>>) -> Vec<String> {
    let mut columns: Vec<String> = vec!["sweep".into()];
    for row in rows {
        for key in row.dims.keys() {
            if !columns.contains(key) {
                columns.push(key.clone());
            }
        }
    }
    if let Some(dims) = group_by {
        columns[1..].sort_by_key(|c| dims.iter().position(|d| d == c).unwrap_or(usize::MAX));
    }
    columns.extend(tables::header::<GroupStats>());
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
