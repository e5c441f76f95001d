//! Pictures, rendered to strings (SVG) and rasterised to PNG; writing them to disk is the
//! caller's job.
//!
//! Every chart is SVG written by [`svg`]; [`png`] rasterises that same SVG with a bundled
//! font, so the two files of a figure always agree.

pub mod bandit;
pub mod bars;
pub mod curves;
pub mod diagnostics;
pub mod pbt;
pub mod png;
pub mod search;
pub mod trajectories;

// The SVG primitives and the site drawing, shared with the Python package.
pub use farm_draw::{marks, svg, world};

use crate::farm::search::BudgetUnit;
use crate::farm::store::{JobRow, Store, StoreError};
use crate::report::{Group, group, stats::Bootstrap};

/// One finished figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// File stem, e.g. `fig3_reward_curves`.
    pub name: &'static str,
    /// Its title.
    pub title: String,
    /// The SVG document.
    pub svg: String,
}

impl Figure {
    /// A figure titled `title`, drawn by `render` (which gets the title to print).
    fn new(name: &'static str, title: String, render: impl FnOnce(&str) -> String) -> Figure {
        Figure {
            name,
            svg: render(&title),
            title,
        }
    }
}

/// How a sweep's figures are drawn.
#[derive(Debug, Clone)]
pub struct FigureOptions {
    /// Grouping dimensions: one line, bar or panel per group.
    pub group_by: Vec<String>,
    /// Reward-curve smoothing window (episodes).
    pub smoothing: usize,
    /// Bootstrap of the curve bands and error bars.
    pub bootstrap: Bootstrap,
}

impl FigureOptions {
    fn curve_options(&self) -> curves::CurveOptions {
        curves::CurveOptions {
            smoothing: self.smoothing,
            bootstrap: self.bootstrap,
            ..curves::CurveOptions::default()
        }
    }
}

