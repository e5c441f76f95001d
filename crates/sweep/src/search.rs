//! Adaptive searches: a manifest's `search` section, its trials, and the decisions of
//! successive halving and Hyperband (PBT's are in `crate::pbt`).
//!
//! ```json
//! "search": {
//!   "space": {"ppo.learning_rate": {"log_uniform": [1e-4, 1e-2]}, "ppo.update_epochs": {"int": [3, 10]}},
//!   "method": {"successive_halving": {"trials": 27, "eta": 3, "min_budget": 100}},
//!   "metric": {"score": "return", "last": 100, "goal": "max"},
//!   "seed": 0
//! }
//! ```
//!
//! A trial is a job like any other: the base config with its drawn values, run to the
//! base's budget, its key the hash of that config. A rung does not shorten the config;
//! it *pauses* the trial at the first point it could resume from once the rung's budget
//! is used (`runner`), so a promoted trial continues from its checkpoint and ends with
//! the rows a straight run of the same config stores.
//!
//! **Invariant:** the decisions are a pure function of the manifest and the stored rows
//! ([`decide`]): a rung is decided only when every one of its trials has reached the
//! rung's budget (or failed), its score is read from the first `budget` units of the
//! trial's episodes, and ties go to the smaller key. Nothing depends on the order trials
//! finish in, on `--jobs`, on interruptions or on shards.

use crate::config::ConfigError;
use crate::manifest::set_path;
use farm_sim::math;
use farm_sim::rng::{self, Purpose};
use rand::Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

/// A manifest's `search` section (docs/MANIFEST.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Search {
    /// Config path → the values a trial may take there.
    pub space: BTreeMap<String, Dimension>,
    /// How trials are stopped early.
    pub method: Method,
    /// What a rung compares.
    #[serde(default)]
    pub metric: Metric,
    /// What a rung's budget counts: the base config's `budget` field of that name is the
    /// largest budget, the one a trial that is never stopped runs to.
    #[serde(default)]
    pub budget: BudgetUnit,
    /// The seed trials are drawn from (the trials' own runs use the base's `seed`).
    #[serde(default)]
    pub seed: u64,
}

/// The values of one searched config field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Dimension {
    /// `[low, high]`, uniform in the logarithm (learning rates, coefficients).
    LogUniform([f64; 2]),
    /// `[low, high]`, uniform.
    Uniform([f64; 2]),
    /// `[low, high]`, an integer, both ends included.
    Int([i64; 2]),
    /// One of the listed values, each as likely.
    Choice(Vec<Value>),
}

/// How a search stops trials early.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Method {
    /// Successive halving: every trial runs to `min_budget`, the best `1/eta` of them
    /// continue to `eta` times that, and so on up to the full budget.
    SuccessiveHalving {
        /// Trials drawn.
        trials: usize,
        /// The reduction factor: each rung keeps a `1/eta` of the trials, at `eta` times
        /// the budget.
        #[serde(default = "default_eta")]
        eta: u64,
        /// The first rung's budget.
        min_budget: u64,
    },
    /// Hyperband: successive-halving brackets from the most aggressive (many trials
    /// from `min_budget`) to none (a few trials run to the full budget), trials drawn
    /// for each.
    Hyperband {
        /// The reduction factor of every bracket.
        #[serde(default = "default_eta")]
        eta: u64,
        /// The smallest rung budget of the most aggressive bracket.
        min_budget: u64,
    },
    /// Population-based training (`crate::pbt`): `population` members train in
    /// generations of `generation` units; at each generation's end the bottom `fraction`
    /// continue from a top member's weights and optimiser state with its hyperparameters
    /// perturbed.
    Pbt(crate::pbt::Pbt),
}

fn default_eta() -> u64 {
    3
}

/// What a rung ranks trials by.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metric {
    /// The episode score averaged.
    #[serde(default)]
    pub score: Score,
    /// Over this many of the last episodes within the rung's budget (fewer if the rung
    /// has fewer).
    #[serde(default = "default_last")]
    pub last: u64,
    /// Whether higher or lower is better.
    #[serde(default)]
    pub goal: Goal,
}

fn default_last() -> u64 {
    100
}

impl Default for Metric {
    fn default() -> Self {
        Metric {
            score: Score::default(),
            last: default_last(),
            goal: Goal::default(),
        }
    }
}

