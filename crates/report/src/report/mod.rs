//! What a sweep's results say: jobs grouped for comparison and statistics across seeds
//! (the HTML page that shows them with the figures is [`crate::page`], a layer above).
//!
//! Everything here reads the store and never writes it.

pub mod bandit;
pub mod compare;
pub mod diagnostics;
pub mod stats;
pub mod tables;
pub mod verdicts;

use crate::farm::store::JobRow;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// Jobs that differ only in their seed (and whatever else is not grouped on).
#[derive(Debug, Clone)]
pub struct Group<'a> {
    /// The value of each grouping dimension.
    pub values: Vec<Value>,
    /// A short name for legends: the values that vary between the groups.
    pub label: String,
    /// Members in manifest order.
    pub jobs: Vec<&'a JobRow>,
}

/// The value of grouping dimension `name` for `job`: a store column (`variant`,
/// `algorithm`, `env`, `difficulty`, `arms`, `seed`) or a grid axis path.
pub fn dimension(job: &JobRow, name: &str) -> Value {
    match name {
        "variant" => json!(job.variant.as_deref().unwrap_or("-")),
        "algorithm" => json!(job.algorithm),
        "env" => json!(job.env),
        "difficulty" => json!(job.difficulty),
        "arms" => json!(job.arms),
        "seed" => json!(job.seed),
        // A job outside the grid that sets an axis (a variant's base, another variant's
        // grid) still has a value for it where the store keeps it in a column.
        axis => job.axes.get(axis).cloned().unwrap_or_else(|| match axis {
            "env.difficulty" => json!(job.difficulty),
            "appo.arms" => json!(job.arms),
            _ => Value::Null,
        }),
    }
}

/// The names [`dimension`] knows for `jobs`: the job columns and every grid axis.
pub fn known_dimensions(jobs: &[JobRow]) -> Vec<String> {
    let mut names: Vec<String> = ["variant", "algorithm", "env", "difficulty", "arms", "seed"]
        .into_iter()
        .chain(["env.difficulty", "appo.arms"])
        .map(String::from)
        .collect();
    let mut axes: Vec<String> = jobs.iter().flat_map(|j| j.axes.keys().cloned()).collect();
    axes.sort();
    axes.dedup();
    for axis in axes {
        if !names.contains(&axis) {
            names.push(axis);
        }
    }
    names
}

/// The default grouping: the variant, the algorithm and every grid axis except `seed`.
pub fn default_dimensions(jobs: &[JobRow]) -> Vec<String> {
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

/// `jobs` grouped by `dims`, groups in the manifest order of their first job.
pub fn group<'a>(jobs: &'a [JobRow], dims: &[String]) -> Vec<Group<'a>> {
    let mut groups: BTreeMap<String, Group<'a>> = BTreeMap::new();
    for job in jobs {
        let values: Vec<Value> = dims.iter().map(|d| dimension(job, d)).collect();
        let key = serde_json::to_string(&values).expect("serialises");
        groups
            .entry(key)
            .or_insert_with(|| Group {
                values,
                label: String::new(),
                jobs: Vec::new(),
            })
            .jobs
            .push(job);
    }
    let mut ordered: Vec<Group<'a>> = groups.into_values().collect();
    ordered.sort_by_key(|g| jobs.iter().position(|j| j.key == g.jobs[0].key));
    // Label each group by the dimensions that tell the groups apart, skipping any that
    // splits them no further (a variant named after its algorithm): the variant name
    // comes last, so the grid's own words win.
    let mut candidates: Vec<usize> = (0..dims.len()).filter(|&d| dims[d] != "variant").collect();
    candidates.extend((0..dims.len()).filter(|&d| dims[d] == "variant"));
    let mut varying: Vec<usize> = Vec::new();
    let distinct = |chosen: &[usize]| {
        let mut labels: Vec<Vec<&Value>> = ordered
            .iter()
            .map(|g| chosen.iter().map(|&d| &g.values[d]).collect())
            .collect();
        labels.sort_by_key(|l| serde_json::to_string(l).expect("serialises"));
        labels.dedup();
        labels.len()
    };
    for d in candidates {
        let mut with = varying.clone();
        with.push(d);
        if distinct(&with) > distinct(&varying) {
            varying = with;
        }
    }
    varying.sort_unstable();
    // The algorithm first, then the variant, then the grid's axes.
    varying.sort_by_key(|&d| match dims[d].as_str() {
        "algorithm" => 0,
        "variant" => 1,
        _ => 2,
    });
    let readable: Vec<String> = ordered
        .iter()
        .map(|g| readable_label(dims, &varying, g))
        .collect();
    let mut unique = readable.clone();
    unique.sort();
    unique.dedup();
    let use_readable = unique.len() == readable.len();
    for (g, readable) in ordered.iter_mut().zip(readable) {
        g.label = if use_readable {
            readable
        } else {
            // Two groups a reader's words cannot tell apart: the raw values can.
            let parts: Vec<String> = varying.iter().map(|&d| value_text(&g.values[d])).collect();
            parts.join(" · ")
        };
    }
    ordered
}