/// Each group's runs' episode returns.
fn curve_groups(
    store: &Store,
    groups: &[Group<'_>],
) -> Result<Vec<curves::CurveGroup>, StoreError> {
    groups
        .iter()
        .map(|g| {
            Ok(curves::CurveGroup {
                label: g.label.clone(),
                runs: g
                    .jobs
                    .iter()
                    .map(|j| store.episode_returns(&j.key))
                    .collect::<Result<_, StoreError>>()?,
            })
        })
        .collect()
}

/// The paper's Fig. 3 as panels (a), (b), (c), …: one per sweep of `panels` (its name,
/// its finished jobs and its grouping dimensions), each with its groups' reward curves.
pub fn fig3_panels(
    store: &Store,
    panels: &[(String, Vec<JobRow>, Vec<String>)],
    options: &FigureOptions,
) -> Result<Figure, StoreError> {
    let mut drawn = Vec::new();
    for (i, (_, jobs, dims)) in panels.iter().enumerate() {
        let done: Vec<JobRow> = jobs
            .iter()
            .filter(|j| j.status == "done")
            .cloned()
            .collect();
        let groups = group(&done, dims);
        let letter = (b'a' + (i % 26) as u8) as char;
        // Name only what tells the panel's groups apart.
        let varying: Vec<&str> = dims
            .iter()
            .filter(|d| {
                let mut values = done
                    .iter()
                    .map(|j| crate::report::dimension(j, d).to_string());
                values
                    .next()
                    .is_some_and(|first| values.any(|v| v != first))
            })
            .map(|d| dimension_words(d))
            .collect();
        let mut words: Vec<&str> = Vec::new();
        for w in varying {
            if !words.contains(&w) {
                words.push(w);
            }
        }
        let by = match words.as_slice() {
            [] => "one group".to_string(),
            [one] => format!("by {one}"),
            [rest @ .., last] => format!("by {} and {last}", rest.join(", ")),
        };
        drawn.push((format!("({letter}) {by}"), curve_groups(store, &groups)?));
    }
    Ok(Figure::new(
        "fig3_panels",
        "Episode return during training".to_string(),
        |title| curves::render_panels(title, &drawn, &options.curve_options()),
    ))
}

/// A grouping dimension in words, for captions ("appo.arms" is "arm set"); the variant
/// and the algorithm are both "algorithm", since a variant is a way of running one.
pub fn dimension_words(dimension: &str) -> &str {
    match dimension {
        "variant" | "algorithm" => "algorithm",
        "appo.arms" => "arm set",
        "env.difficulty" => "difficulty",
        other => other,
    }
}

/// The width in inches figure `name` (its file stem) is meant to be printed at: two
/// columns of a paper, 7 in, for every figure `farm plot` draws. Its text must be at
/// least [`png::MIN_PRINT_POINTS`] there.
pub fn print_width(name: &str) -> f32 {
    let _ = name;
    7.0
}

/// Every figure the finished jobs of `sweep` support, in the paper's order (Fig. 3, 4, 5)
/// and then the bandit's. A figure without data (no APPO job, no trajectories) is left
/// out; the second value says which and why.
pub fn sweep_figures(
    store: &Store,
    sweep: &str,
    jobs: &[JobRow],
    options: &FigureOptions,
) -> Result<(Vec<Figure>, Vec<String>), StoreError> {
    // A search's trials are one group each, so the paper's figures would be a line, a
    // bar and a panel per trial: a search gets its own figure instead.
    if let Some(figure) = search_figure(store, sweep, options.smoothing)? {
        return Ok((vec![figure], Vec::new()));
    }
    let done: Vec<JobRow> = jobs
        .iter()
        .filter(|j| j.status == "done")
        .cloned()
        .collect();
    let groups = group(&done, &options.group_by);
    let mut figures = Vec::new();
    let mut skipped = Vec::new();
    if groups.is_empty() {
        skipped.push(format!("{sweep}: no finished jobs yet, so no figures"));
        return Ok((figures, skipped));
    }

    let curves = curve_groups(store, &groups)?;
    let curve_options = options.curve_options();
    figures.push(Figure::new(
        "fig3_reward_curves",
        "Episode return during training".to_string(),
        |title| curves::render(title, &curves, &curve_options),
    ));

    let mut panels = Vec::new();
    let mut trained = Vec::new();
    for g in &groups {
        let group_panels = difficulty_panels(store, g)?;
        trained.extend(group_panels.first().cloned());
        panels.extend(group_panels);
    }
    if panels.is_empty() {
        skipped.push(format!(
            "{sweep}: fig4_trajectories needs finished AUV jobs with a stored final policy or trajectories"
        ));
    } else {
        figures.push(Figure::new(
            "fig4_trajectories",
            "Paths of the final policies".to_string(),
            |title| trajectories::render(title, &panels),
        ));
        // The paper's layout: one row, a panel per group (its difficulty), each on the
        // layout its first panel shows (the last it trained on).
        if (2..=3).contains(&groups.len()) && trained.len() == groups.len() {
            figures.push(Figure::new(
                "fig4_row",
                "Paths of the final policies on the last layouts they trained on".to_string(),
                |title| trajectories::render_row(title, &trained),
            ));
        }
    }

    let bars: Vec<bars::BarGroup> = groups
        .iter()
        .map(|g| {
            let summaries: Vec<_> = g.jobs.iter().filter_map(|j| j.summary.as_ref()).collect();
            bars::BarGroup {
                label: g.label.clone(),
                means: summaries.iter().map(|s| s.last100_mean).collect(),
                variances: summaries.iter().map(|s| s.last100_var).collect(),
            }
        })
        .collect();
    figures.push(Figure::new(
        "fig5_mean_variance",
        "Mean and variance of the last-100 return".to_string(),
        |title| bars::render(title, &bars, &options.bootstrap),
    ));

    let mut runs = Vec::new();
    for g in &groups {
        for job in &g.jobs {
            let Some(history) = store.pull_history(&job.key)? else {
                continue;
            };
            // Each pull names its arm's clip bound; the bandit tries every arm first, so
            // the pulls spell out the whole arm set (an arm never pulled stays NaN).
            let mut clips = vec![f64::NAN; history.final_values.len()];
            for &(arm, clip) in &history.pulls {
                clips[arm] = clip;
            }
            runs.push(bandit::BanditRun {
                group: g.label.clone(),
                seed: job.seed,
                pulled: history.pulls.iter().map(|&(_, clip)| clip).collect(),
                clips,
                final_values: history.final_values,
            });
        }
    }
    if runs.is_empty() {
        skipped.push(format!(
            "{sweep}: the bandit figures need finished APPO jobs"
        ));
    } else {
        figures.push(Figure::new(
            "bandit_pulls",
            "Clip bound the bandit chose at each update".to_string(),
            |title| bandit::render_pulls(title, &runs),
        ));
        figures.push(Figure::new(
            "bandit_values",
            "Each arm's final value estimate".to_string(),
            |title| bandit::render_values(title, &runs),
        ));
    }

    let (mut ppo, mut sac) = (Vec::new(), Vec::new());
    for g in &groups {
        let runs = g
            .jobs
            .iter()
            .map(|j| store.updates(&j.key))
            .collect::<Result<Vec<_>, StoreError>>()?;
        let Some(first) = runs.iter().find_map(|r| r.first()) else {
            continue;
        };
        let learner = crate::report::diagnostics::Learner::of(&first.diagnostics);
        let group = diagnostics::DiagnosticsGroup {
            label: g.label.clone(),
            runs,
        };
        match learner {
            crate::report::diagnostics::Learner::Ppo => ppo.push(group),
            crate::report::diagnostics::Learner::Sac => sac.push(group),
        }
    }
    if ppo.is_empty() && sac.is_empty() {
        skipped.push(format!(
            "{sweep}: no learner diagnostics figure: its runs finished before the farm recorded update diagnostics"
        ));
    }
    for (name, learner, groups) in [
        (
            "diagnostics_ppo",
            crate::report::diagnostics::Learner::Ppo,
            &ppo,
        ),
        (
            "diagnostics_sac",
            crate::report::diagnostics::Learner::Sac,
            &sac,
        ),
    ] {
        if !groups.is_empty() {
            let who = if name == "diagnostics_ppo" {
                "PPO and APPO"
            } else {
                "SAC"
            };
            figures.push(Figure::new(
                name,
                format!("{who} diagnostics per update"),
                |title| diagnostics::render(title, learner, groups),
            ));
        }
    }
    Ok((figures, skipped))
}

/// A search sweep's trials with its rungs and promotions (`None` for a grid sweep, or
/// one whose stored manifest no longer parses).
fn search_figure(
    store: &Store,
    sweep: &str,
    smoothing: usize,
) -> Result<Option<Figure>, StoreError> {
    use crate::farm::search;
    let Some(plan) = search::stored_plan(store, sweep)? else {
        return Ok(None);
    };
    if matches!(plan.search.method, search::Method::Pbt(_)) {
        return pbt_figure(store, &plan, smoothing);
    }
    let (decisions, _) = search::read_decisions_as_stored(store, &plan)?;
    let keys = plan.keys();
    let winner = decisions.winner(&plan.brackets, &plan.search.metric, &keys);
    let unit = plan.search.budget;
    let mut trials = Vec::with_capacity(plan.trials.len());
    for (t, trial) in plan.trials.iter().enumerate() {
        let budget = decisions.targets[t];
        let episodes: Vec<(f64, f64)> = store
            .episodes(&keys[t])?
            .iter()
            .map(|e| (units_at_end(e, unit), e.episode_return))
            .filter(|&(x, _)| x <= budget as f64)
            .collect();
        trials.push(self::search::TrialCurve {
            bracket: trial.bracket,
            episodes,
            budget: budget as f64,
            winner: winner == Some(t),
        });
    }
    let rungs: Vec<self::search::RungMarks> = decisions
        .rungs
        .iter()
        .map(|r| self::search::RungMarks {
            bracket: r.bracket,
            index: r.index,
            budget: r.budget as f64,
            scores: r
                .trials
                .iter()
                .enumerate()
                .filter_map(|(i, _)| r.scores[i].map(|s| (s, r.decided && i < r.promoted)))
                .collect(),
            entered: r.trials.len(),
            promoted: r.promoted,
        })
        .collect();
    Ok(Some(Figure::new(
        "search",
        "Trials of the search, rung by rung".to_string(),
        |title| self::search::render(title, budget_axis(unit), &trials, &rungs, smoothing),
    )))
}

/// Where an episode ends on a search figure's x axis: its count, or the env steps at
/// its end, as the search's budgets count.
fn units_at_end(e: &crate::algo::EpisodeRecord, unit: BudgetUnit) -> f64 {
    match unit {
        BudgetUnit::Episodes => (e.index + 1) as f64,
        BudgetUnit::EnvSteps => e.env_steps as f64,
    }
}

/// A search figure's x axis label.
fn budget_axis(unit: BudgetUnit) -> &'static str {
    match unit {
        BudgetUnit::Episodes => "training episode",
        BudgetUnit::EnvSteps => "training env steps",
    }
}