/// An episode's score.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Score {
    /// Its return.
    #[default]
    Return,
    /// 1 if it reached its goal, else 0.
    Success,
}

/// Which end of the metric is better.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Goal {
    /// Higher is better.
    #[default]
    Max,
    /// Lower is better.
    Min,
}

/// What rung budgets count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BudgetUnit {
    /// Training episodes.
    #[default]
    Episodes,
    /// Training env steps: a rung holds the episodes that ended within its steps.
    EnvSteps,
}

impl BudgetUnit {
    /// The name stored with a trial's budget and used in messages.
    pub fn as_str(self) -> &'static str {
        match self {
            BudgetUnit::Episodes => "episodes",
            BudgetUnit::EnvSteps => "env_steps",
        }
    }
}

/// One successive-halving bracket: its trials (indices into the search's trials) and
/// the budget and number of trials of each rung.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bracket {
    /// Its place among the search's brackets (0 for successive halving).
    pub index: usize,
    /// Trials entering the first rung.
    pub trials: usize,
    /// Each rung's budget, increasing; the last is the full budget.
    pub budgets: Vec<u64>,
    /// How many trials each rung holds (the first: every trial).
    pub sizes: Vec<usize>,
}

impl Search {
    /// Checks the section against the full budget `max_budget` (the base config's),
    /// naming the field at fault under `search`.
    pub fn validate(&self, max_budget: Option<u64>) -> Result<(), ConfigError> {
        let at = |path: &str, message: String| ConfigError::new(format!("search.{path}"), message);
        if self.space.is_empty() {
            return Err(at(
                "space",
                "name at least one config field to search".into(),
            ));
        }
        for (path, dimension) in &self.space {
            let here = format!("space.{path}");
            if path == "seed" {
                return Err(at(
                    &here,
                    "a search draws settings, not seeds: set the trials' seed in `base.seed`"
                        .into(),
                ));
            }
            match dimension {
                Dimension::LogUniform([lo, hi])
                    if !(lo.is_finite() && hi.is_finite() && 0.0 < *lo && lo < hi) =>
                {
                    return Err(at(
                        &here,
                        format!("log_uniform needs 0 < low < high, got [{lo}, {hi}]"),
                    ));
                }
                Dimension::Uniform([lo, hi]) if !(lo.is_finite() && hi.is_finite() && lo < hi) => {
                    return Err(at(
                        &here,
                        format!("uniform needs low < high, got [{lo}, {hi}]"),
                    ));
                }
                Dimension::Int([lo, hi]) if lo > hi => {
                    return Err(at(&here, format!("int needs low ≤ high, got [{lo}, {hi}]")));
                }
                Dimension::Choice(values) if values.is_empty() => {
                    return Err(at(&here, "choice needs at least one value".into()));
                }
                _ => {}
            }
        }
        if self.metric.last == 0 {
            return Err(at("metric.last", "must be at least 1".into()));
        }
        let Some(max_budget) = max_budget else {
            return Err(ConfigError::new(
                format!("base.budget.{}", self.budget.as_str()),
                format!(
                    "a search with budget unit `{}` needs the base's budget.{} (the full budget a trial may reach)",
                    self.budget.as_str(),
                    self.budget.as_str()
                ),
            ));
        };
        let (eta, min_budget, trials) = match &self.method {
            Method::SuccessiveHalving {
                trials,
                eta,
                min_budget,
            } => (*eta, *min_budget, Some(*trials)),
            Method::Hyperband { eta, min_budget } => (*eta, *min_budget, None),
            Method::Pbt(pbt) => return pbt.validate(max_budget),
        };
        let name = self.method_name();
        if eta < 2 {
            return Err(at(
                &format!("method.{name}.eta"),
                format!("must be at least 2, got {eta}"),
            ));
        }
        if min_budget == 0 || min_budget > max_budget {
            return Err(at(
                &format!("method.{name}.min_budget"),
                format!(
                    "must be between 1 and the full budget ({max_budget} {}), got {min_budget}",
                    self.budget.as_str()
                ),
            ));
        }
        if trials == Some(0) {
            return Err(at(
                "method.successive_halving.trials",
                "must be at least 1".into(),
            ));
        }
        if trials.is_some_and(|t| t > 100_000) {
            return Err(at(
                "method.successive_halving.trials",
                "at most 100000 trials".into(),
            ));
        }
        Ok(())
    }