/// A group's label in a reader's words, from the dimensions in `varying` ("APPO, 9
/// arms", "PPO, ε = 0.2", "APPO as written", "SAC"); "all jobs" when nothing varies.
fn readable_label(dims: &[String], varying: &[usize], g: &Group<'_>) -> String {
    let algorithm = g.jobs[0].algorithm.as_str();
    let mut parts: Vec<String> = Vec::new();
    let mut named_by_variant = false;
    for &d in varying {
        let value = &g.values[d];
        if value.is_null() {
            continue;
        }
        let text = value_text(value);
        let part = match dims[d].as_str() {
            "algorithm" => text.to_uppercase(),
            "variant" => {
                if let Some(label) = &g.jobs[0].variant_label {
                    // The manifest's own words name the group whole.
                    named_by_variant = true;
                    parts.push(label.clone());
                    continue;
                }
                if text == "-" || text.eq_ignore_ascii_case(algorithm) {
                    continue;
                }
                let words = text.replace('_', " ");
                match words.strip_prefix(&format!("{algorithm} ")) {
                    // "appo_as_written" names the algorithm itself.
                    Some(rest) => {
                        named_by_variant = true;
                        format!("{} {rest}", algorithm.to_uppercase())
                    }
                    None => words,
                }
            }
            "appo.arms" | "arms" => match text.strip_prefix("arms") {
                Some(n) if n.parse::<u32>().is_ok() => format!("{n} arms"),
                _ => format!("arms {text}"),
            },
            "ppo.clip_coef" => format!("ε = {text}"),
            "env.world.targets" => match text.as_str() {
                "1" => "1 target".into(),
                n => format!("{n} targets"),
            },
            "env.difficulty" | "difficulty" | "env" => text,
            axis => format!("{} = {text}", axis.rsplit('.').next().unwrap_or(axis)),
        };
        parts.push(part);
    }
    if named_by_variant {
        // The variant's words (or its label) already name the algorithm.
        let upper = algorithm.to_uppercase();
        if let Some(i) = parts.iter().position(|p| *p == upper) {
            parts.remove(i);
        }
    }
    if parts.is_empty() {
        return if varying.is_empty() {
            "all jobs".into()
        } else {
            algorithm.to_uppercase()
        };
    }
    parts.join(", ")
}

/// The worker time the unfinished jobs of a sweep will take, each at the mean wall time of
/// the finished jobs of its own algorithm (a SAC job takes ten times a PPO one: the sweep's
/// mean would promise minutes for hours), less the share of it already run.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerTimeLeft {
    /// Seconds for the jobs whose algorithm has finished jobs.
    pub seconds: f64,
    /// Jobs left whose algorithm has none finished, by algorithm: no honest estimate.
    pub unestimated: std::collections::BTreeMap<String, usize>,
}

/// A job as [`worker_time_left`] times it: its algorithm and variant, and its env steps (a
/// finished job's in all, an unfinished one's stored so far) with, when finished, its wall
/// seconds.
#[derive(Debug, Clone, Copy)]
pub struct TimedJob<'a> {
    pub algorithm: &'a str,
    pub variant: Option<&'a str>,
    pub env_steps: f64,
    pub wall_seconds: f64,
}