/// A PBT search's members along their lineages, and the searched numbers' schedules.
fn pbt_figure(
    store: &Store,
    plan: &crate::farm::manifest::SearchPlan,
    smoothing: usize,
) -> Result<Option<Figure>, StoreError> {
    use crate::farm::pbt;
    use crate::farm::search::Dimension;
    let population = match pbt::read_population(store, plan) {
        Ok(p) => p,
        Err(pbt::ReadError::Store(e)) => return Err(e),
        // A stored manifest whose perturbed configs no longer resolve: no figure.
        Err(pbt::ReadError::Config(_)) => return Ok(None),
    };
    let Some(last) = population.generations.last() else {
        return Ok(None);
    };
    let unit = plan.search.budget;
    let ends: Vec<f64> = plan.brackets[0].budgets.iter().map(|&b| b as f64).collect();
    let start = |g: usize| if g == 0 { 0.0 } else { ends[g - 1] };
    let winner = population.winner(plan);
    let mut members = Vec::new();
    for (m, &s) in last.segments.iter().enumerate() {
        let episodes: Vec<(f64, f64)> = store
            .episodes(&population.segments[s].job.key)?
            .iter()
            .map(|e| (units_at_end(e, unit), e.episode_return))
            .filter(|&(x, _)| x <= *ends.last().expect("one generation"))
            .collect();
        let copies = population
            .generations
            .iter()
            .enumerate()
            .filter_map(|(g, generation)| {
                let segment = &population.segments[generation.segments[m]];
                segment
                    .parent
                    .filter(|_| segment.generation == g)
                    .map(|(p, _)| (start(g), p))
            })
            .collect();
        members.push(self::pbt::MemberCurve {
            episodes,
            copies,
            winner: winner == Some(m),
        });
    }
    let schedules: Vec<self::pbt::Schedule> = plan
        .search
        .space
        .iter()
        .filter(|(_, d)| !matches!(d, Dimension::Choice(_)))
        .map(|(path, dimension)| self::pbt::Schedule {
            path: path.clone(),
            log: matches!(dimension, Dimension::LogUniform(_)),
            values: (0..last.segments.len())
                .map(|m| {
                    population
                        .generations
                        .iter()
                        .enumerate()
                        .map(|(g, generation)| {
                            let segment = &population.segments[generation.segments[m]];
                            (
                                start(g),
                                segment.job.axes[path].as_f64().unwrap_or(f64::NAN),
                            )
                        })
                        .collect()
                })
                .collect(),
        })
        .collect();
    Ok(Some(Figure::new(
        "search",
        "Members of the population-based training".to_string(),
        |title| {
            self::pbt::render(
                title,
                budget_axis(unit),
                &members,
                &ends,
                &schedules,
                smoothing,
            )
        },
    )))
}