    fn method_name(&self) -> &'static str {
        match self.method {
            Method::SuccessiveHalving { .. } => "successive_halving",
            Method::Hyperband { .. } => "hyperband",
            Method::Pbt(_) => "pbt",
        }
    }

    /// The brackets of the search for a full budget of `max_budget` units, in order.
    pub fn brackets(&self, max_budget: u64) -> Vec<Bracket> {
        match self.method {
            // One "bracket" whose rungs are the generations' ends, every member in each.
            Method::Pbt(ref pbt) => vec![pbt.generations(max_budget)],
            Method::SuccessiveHalving {
                trials,
                eta,
                min_budget,
            } => {
                vec![halving(0, trials, eta, min_budget, max_budget)]
            }
            Method::Hyperband { eta, min_budget } => {
                // s_max = ⌊log_η(R / r)⌋ in integers; bracket s starts at R / η^s with
                // ⌈(s_max + 1) η^s / (s + 1)⌉ trials (Li et al., 2018).
                let mut s_max = 0u32;
                while min_budget.saturating_mul(eta.saturating_pow(s_max + 1)) <= max_budget {
                    s_max += 1;
                }
                (0..=s_max)
                    .rev()
                    .enumerate()
                    .map(|(index, s)| {
                        let grow = eta.saturating_pow(s);
                        let trials = (u64::from(s_max + 1) * grow).div_ceil(u64::from(s + 1));
                        halving(
                            index,
                            trials as usize,
                            eta,
                            (max_budget / grow).max(1),
                            max_budget,
                        )
                    })
                    .collect()
            }
        }
    }

    /// Every trial's values, bracket by bracket, drawn from the search seed: a trial
    /// draws the space's fields in path order. `distinct` says whether a drawn set of
    /// values makes a new job (its key is new); a repeat is drawn again, up to 100 times
    /// per trial, after which the space is too small for this many trials.
    pub fn draw(
        &self,
        brackets: &[Bracket],
        mut distinct: impl FnMut(&BTreeMap<String, Value>) -> Result<bool, ConfigError>,
    ) -> Result<Vec<Trial>, ConfigError> {
        let mut stream = rng::stream(self.seed, Purpose::Search);
        let mut trials = Vec::new();
        for bracket in brackets {
            for _ in 0..bracket.trials {
                let mut attempts = 0;
                let values = loop {
                    let values: BTreeMap<String, Value> = self
                        .space
                        .iter()
                        .map(|(path, d)| (path.clone(), d.draw(&mut stream)))
                        .collect();
                    if distinct(&values)? {
                        break values;
                    }
                    attempts += 1;
                    if attempts == 100 {
                        return Err(ConfigError::new(
                            "search.space",
                            format!(
                                "100 draws in a row repeated earlier trials after {} distinct ones: the space holds too few configs for {} trials; widen it or draw fewer",
                                trials.len(),
                                brackets.iter().map(|b| b.trials).sum::<usize>()
                            ),
                        ));
                    }
                };
                trials.push(Trial {
                    bracket: bracket.index,
                    values,
                });
            }
        }
        Ok(trials)
    }

    /// The base config with a trial's values set.
    pub fn apply(base: &Value, values: &BTreeMap<String, Value>) -> Value {
        let mut config = base.clone();
        for (path, value) in values {
            set_path(&mut config, path, value.clone());
        }
        config
    }
}

fn halving(index: usize, trials: usize, eta: u64, first: u64, max_budget: u64) -> Bracket {
    // Rungs at first·η^i while that is within the full budget and more than one trial is
    // left; the last of them becomes the full budget, so the winner's result is a full
    // run (Li et al.'s rungs, with R not a power of η: 111, 333, 1000, never 999 then 1000).
    let mut budgets = vec![first.min(max_budget)];
    let mut sizes = vec![trials];
    loop {
        let (budget, size) = (
            *budgets.last().expect("one rung"),
            *sizes.last().expect("one rung"),
        );
        let next = budget.saturating_mul(eta);
        if size <= 1 || next > max_budget {
            break;
        }
        budgets.push(next);
        sizes.push((size / eta as usize).max(1));
    }
    *budgets.last_mut().expect("one rung") = max_budget;
    Bracket {
        index,
        trials,
        budgets,
        sizes,
    }
}

/// One drawn trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Its bracket.
    pub bracket: usize,
    /// Config path → drawn value.
    pub values: BTreeMap<String, Value>,
}