/// [`WorkerTimeLeft`] of the jobs `left` from the `finished` ones. An unfinished job that
/// has stored steps (running, stopped, or a search's paused trial) needs only the rest:
/// its peers' mean wall time times the share of their mean env steps it has still to go.
/// Its peers are the finished jobs of its variant, or of its algorithm while none of the
/// variant's has finished: a tuned SAC runs a quarter more steps a job than SAC's defaults,
/// and timed by them a job with 15 minutes to go had "65 s" left. Steps, not episodes,
/// because time goes with steps (an update per step for SAC) and a budget may be in either.
pub fn worker_time_left<'a>(
    finished: &[TimedJob<'_>],
    left: impl IntoIterator<Item = TimedJob<'a>>,
) -> WorkerTimeLeft {
    // A fold from +0: an empty f64 sum is −0, printed "-0 s".
    let mut estimate = WorkerTimeLeft {
        seconds: 0.0,
        unestimated: Default::default(),
    };
    for job in left {
        let peers = |same_variant: bool| {
            finished
                .iter()
                .filter(|f| f.algorithm == job.algorithm)
                .filter(move |f| !same_variant || f.variant == job.variant)
                .fold((0usize, 0.0f64, 0.0f64), |(n, wall, steps), f| {
                    (n + 1, wall + f.wall_seconds, steps + f.env_steps)
                })
        };
        let (count, wall, steps) = match peers(true) {
            (0, ..) => peers(false),
            variant => variant,
        };
        if count == 0 {
            *estimate
                .unestimated
                .entry(job.algorithm.to_string())
                .or_default() += 1;
            continue;
        }
        let to_go = if steps > 0.0 {
            (1.0 - job.env_steps / (steps / count as f64)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        estimate.seconds += wall / count as f64 * to_go;
    }
    estimate
}

/// A dimension value as a person reads it: strings bare, `null` as `-`.
pub fn value_text(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        Value::Null => "-".into(),
        other => other.to_string(),
    }
}

/// A table cell as a person reads it: numbers to two decimals, `null` as `-`.
pub fn cell_text(value: &Value) -> String {
    match value {
        Value::Number(n) if n.is_f64() => format!("{:.2}", n.as_f64().unwrap_or(f64::NAN)),
        other => value_text(other),
    }
}

/// The statistics of one group's final scores (last-100-episode mean return per job).
#[derive(Debug, Clone)]
pub struct GroupStatistics {
    /// The group's legend name.
    pub label: String,
    /// Its grouping values.
    pub values: Vec<Value>,
    /// Tasks (settings of the ungrouped axes) with at least one finished run.
    pub tasks: usize,
    /// Finished runs over all tasks.
    pub runs: usize,
    /// Mean with its interval.
    pub mean: stats::Interval,
    /// Median with its interval.
    pub median: stats::Interval,
    /// Interquartile mean with its interval.
    pub iqm: stats::Interval,
    /// Mean of the runs' last-100 success rates (0–1) with its interval.
    pub success_mean: stats::Interval,
    /// Interquartile mean of the success rates with its interval.
    pub success_iqm: stats::Interval,
    /// The lowest success rate of any run: "every seed reaches X" is a claim about it.
    pub success_min: f64,
    /// The largest fall of any run from its best 100-episode success rate to its last-100
    /// one (0–1): a run "collapsed" when this is large.
    pub success_drop_max: f64,
}

/// P(X > Y) for one ordered pair of groups, over the tasks both ran.
#[derive(Debug, Clone)]
pub struct Improvement {
    /// Label of X.
    pub x: String,
    /// Label of Y.
    pub y: String,
    /// Tasks compared.
    pub tasks: usize,
    /// The probability with its interval.
    pub probability: stats::Interval,
}

/// Per-group statistics and pairwise probabilities of improvement.
#[derive(Debug, Clone, Default)]
pub struct Statistics {
    /// Coverage of every interval (the bootstrap's confidence).
    pub confidence: f64,
    /// The dimensions that make a task within a group (empty: one task).
    pub task_dimensions: Vec<String>,
    /// One entry per group with finished runs.
    pub groups: Vec<GroupStatistics>,
    /// Every ordered pair of groups that share a task.
    pub improvements: Vec<Improvement>,
}

/// One task of a group: its key, and per finished run the final score and success rate.
struct TaskScores {
    task: String,
    returns: Vec<f64>,
    successes: Vec<f64>,
    /// Best 100-episode success minus last-100 success, per run.
    drops: Vec<f64>,
}

/// Statistics of the finished jobs' last-100 means, grouped by `dims`. Every other
/// non-seed dimension (variant, algorithm, grid axes) is a task: runs are resampled
/// within their task.
pub fn statistics(jobs: &[JobRow], dims: &[String], bootstrap: &stats::Bootstrap) -> Statistics {
    let task_dimensions: Vec<String> = default_dimensions(jobs)
        .into_iter()
        .filter(|d| !dims.contains(d))
        .collect();
    // Per group: task key -> scores, tasks in manifest order.
    let scored: Vec<(Group<'_>, Vec<TaskScores>)> = group(jobs, dims)
        .into_iter()
        .map(|g| {
            let mut tasks: Vec<TaskScores> = Vec::new();
            for job in &g.jobs {
                let Some(summary) = &job.summary else {
                    continue;
                };
                let task: Vec<Value> = task_dimensions.iter().map(|d| dimension(job, d)).collect();
                let task = serde_json::to_string(&task).expect("serialises");
                let index = match tasks.iter().position(|t| t.task == task) {
                    Some(index) => index,
                    None => {
                        tasks.push(TaskScores {
                            task,
                            returns: Vec::new(),
                            successes: Vec::new(),
                            drops: Vec::new(),
                        });
                        tasks.len() - 1
                    }
                };
                tasks[index].returns.push(summary.last100_mean);
                tasks[index].successes.push(summary.success_rate);
                // NaN only for a job of an old store with no episodes stored.
                let best = if summary.best100_success.is_nan() {
                    summary.success_rate
                } else {
                    summary.best100_success
                };
                tasks[index]
                    .drops
                    .push((best - summary.success_rate).max(0.0));
            }
            (g, tasks)
        })
        .filter(|(_, tasks)| !tasks.is_empty())
        .collect();
    // Every interval seeds its own bootstrap stream, so computing them in parallel gives
    // the same numbers as one after another.
    let groups = scored
        .par_iter()
        .map(|(g, tasks)| {
            let scores: Vec<Vec<f64>> = tasks.iter().map(|t| t.returns.clone()).collect();
            let successes: Vec<Vec<f64>> = tasks.iter().map(|t| t.successes.clone()).collect();
            GroupStatistics {
                label: g.label.clone(),
                values: g.values.clone(),
                tasks: scores.len(),
                runs: scores.iter().map(Vec::len).sum(),
                mean: stats::aggregate_interval(&scores, stats::mean, bootstrap),
                median: stats::aggregate_interval(&scores, stats::median, bootstrap),
                iqm: stats::aggregate_interval(&scores, stats::iqm, bootstrap),
                success_mean: stats::aggregate_interval(&successes, stats::mean, bootstrap),
                success_iqm: stats::aggregate_interval(&successes, stats::iqm, bootstrap),
                success_min: successes
                    .iter()
                    .flatten()
                    .copied()
                    .fold(f64::INFINITY, f64::min),
                success_drop_max: tasks
                    .iter()
                    .flat_map(|t| &t.drops)
                    .copied()
                    .fold(0.0, f64::max),
            }
        })
        .collect();
    type Scored<'a> = (Group<'a>, Vec<TaskScores>);
    let pairs: Vec<(&Scored, &Scored)> = scored
        .iter()
        .flat_map(|x| scored.iter().map(move |y| (x, y)))
        .filter(|(x, y)| !std::ptr::eq(*x, *y))
        .collect();
    let improvements = pairs
        .par_iter()
        .filter_map(|((gx, x_tasks), (gy, y_tasks))| {
            let (x, y): (Vec<Vec<f64>>, Vec<Vec<f64>>) = x_tasks
                .iter()
                .filter_map(|x_task| {
                    let y_task = y_tasks.iter().find(|t| t.task == x_task.task)?;
                    Some((x_task.returns.clone(), y_task.returns.clone()))
                })
                .unzip();
            if x.is_empty() {
                return None;
            }
            Some(Improvement {
                x: gx.label.clone(),
                y: gy.label.clone(),
                tasks: x.len(),
                probability: stats::probability_of_improvement_interval(&x, &y, bootstrap),
            })
        })
        .collect();
    Statistics {
        confidence: bootstrap.confidence,
        task_dimensions,
        groups,
        improvements,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(key: &str, variant: Option<&str>, difficulty: &str, axis: Option<&str>) -> JobRow {
        let mut axes = serde_json::Map::new();
        if let Some(d) = axis {
            axes.insert("env.difficulty".into(), json!(d));
        }
        JobRow {
            key: key.into(),
            variant: variant.map(String::from),
            variant_label: None,
            axes,
            algorithm: "appo".into(),
            env: "auv".into(),
            difficulty: Some(difficulty.into()),
            arms: Some("arms9".into()),
            seed: 0,
            status: "done".into(),
            attempts: 1,
            error: None,
            env_steps: 0,
            episodes: 0,
            summary: None,
            started_at: None,
            finished_at: None,
            heartbeat: None,
        }
    }

    fn timed(algorithm: &str, env_steps: f64, wall_seconds: f64) -> TimedJob<'_> {
        TimedJob {
            algorithm,
            variant: None,
            env_steps,
            wall_seconds,
        }
    }

    #[test]
    fn worker_time_left_times_each_job_by_its_variant_or_algorithm() {
        let finished = [
            timed("ppo", 1000.0, 100.0),
            timed("ppo", 3000.0, 300.0),
            timed("appo", 500.0, 50.0),
        ];
        let fresh = |algorithm| timed(algorithm, 0.0, 0.0);
        let estimate = worker_time_left(&finished, [fresh("ppo"), fresh("appo"), fresh("ppo")]);
        assert_eq!(estimate.seconds, 200.0 + 50.0 + 200.0);
        assert!(estimate.unestimated.is_empty());
        // SAC has no finished job: it is not timed at PPO's pace but counted apart.
        let estimate = worker_time_left(&finished, [fresh("sac"), fresh("ppo"), fresh("sac")]);
        assert_eq!(estimate.seconds, 200.0);
        assert_eq!(estimate.unestimated.get("sac"), Some(&2));
        // A variant's job is timed by its variant's finished jobs, and by its algorithm's
        // while its variant has none.
        let of = |variant, env_steps, wall_seconds| TimedJob {
            variant: Some(variant),
            ..timed("sac", env_steps, wall_seconds)
        };
        let finished = [of("sac", 1000.0, 100.0), of("sac_tuned", 2000.0, 400.0)];
        let estimate = worker_time_left(
            &finished,
            [
                of("sac_tuned", 1500.0, 0.0),
                of("sac", 500.0, 0.0),
                of("new", 0.0, 0.0),
            ],
        );
        // Timed by the algorithm alone: 0 + 166.7 + 250.
        assert_eq!(estimate.seconds, 100.0 + 50.0 + 250.0);
        let none = worker_time_left(&finished, []);
        assert!(none.seconds == 0.0 && none.seconds.is_sign_positive());
    }

    #[test]
    fn worker_time_left_counts_only_what_a_started_job_has_still_to_run() {
        // The mean PPO job ran 2000 steps in 200 s: one at 500 steps has 150 s to go,
        // one past the mean none (not a negative time).
        let finished = [timed("ppo", 1000.0, 100.0), timed("ppo", 3000.0, 300.0)];
        let estimate = worker_time_left(
            &finished,
            [timed("ppo", 500.0, 0.0), timed("ppo", 2500.0, 0.0)],
        );
        assert_eq!(estimate.seconds, 150.0);
        // Finished jobs that stored no steps (a budget shorter than an episode) give
        // no share: the job counts whole.
        let estimate = worker_time_left(&[timed("sac", 0.0, 40.0)], [timed("sac", 7.0, 0.0)]);
        assert_eq!(estimate.seconds, 40.0);
    }

    /// A base group that does not sweep the difficulty still shows the one it ran on,
    /// beside a variant that sweeps it (it read "appo · -").
    #[test]
    fn an_axis_a_job_does_not_sweep_reads_from_its_stored_column() {
        let jobs = [
            job("a", None, "easy", None),
            job("b", Some("generalization"), "medium", Some("medium")),
            job("c", Some("generalization"), "hard", Some("hard")),
        ];
        let dims = default_dimensions(&jobs);
        let labels: Vec<String> = group(&jobs, &dims).into_iter().map(|g| g.label).collect();
        assert_eq!(labels, ["easy", "medium", "hard"]);
    }
}