/// Starts per Fig. 4 panel.
pub const FIG4_STARTS: u32 = 3;

/// A layout seed no run trains on: run seed + this (as `farm compare --held-out`, whose
/// seeds must exceed every run seed).
pub const UNSEEN_LAYOUT_OFFSET: u64 = 1_000_000;

/// Fig. 4's panels of a group, from its first run with a stored final policy, driven
/// again now (deterministically): the obstacles of its last training episode and those of
/// a layout seed it never saw at the same point of the schedule, [`FIG4_STARTS`] starts
/// each (from the run's trajectory stream, so runs of one seed share them). A store
/// without policies falls back to the first run's recorded paths (its first layout).
fn difficulty_panels(
    store: &Store,
    group: &Group<'_>,
) -> Result<Vec<trajectories::TrajectoryPanel>, StoreError> {
    let panel = |job: &JobRow, layout: String, trajectories| trajectories::TrajectoryPanel {
        group: group.label.clone(),
        seed: job.seed,
        layout,
        trajectories,
    };
    for job in &group.jobs {
        let Some(policy) = store
            .policy(&job.key)?
            .and_then(|blob| crate::algo::Policy::from_blob(&blob).ok())
        else {
            continue;
        };
        let Some((_, config)) = store.jobs_by_key_prefix(&job.key)?.into_iter().next() else {
            continue;
        };
        let Ok(crate::algo::ActingConfig {
            env: crate::env::EnvConfig::Auv(auv),
            seed,
            ..
        }) = serde_json::from_str(&config)
        else {
            continue;
        };
        let last = (job.episodes.max(1) - 1) as u64;
        let mut starts = crate::rng::substream(seed, crate::rng::Purpose::Trajectory, 1);
        let mut drive = |layout_seed| {
            crate::algo::trajectory::drive(
                &auv,
                layout_seed,
                last,
                &mut starts,
                &policy,
                FIG4_STARTS,
            )
        };
        let (Ok(trained), Ok(unseen)) = (drive(seed), drive(seed + UNSEEN_LAYOUT_OFFSET)) else {
            continue;
        };
        return Ok(vec![
            panel(
                job,
                format!("last layout trained on (episode {last})"),
                trained,
            ),
            panel(
                job,
                format!(
                    "a layout never seen (layout seed {})",
                    seed + UNSEEN_LAYOUT_OFFSET
                ),
                unseen,
            ),
        ]);
    }
    for job in &group.jobs {
        if let Some(trajectory) = store.trajectories(&job.key)?.into_iter().next() {
            let layout = format!("recorded layout {}", trajectory.layout);
            return Ok(vec![panel(job, layout, vec![trajectory])]);
        }
    }
    Ok(Vec::new())
}