impl Dimension {
    pub(crate) fn draw(&self, stream: &mut impl Rng) -> Value {
        // A uniform in [0, 1) from the top 53 bits: the same on every platform.
        let mut unit = || (stream.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        match self {
            Dimension::LogUniform([lo, hi]) => {
                let (a, b) = (math::ln(*lo), math::ln(*hi));
                Value::from(readable(math::exp(a + unit() * (b - a)).clamp(*lo, *hi)))
            }
            Dimension::Uniform([lo, hi]) => {
                Value::from(readable((lo + unit() * (hi - lo)).clamp(*lo, *hi)))
            }
            Dimension::Int([lo, hi]) => {
                let width = (*hi as i128 - *lo as i128 + 1) as f64;
                let offset = ((unit() * width) as i128).min(*hi as i128 - *lo as i128);
                Value::from((*lo as i128 + offset) as i64)
            }
            Dimension::Choice(values) => {
                let index = ((unit() * values.len() as f64) as usize).min(values.len() - 1);
                values[index].clone()
            }
        }
    }
}

/// `x` to six significant digits, so configs and tables show 0.000316228, not
/// 0.00031622776601683794 (the shortest form of the rounded f64, parsed back).
pub(crate) fn readable(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Where a trial stands, from the store.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// Not started, or running.
    Pending,
    /// Paused at a checkpoint after `reached` units.
    Paused { reached: u64 },
    /// Ran to its full budget.
    Done,
    /// Failed: it ranks below every trial that did not.
    Failed,
}

impl Progress {
    /// Whether a trial with this progress has used `budget` units (or cannot use more).
    pub fn reached(self, budget: u64) -> bool {
        match self {
            Progress::Pending => false,
            Progress::Paused { reached } => reached >= budget,
            Progress::Done | Progress::Failed => true,
        }
    }
}

/// One rung of one bracket as decided so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Rung {
    /// Its bracket.
    pub bracket: usize,
    /// Its place in the bracket.
    pub index: usize,
    /// Its budget.
    pub budget: u64,
    /// Its trials (indices into the search's trials), best first once decided, else in
    /// trial order.
    pub trials: Vec<usize>,
    /// Each trial's score at this budget (`None`: not reached yet, or failed).
    pub scores: Vec<Option<f64>>,
    /// Whether every trial has reached the budget, so the next rung is known.
    pub decided: bool,
    /// How many of `trials` (the first ones) go on to the next rung.
    pub promoted: usize,
}

/// The search's state: every rung opened so far, and the budget each trial may run to.
#[derive(Debug, Clone, PartialEq)]
pub struct Decisions {
    /// Rungs opened so far, bracket by bracket.
    pub rungs: Vec<Rung>,
    /// Each trial's allowed budget: the budget of the highest rung it entered.
    pub targets: Vec<u64>,
}

impl Decisions {
    /// Whether every bracket has decided its last rung: nothing is left to run.
    pub fn finished(&self, brackets: &[Bracket]) -> bool {
        brackets.iter().all(|b| {
            self.rungs
                .iter()
                .any(|r| r.bracket == b.index && r.index + 1 == b.budgets.len() && r.decided)
        })
    }

    /// The best trial of the search: the best of the last rungs' trials by the metric at
    /// the full budget (ties to the smaller key), once every bracket is finished.
    pub fn winner(&self, brackets: &[Bracket], metric: &Metric, keys: &[String]) -> Option<usize> {
        if !self.finished(brackets) {
            return None;
        }
        let last: Vec<(usize, f64)> = self
            .rungs
            .iter()
            .filter(|r| {
                brackets
                    .iter()
                    .any(|b| b.index == r.bracket && r.index + 1 == b.budgets.len())
            })
            .flat_map(|r| {
                r.trials
                    .iter()
                    .zip(&r.scores)
                    .filter_map(|(&t, s)| s.map(|s| (t, s)))
            })
            .collect();
        best_first(last, metric.goal, keys).first().copied()
    }
}

/// Orders `(trial, score)` best first: by score toward `goal`, then by smaller key.
pub(crate) fn best_first(mut scored: Vec<(usize, f64)>, goal: Goal, keys: &[String]) -> Vec<usize> {
    scored.sort_by(|(a, x), (b, y)| {
        let by_score = match goal {
            Goal::Max => y.total_cmp(x),
            Goal::Min => x.total_cmp(y),
        };
        by_score.then_with(|| keys[*a].cmp(&keys[*b]))
    });
    scored.into_iter().map(|(t, _)| t).collect()
}

/// The decisions of every bracket, given each trial's key, progress and a reader of its
/// score at a budget (`score(trial, budget)`, called only for trials that reached it and
/// did not fail).
pub fn decide(
    brackets: &[Bracket],
    trials: &[Trial],
    keys: &[String],
    progress: &[Progress],
    goal: Goal,
    mut score: impl FnMut(usize, u64) -> Option<f64>,
) -> Decisions {
    let mut rungs = Vec::new();
    let mut targets = vec![0; trials.len()];
    for bracket in brackets {
        let mut entering: Vec<usize> = (0..trials.len())
            .filter(|&t| trials[t].bracket == bracket.index)
            .collect();
        for (index, (&budget, &size)) in bracket.budgets.iter().zip(&bracket.sizes).enumerate() {
            debug_assert_eq!(entering.len(), size.min(entering.len()));
            for &t in &entering {
                targets[t] = budget;
            }
            let decided = entering.iter().all(|&t| progress[t].reached(budget));
            let scores: Vec<Option<f64>> = entering
                .iter()
                .map(|&t| match progress[t] {
                    Progress::Failed => None,
                    p if p.reached(budget) => score(t, budget),
                    _ => None,
                })
                .collect();
            let last = index + 1 == bracket.budgets.len();
            if !decided {
                rungs.push(Rung {
                    bracket: bracket.index,
                    index,
                    budget,
                    trials: entering,
                    scores,
                    decided,
                    promoted: 0,
                });
                break;
            }
            let scored: Vec<(usize, f64)> = entering
                .iter()
                .zip(&scores)
                .filter_map(|(&t, s)| s.map(|s| (t, s)))
                .collect();
            let mut order = best_first(scored, goal, keys);
            // Trials without a score (failed) rank last, in key order.
            let mut unscored: Vec<usize> = entering
                .iter()
                .copied()
                .filter(|t| !order.contains(t))
                .collect();
            unscored.sort_by(|a, b| keys[*a].cmp(&keys[*b]));
            let ranked_scores = order.len();
            order.extend(unscored);
            let promoted = if last {
                0
            } else {
                bracket.sizes[index + 1].min(ranked_scores)
            };
            let by_trial: BTreeMap<usize, Option<f64>> =
                entering.iter().copied().zip(scores).collect();
            let scores = order.iter().map(|t| by_trial[t]).collect();
            entering = order[..promoted].to_vec();
            rungs.push(Rung {
                bracket: bracket.index,
                index,
                budget,
                trials: order,
                scores,
                decided,
                promoted,
            });
            if last || entering.is_empty() {
                break;
            }
        }
    }
    Decisions { rungs, targets }
}

/// The mean score of `metric` over the last `metric.last` episodes ending within
/// `budget` units: `(units at its end, return, reached its goal)` per episode, in order.
/// `None` if no episode ended within the budget.
pub fn rung_score(
    episodes: &[(u64, f64, bool)],
    unit: BudgetUnit,
    budget: u64,
    metric: &Metric,
) -> Option<f64> {
    let within = match unit {
        BudgetUnit::Episodes => episodes.len().min(budget as usize),
        BudgetUnit::EnvSteps => episodes.partition_point(|&(steps, ..)| steps <= budget),
    };
    let window = &episodes[within.saturating_sub(metric.last as usize)..within];
    if window.is_empty() {
        return None;
    }
    let sum: f64 = window
        .iter()
        .map(|&(_, r, goal)| match metric.score {
            Score::Return => r,
            Score::Success => f64::from(u8::from(goal)),
        })
        .sum();
    Some(sum / window.len() as f64)
}

/// The trials (indices) a set of decisions still runs: those whose allowed budget is
/// beyond what they reached and that have not finished or failed.
pub fn runnable(decisions: &Decisions, progress: &[Progress]) -> BTreeSet<usize> {
    (0..progress.len())
        .filter(|&t| !progress[t].reached(decisions.targets[t]))
        .collect()
}

/// The search of sweep `sweep` as its stored manifest defines it, or `None` for a grid
/// sweep, or one whose manifest (registered by an older farm) no longer parses or expands.
pub fn stored_plan(
    store: &crate::store::Store,
    sweep: &str,
) -> Result<Option<crate::manifest::SearchPlan>, crate::store::StoreError> {
    Ok(store
        .manifest(sweep)?
        .and_then(|text| crate::manifest::Manifest::parse(&text).ok())
        .and_then(|m| m.search_plan().ok().flatten()))
}

/// A search sweep's decisions from what `store` holds now: each trial's progress (done,
/// failed, paused and how far, or neither) and its score at every rung it reached, read
/// from its stored episodes.
pub fn read_decisions(
    store: &crate::store::Store,
    plan: &crate::manifest::SearchPlan,
) -> Result<(Decisions, Vec<Progress>), crate::store::StoreError> {
    decisions_from(store, plan, false)
}

/// [`read_decisions`] as a reader shows them while trials run: a running trial has
/// reached as far as its stored rows go. Rows within a budget never change once stored
/// (a run resumed after a kill stores the same ones again), so a rung every trial's rows
/// have passed is decided, even while the trials promoted from it run on. Writers
/// decide only from paused and finished trials: a trial still running may not yet have
/// written the checkpoint it pauses at.
pub fn read_decisions_as_stored(
    store: &crate::store::Store,
    plan: &crate::manifest::SearchPlan,
) -> Result<(Decisions, Vec<Progress>), crate::store::StoreError> {
    decisions_from(store, plan, true)
}

fn decisions_from(
    store: &crate::store::Store,
    plan: &crate::manifest::SearchPlan,
    running_as_stored: bool,
) -> Result<(Decisions, Vec<Progress>), crate::store::StoreError> {
    let keys = plan.keys();
    let (progress, episodes) = read_progress(store, &keys, plan.search.budget, running_as_stored)?;
    let metric = &plan.search.metric;
    let decisions = decide(
        &plan.brackets,
        &plan.trials,
        &keys,
        &progress,
        metric.goal,
        |t, budget| {
            episodes
                .get(&t)
                .and_then(|e| rung_score(e, plan.search.budget, budget, metric))
        },
    );
    Ok((decisions, progress))
}

/// Whether search `plan` is finished in `store`: every bracket's last rung decided, or
/// for PBT the last generation.
pub fn finished(
    store: &crate::store::Store,
    plan: &crate::manifest::SearchPlan,
) -> Result<bool, crate::pbt::ReadError> {
    Ok(match plan.search.method {
        Method::Pbt(_) => crate::pbt::read_population(store, plan)?.finished(plan),
        _ => read_decisions(store, plan)?.0.finished(&plan.brackets),
    })
}

/// Episodes as a score reads them: `(units at its end, return, reached its goal)`.
pub type ScoredEpisodes = Vec<(u64, f64, bool)>;

/// Where each of `keys` stands (progress in `unit`), and the episodes of those that
/// reached somewhere (paused or done), by index into `keys`. Read by key, whatever sweep
/// lists the job now. With `running_as_stored`, a running job counts as paused where its
/// stored rows end ([`read_decisions_as_stored`]).
pub fn read_progress(
    store: &crate::store::Store,
    keys: &[String],
    unit: BudgetUnit,
    running_as_stored: bool,
) -> Result<(Vec<Progress>, BTreeMap<usize, ScoredEpisodes>), crate::store::StoreError> {
    let statuses = store.statuses()?;
    let pauses = store.all_pauses()?;
    let mut running_rows = BTreeMap::new();
    if running_as_stored {
        for key in keys {
            if statuses.get(key).map(String::as_str) == Some("running") {
                running_rows.insert(key.as_str(), store.episodes(key)?);
            }
        }
    }
    let progress: Vec<Progress> = keys
        .iter()
        .map(|key| match statuses.get(key).map(String::as_str) {
            Some("running") => match running_rows.get(key.as_str()) {
                Some(rows) if !rows.is_empty() => Progress::Paused {
                    reached: match unit {
                        BudgetUnit::Episodes => rows.len() as u64,
                        BudgetUnit::EnvSteps => rows.last().map_or(0, |e| e.env_steps),
                    },
                },
                _ => Progress::Pending,
            },
            Some("done") => Progress::Done,
            Some("failed") => Progress::Failed,
            Some("pending") => match pauses.get(key) {
                Some(&(episodes, env_steps)) => Progress::Paused {
                    reached: match unit {
                        BudgetUnit::Episodes => episodes,
                        BudgetUnit::EnvSteps => env_steps,
                    },
                },
                None => Progress::Pending,
            },
            _ => Progress::Pending,
        })
        .collect();
    // Each reached trial's episodes, read once: a rung's score needs only them.
    let mut episodes = BTreeMap::new();
    for (t, p) in progress.iter().enumerate() {
        if matches!(p, Progress::Done | Progress::Paused { .. }) {
            let rows = match running_rows.remove(keys[t].as_str()) {
                Some(rows) => rows,
                None => store.episodes(&keys[t])?,
            };
            episodes.insert(
                t,
                rows.iter()
                    .map(|e| {
                        (
                            e.env_steps,
                            e.episode_return,
                            e.outcome == crate::env::Outcome::Goal,
                        )
                    })
                    .collect(),
            );
        }
    }
    Ok((progress, episodes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn halving_search(trials: usize, eta: u64, min_budget: u64) -> Search {
        Search {
            space: [(
                "ppo.learning_rate".to_string(),
                Dimension::LogUniform([1e-4, 1e-2]),
            )]
            .into(),
            method: Method::SuccessiveHalving {
                trials,
                eta,
                min_budget,
            },
            metric: Metric::default(),
            budget: BudgetUnit::Episodes,
            seed: 0,
        }
    }

    #[test]
    fn successive_halving_keeps_a_third_at_three_times_the_budget() {
        let brackets = halving_search(9, 3, 3).brackets(27);
        assert_eq!(brackets.len(), 1);
        assert_eq!(brackets[0].budgets, vec![3, 9, 27]);
        assert_eq!(brackets[0].sizes, vec![9, 3, 1]);
        // A full budget off the geometric ladder: its last rung within the budget becomes
        // the full budget (111, 333, 999 → 111, 333, 1000), never a rung just below it.
        let b = &halving_search(27, 3, 111).brackets(1000)[0];
        assert_eq!(b.budgets, vec![111, 333, 1000]);
        assert_eq!(b.sizes, vec![27, 9, 3]);
        let b = &halving_search(10, 3, 4).brackets(30)[0];
        assert_eq!(b.budgets, vec![4, 30]);
        assert_eq!(b.sizes, vec![10, 3]);
        // One trial runs straight to the full budget.
        assert_eq!(halving_search(1, 3, 4).brackets(30)[0].budgets, vec![30]);
    }

    #[test]
    fn hyperband_has_the_brackets_of_li_et_al() {
        let search = Search {
            method: Method::Hyperband {
                eta: 3,
                min_budget: 1,
            },
            ..halving_search(1, 3, 1)
        };
        let brackets = search.brackets(81);
        let shape: Vec<(usize, u64)> = brackets.iter().map(|b| (b.trials, b.budgets[0])).collect();
        // Table 1 of Li et al. (2018), R = 81, η = 3.
        assert_eq!(shape, vec![(81, 1), (34, 3), (15, 9), (8, 27), (5, 81)]);
        assert_eq!(brackets[0].sizes, vec![81, 27, 9, 3, 1]);
        assert_eq!(brackets[1].sizes, vec![34, 11, 3, 1]);
        assert!(brackets.iter().all(|b| *b.budgets.last().unwrap() == 81));
    }

    #[test]
    fn draws_depend_on_the_seed_alone_and_stay_in_range() {
        let mut search = halving_search(50, 3, 1);
        search
            .space
            .insert("ppo.update_epochs".into(), Dimension::Int([3, 5]));
        search.space.insert(
            "appo.arms".into(),
            Dimension::Choice(vec!["arms6".into(), "arms9".into()]),
        );
        let brackets = search.brackets(9);
        let a = search.draw(&brackets, |_| Ok(true)).unwrap();
        assert_eq!(a, search.draw(&brackets, |_| Ok(true)).unwrap());
        for trial in &a {
            let lr = trial.values["ppo.learning_rate"].as_f64().unwrap();
            assert!((1e-4..=1e-2).contains(&lr), "{lr}");
            assert!((3..=5).contains(&trial.values["ppo.update_epochs"].as_i64().unwrap()));
        }
        let epochs: BTreeSet<i64> = a
            .iter()
            .map(|t| t.values["ppo.update_epochs"].as_i64().unwrap())
            .collect();
        assert_eq!(
            epochs,
            [3, 4, 5].into(),
            "every integer of the range is drawn"
        );
        search.seed = 1;
        assert_ne!(a, search.draw(&brackets, |_| Ok(true)).unwrap());
    }

    #[test]
    fn a_space_too_small_for_the_trials_is_refused() {
        let mut search = halving_search(3, 3, 1);
        search.space = [("ppo.update_epochs".to_string(), Dimension::Int([1, 2]))].into();
        let mut seen = BTreeSet::new();
        let error = search
            .draw(&search.brackets(9), |v| {
                Ok(seen.insert(v["ppo.update_epochs"].as_i64().unwrap()))
            })
            .unwrap_err();
        assert!(error.to_string().contains("too few configs"), "{error}");
    }

    fn keys(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("{:02}", n - i)).collect()
    }

    #[test]
    fn a_rung_waits_for_every_trial_then_promotes_the_best_with_ties_to_the_smaller_key() {
        let search = halving_search(4, 2, 2);
        let brackets = search.brackets(4);
        let trials = search.draw(&brackets, |_| Ok(true)).unwrap();
        let keys = keys(4); // trial 0 has the largest key, trial 3 the smallest
        let scores = [5.0, 7.0, 7.0, 1.0];
        let mut progress = vec![Progress::Paused { reached: 2 }; 4];
        progress[3] = Progress::Pending;
        let d = decide(&brackets, &trials, &keys, &progress, Goal::Max, |t, _| {
            Some(scores[t])
        });
        assert_eq!(d.rungs.len(), 1);
        assert!(!d.rungs[0].decided, "one trial has not reached the rung");
        assert_eq!(d.targets, vec![2; 4]);

        progress[3] = Progress::Paused { reached: 3 };
        let d = decide(&brackets, &trials, &keys, &progress, Goal::Max, |t, _| {
            Some(scores[t])
        });
        assert!(d.rungs[0].decided);
        // 7 and 7 tie: trial 2's key ("02") is smaller than trial 1's ("03").
        assert_eq!(d.rungs[0].trials, vec![2, 1, 0, 3]);
        assert_eq!(d.rungs[0].promoted, 2);
        assert_eq!(d.targets, vec![2, 4, 4, 2]);
        let d = decide(&brackets, &trials, &keys, &progress, Goal::Min, |t, _| {
            Some(scores[t])
        });
        assert_eq!(d.rungs[0].trials, vec![3, 0, 2, 1]);
    }

    #[test]
    fn a_failed_trial_ranks_last_and_is_never_promoted() {
        let search = halving_search(2, 2, 2);
        let brackets = search.brackets(4);
        let trials = search.draw(&brackets, |_| Ok(true)).unwrap();
        let progress = [Progress::Failed, Progress::Paused { reached: 2 }];
        let d = decide(
            &brackets,
            &trials,
            &keys(2),
            &progress,
            Goal::Max,
            |_, _| Some(-1e9),
        );
        assert_eq!(d.rungs[0].trials, vec![1, 0]);
        assert_eq!(d.targets, vec![2, 4]);
        let both_failed = [Progress::Failed, Progress::Failed];
        let d = decide(
            &brackets,
            &trials,
            &keys(2),
            &both_failed,
            Goal::Max,
            |_, _| None,
        );
        assert_eq!(d.rungs[0].promoted, 0);
        assert!(d.finished(&brackets) || d.rungs.len() == 1);
    }

    #[test]
    fn a_rung_scores_the_last_episodes_within_its_budget() {
        let episodes: Vec<(u64, f64, bool)> = (0..10)
            .map(|i| (100 * (i + 1), i as f64, i % 2 == 0))
            .collect();
        let last3 = Metric {
            last: 3,
            ..Metric::default()
        };
        assert_eq!(
            rung_score(&episodes, BudgetUnit::Episodes, 5, &last3),
            Some(3.0)
        );
        assert_eq!(
            rung_score(&episodes, BudgetUnit::EnvSteps, 550, &last3),
            Some(3.0)
        );
        let success = Metric {
            score: Score::Success,
            last: 4,
            goal: Goal::Max,
        };
        assert_eq!(
            rung_score(&episodes, BudgetUnit::Episodes, 4, &success),
            Some(0.5)
        );
        assert_eq!(
            rung_score(&episodes, BudgetUnit::EnvSteps, 50, &last3),
            None
        );
    }
}
