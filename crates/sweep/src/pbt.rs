//! Population-based training: a search method (`"method": {"pbt": {…}}`) whose members
//! train in generations and, at each generation's end, the worst copy the best.
//!
//! ```json
//! "method": {"pbt": {"population": 8, "generation": 100, "fraction": 0.25,
//!                    "perturb": [0.8, 1.25], "resample": 0.25}}
//! ```
//!
//! Member m's first *segment* is an ordinary trial: the base config with values drawn
//! from the space, its key that config's. Every member runs to the generation's end and
//! pauses there (at its first checkpoint past it, like a rung of successive halving).
//! When every member has reached it, the members are ranked by the metric at that budget
//! (ties to the smaller key, failed members last). Each of the bottom `fraction`, best
//! first, draws a member of the top `fraction` and starts a new segment: the top
//! member's checkpoint (weights, optimiser state, normalisers, env and RNG state, and
//! its events so far) under that member's values perturbed. The others continue their
//! segment. A segment is a job whose key names its config, the segment it continues and
//! where; its rows are its whole lineage's, so a member's curve is read from its last
//! segment alone.
//!
//! **Invariant:** as for rungs, a generation is decided only when all members reached
//! its end, from the stored rows alone, and its draws come from the search seed's
//! stream for that generation. The lineage table (`Store::set_lineage`) is written from
//! these decisions each time, never read back to make them.

use crate::config::ConfigError;
use crate::manifest::{Job, SearchPlan, bytes_key, job_key};
use crate::search::{
    Bracket, BudgetUnit, Dimension, Progress, Search, best_first, readable, rung_score,
};
use farm_sim::rng::{self, Purpose};
use rand::Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// The `pbt` method's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pbt {
    /// Members trained at once.
    pub population: usize,
    /// A generation's length, in the search's budget unit.
    pub generation: u64,
    /// The share of the population that is "top" and "bottom" at a generation's end.
    #[serde(default = "default_fraction")]
    pub fraction: f64,
    /// A continuous or integer value is multiplied by one of these, drawn.
    #[serde(default = "default_perturb")]
    pub perturb: [f64; 2],
    /// The chance that a value is drawn afresh from its space instead (a choice's only
    /// way to change).
    #[serde(default = "default_resample")]
    pub resample: f64,
}

fn default_fraction() -> f64 {
    0.25
}

fn default_perturb() -> [f64; 2] {
    [0.8, 1.25]
}

fn default_resample() -> f64 {
    0.25
}

impl Pbt {
    /// Checks the settings against the full budget, naming the field at fault.
    pub(crate) fn validate(&self, max_budget: u64) -> Result<(), ConfigError> {
        let at = |field: &str, message: String| {
            ConfigError::new(format!("search.method.pbt.{field}"), message)
        };
        if self.population < 2 {
            return Err(at(
                "population",
                format!("needs at least 2 members, got {}", self.population),
            ));
        }
        if self.population > 10_000 {
            return Err(at("population", "at most 10000 members".into()));
        }
        if self.generation == 0 || self.generation >= max_budget {
            return Err(at(
                "generation",
                format!(
                    "must be at least 1 and below the full budget ({max_budget}), got {}",
                    self.generation
                ),
            ));
        }
        if max_budget / self.generation > 1000 {
            return Err(at(
                "generation",
                format!(
                    "at most 1000 generations; {} makes {}",
                    self.generation,
                    max_budget / self.generation
                ),
            ));
        }
        if !(self.fraction > 0.0 && self.fraction <= 0.5) {
            return Err(at(
                "fraction",
                format!("must be in (0, 0.5], got {}", self.fraction),
            ));
        }
        if !self.perturb.iter().all(|f| f.is_finite() && *f > 0.0) {
            return Err(at(
                "perturb",
                format!("factors must be positive, got {:?}", self.perturb),
            ));
        }
        if !(0.0..=1.0).contains(&self.resample) {
            return Err(at(
                "resample",
                format!("must be in [0, 1], got {}", self.resample),
            ));
        }
        Ok(())
    }

    /// The generations as one bracket: every member in each, ending at `generation`,
    /// twice that, … and the full budget last.
    pub(crate) fn generations(&self, max_budget: u64) -> Bracket {
        let mut budgets: Vec<u64> = (1..)
            .map(|g| g * self.generation)
            .take_while(|&b| b < max_budget)
            .collect();
        budgets.push(max_budget);
        Bracket {
            index: 0,
            trials: self.population,
            sizes: vec![self.population; budgets.len()],
            budgets,
        }
    }

    /// Members on each side: `fraction` of the population, at least one.
    fn quantile(&self) -> usize {
        ((self.population as f64 * self.fraction) as usize).clamp(1, self.population / 2)
    }
}

/// One stretch of a member's training under one set of values.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// The member it belongs to.
    pub member: usize,
    /// The generation it starts in.
    pub generation: usize,
    /// Its job (key and config).
    pub job: Job,
    /// The member and segment (index into [`Population::segments`]) whose checkpoint it
    /// starts from, or `None` for a member's first segment.
    pub parent: Option<(usize, usize)>,
}

/// One generation as decided so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Generation {
    /// Its end, in the search's unit.
    pub end: u64,
    /// Each member's segment in it (index into [`Population::segments`]).
    pub segments: Vec<usize>,
    /// Each member's score at its end (`None`: not reached yet, or failed).
    pub scores: Vec<Option<f64>>,
    /// Whether every member reached its end.
    pub decided: bool,
    /// Members best first, once decided.
    pub order: Vec<usize>,
}

/// A PBT search's state: every segment made so far and every generation opened.
#[derive(Debug, Clone, PartialEq)]
pub struct Population {
    pub segments: Vec<Segment>,
    pub generations: Vec<Generation>,
}

impl Population {
    /// Whether the last generation is decided: every member ran to the full budget.
    pub fn finished(&self, plan: &SearchPlan) -> bool {
        self.generations.len() == plan.brackets[0].budgets.len()
            && self.generations.last().is_some_and(|g| g.decided)
    }

    /// The budget each segment may run to: the end of the last generation it is in.
    pub fn targets(&self) -> Vec<u64> {
        let mut targets = vec![0; self.segments.len()];
        for generation in &self.generations {
            for &s in &generation.segments {
                targets[s] = generation.end;
            }
        }
        targets
    }

    /// Every segment's job, first segments first (the manifest's trials), then in the
    /// order they were made.
    pub fn jobs(&self) -> Vec<Job> {
        self.segments.iter().map(|s| s.job.clone()).collect()
    }

    /// The best member at the end (its last segment), once finished.
    pub fn winner(&self, plan: &SearchPlan) -> Option<usize> {
        self.finished(plan)
            .then(|| self.generations.last()?.order.first().copied())
            .flatten()
    }

    /// The segments `segment`'s weights come from, first to last: a copy goes on from
    /// its parent's weights, so the values they trained under are these segments' in
    /// turn, each from the generation it starts in.
    pub fn ancestry(&self, segment: usize) -> Vec<usize> {
        let mut chain = vec![segment];
        while let Some((_, parent)) = self.segments[*chain.last().expect("one")].parent {
            chain.push(parent);
        }
        chain.reverse();
        chain
    }

    /// What trains `segment`'s weights again in one run: its first ancestor's searched
    /// values (`set`, dotted paths) and a `schedule` change to each later ancestor's
    /// values where that ancestor starts. On the search's seed the run stores that
    /// segment's rows; on other seeds it tries the schedule PBT grew. `None` for a
    /// search in env steps, since a schedule's points are episodes.
    pub fn replay(&self, plan: &SearchPlan, segment: usize) -> Option<Value> {
        if plan.search.budget != BudgetUnit::Episodes {
            return None;
        }
        let chain = self.ancestry(segment);
        let values = |s: usize| -> serde_json::Map<String, Value> {
            self.segments[s]
                .job
                .axes
                .iter()
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect()
        };
        let schedule: Vec<Value> = chain[1..]
            .iter()
            .map(|&s| {
                let start = plan.brackets[0].budgets[self.segments[s].generation - 1];
                serde_json::json!({"episodes": start, "set": values(s)})
            })
            .collect();
        Some(serde_json::json!({"set": values(chain[0]), "schedule": schedule}))
    }
}

/// The key of a segment that continues `parent`'s at `start` with `config`'s values:
/// never a plain job's key, since its rows are not those of a run of `config` alone.
pub fn segment_key(parent_key: &str, member: usize, generation: usize, config_key: &str) -> String {
    bytes_key(format!("pbt segment: member {member}, generation {generation}, continues {parent_key}, config {config_key}").as_bytes())
}

/// The decisions of a PBT search, given where each segment stands (`progress(key)`) and
/// its score at a budget (`score(key, budget)`, asked only of segments that reached it
/// and did not fail).
pub fn decide(
    plan: &SearchPlan,
    mut progress: impl FnMut(&str) -> Progress,
    mut score: impl FnMut(&str, u64) -> Option<f64>,
) -> Result<Population, ConfigError> {
    let crate::search::Method::Pbt(pbt) = &plan.search.method else {
        return Err(ConfigError::new("search.method", "not a PBT search"));
    };
    let mut segments: Vec<Segment> = plan
        .jobs
        .iter()
        .enumerate()
        .map(|(member, job)| Segment {
            member,
            generation: 0,
            job: job.clone(),
            parent: None,
        })
        .collect();
    let mut values: Vec<BTreeMap<String, Value>> =
        plan.trials.iter().map(|t| t.values.clone()).collect();
    let mut current: Vec<usize> = (0..segments.len()).collect();
    let mut generations = Vec::new();
    let ends = &plan.brackets[0].budgets;
    for (g, &end) in ends.iter().enumerate() {
        let states: Vec<Progress> = current
            .iter()
            .map(|&s| progress(&segments[s].job.key))
            .collect();
        let decided = states.iter().all(|p| p.reached(end));
        let scores: Vec<Option<f64>> = current
            .iter()
            .zip(&states)
            .map(|(&s, p)| match p {
                Progress::Failed => None,
                p if p.reached(end) => score(&segments[s].job.key, end),
                _ => None,
            })
            .collect();
        let mut generation = Generation {
            end,
            segments: current.clone(),
            scores: scores.clone(),
            decided,
            order: Vec::new(),
        };
        if !decided {
            generations.push(generation);
            break;
        }
        let keys: Vec<String> = current
            .iter()
            .map(|&s| segments[s].job.key.clone())
            .collect();
        let scored: Vec<(usize, f64)> = scores
            .iter()
            .enumerate()
            .filter_map(|(m, s)| s.map(|s| (m, s)))
            .collect();
        let ranked = scored.len();
        let mut order = best_first(scored, plan.search.metric.goal, &keys);
        let mut unscored: Vec<usize> = (0..current.len()).filter(|m| !order.contains(m)).collect();
        unscored.sort_by(|a, b| keys[*a].cmp(&keys[*b]));
        order.extend(unscored);
        generation.order = order.clone();
        generations.push(generation);
        if g + 1 == ends.len() {
            break;
        }
        // Exploit and explore: the bottom copies a top member drawn from this
        // generation's stream, then perturbs that member's values.
        let n = pbt.quantile().min(ranked);
        let top = &order[..n];
        let bottom = &order[order.len() - n..];
        let mut stream = rng::substream(plan.search.seed, Purpose::Search, g as u64 + 1);
        for &loser in bottom {
            let parent = top[(unit(&mut stream) * n as f64) as usize % n];
            let new_values = explore(&plan.search, pbt, &values[parent], &mut stream);
            let config = crate::algo::RunConfig::resolve(&Search::apply(&plan.base, &new_values))
                .map_err(|e| {
                ConfigError::new(
                    e.path.clone(),
                    format!("{} (PBT member {loser}, generation {})", e.message, g + 1),
                )
            })?;
            let parent_segment = current[parent];
            let key = segment_key(
                &segments[parent_segment].job.key,
                loser,
                g + 1,
                &job_key(&config),
            );
            segments.push(Segment {
                member: loser,
                generation: g + 1,
                job: Job {
                    key,
                    variant: None,
                    axes: new_values.clone(),
                    config,
                },
                parent: Some((parent, parent_segment)),
            });
            values[loser] = new_values;
            current[loser] = segments.len() - 1;
        }
    }
    Ok(Population {
        segments,
        generations,
    })
}

/// A uniform in [0, 1) from the top 53 bits: the same on every platform.
fn unit(stream: &mut impl Rng) -> f64 {
    (stream.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A parent's values perturbed, field by field in path order: drawn afresh with chance
/// `resample`, else a number times one of the two factors, kept within its range (an
/// integer moves by at least one step); a choice is only ever drawn afresh.
fn explore(
    search: &Search,
    pbt: &Pbt,
    parent: &BTreeMap<String, Value>,
    stream: &mut impl Rng,
) -> BTreeMap<String, Value> {
    search
        .space
        .iter()
        .map(|(path, dimension)| {
            let resample = unit(stream) < pbt.resample;
            let factor = pbt.perturb[usize::from(unit(stream) >= 0.5)];
            let old = &parent[path];
            let value = if resample {
                dimension.draw(stream)
            } else {
                match dimension {
                    Dimension::LogUniform([lo, hi]) | Dimension::Uniform([lo, hi]) => {
                        let x = old.as_f64().unwrap_or(*lo);
                        Value::from(readable((x * factor).clamp(*lo, *hi)))
                    }
                    Dimension::Int([lo, hi]) => {
                        let x = old.as_i64().unwrap_or(*lo);
                        let scaled = (x as f64 * factor).round() as i64;
                        let moved = if scaled == x {
                            if factor > 1.0 { x + 1 } else { x - 1 }
                        } else {
                            scaled
                        };
                        Value::from(moved.clamp(*lo, *hi))
                    }
                    Dimension::Choice(_) => old.clone(),
                }
            };
            (path.clone(), value)
        })
        .collect()
}

/// A PBT sweep's decisions from what `store` holds now.
pub fn read_population(
    store: &crate::store::Store,
    plan: &SearchPlan,
) -> Result<Population, ReadError> {
    // Decide, read the segments it made, decide again: each pass opens at most one more
    // generation, so this ends within the generation count.
    let unit = plan.search.budget;
    let metric = &plan.search.metric;
    let mut known: BTreeMap<String, (Progress, Option<crate::search::ScoredEpisodes>)> =
        BTreeMap::new();
    loop {
        let population = decide(
            plan,
            |key| known.get(key).map_or(Progress::Pending, |k| k.0),
            |key, budget| {
                known
                    .get(key)
                    .and_then(|k| k.1.as_ref())
                    .and_then(|e| rung_score(e, unit, budget, metric))
            },
        )?;
        let unread: Vec<String> = population
            .segments
            .iter()
            .map(|s| s.job.key.clone())
            .filter(|k| !known.contains_key(k))
            .collect();
        if unread.is_empty() {
            return Ok(population);
        }
        let (progress, mut episodes) = crate::search::read_progress(store, &unread, unit, false)?;
        for (i, (key, p)) in unread.into_iter().zip(progress).enumerate() {
            known.insert(key, (p, episodes.remove(&i)));
        }
    }
}

/// Why a PBT search's decisions could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// The lineage rows of a population as decided: every member in every generation
/// opened, with the member it copied at that generation's start and its score at the
/// end once decided.
pub fn lineage(population: &Population) -> Vec<crate::store::LineageRow> {
    let mut rows = Vec::new();
    for (g, generation) in population.generations.iter().enumerate() {
        for (member, &s) in generation.segments.iter().enumerate() {
            let segment = &population.segments[s];
            let parent = segment
                .parent
                .filter(|_| segment.generation == g)
                .map(|(m, p)| (m, population.segments[p].job.key.clone()));
            rows.push(crate::store::LineageRow {
                member,
                generation: g,
                key: segment.job.key.clone(),
                parent,
                score: generation.scores[member].filter(|_| generation.decided),
            });
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::Manifest;

    fn plan(population: usize, generations: u64) -> SearchPlan {
        let text = format!(
            r#"{{"name": "pbt", "base": {{"algorithm": "ppo", "env": {{"kind": "pendulum"}},
                "budget": {{"episodes": {}}}}},
                "search": {{"space": {{"ppo.learning_rate": {{"log_uniform": [1e-5, 1e-1]}},
                                      "ppo.update_epochs": {{"int": [1, 20]}}}},
                           "method": {{"pbt": {{"population": {population}, "generation": 100}}}},
                           "seed": 7}}}}"#,
            100 * generations
        );
        Manifest::parse(&text)
            .unwrap()
            .search_plan()
            .unwrap()
            .unwrap()
    }

    /// A synthetic objective with a known optimum: the closer the step size to 1e-3 (in
    /// decades), the better; no learner runs.
    fn objective(population: &[Segment], key: &str) -> f64 {
        let segment = population.iter().find(|s| s.job.key == key).unwrap();
        let lr = segment.job.axes["ppo.learning_rate"].as_f64().unwrap();
        -(farm_sim::math::log10(lr) + 3.0).abs()
    }

    /// Decides with every segment at `reached` and scored by the objective (as of the
    /// segments known, deciding until nothing new appears, as `read_population` does).
    fn decide_all(plan: &SearchPlan, reached: u64) -> Population {
        let mut known: Vec<Segment> = Vec::new();
        loop {
            let population = decide(
                plan,
                |key| {
                    if known.iter().any(|s| s.job.key == key) {
                        Progress::Paused { reached }
                    } else {
                        Progress::Pending
                    }
                },
                |key, _| Some(objective(&known, key)),
            )
            .unwrap();
            if population.segments.len() == known.len() {
                return population;
            }
            known = population.segments.clone();
        }
    }

    #[test]
    fn the_bottom_copies_the_top_with_values_perturbed_within_the_space() {
        let plan = plan(8, 5);
        let population = decide_all(&plan, u64::MAX);
        assert!(population.finished(&plan));
        assert_eq!(population, decide_all(&plan, u64::MAX), "deterministic");
        assert_eq!(population.generations.len(), 5);
        // Two of eight copy at each of four boundaries.
        assert_eq!(population.segments.len(), 8 + 2 * 4);
        let (mut perturbed, mut copies) = (0, 0);
        for (g, generation) in population.generations.iter().enumerate().skip(1) {
            let before = &population.generations[g - 1];
            let top = &before.order[..2];
            for (member, &s) in generation.segments.iter().enumerate() {
                let segment = &population.segments[s];
                if segment.generation != g {
                    assert_eq!(s, before.segments[member], "the others go on");
                    continue;
                }
                assert!(
                    before.order[6..].contains(&member),
                    "only the bottom copies"
                );
                let (parent, parent_segment) = segment.parent.unwrap();
                assert!(top.contains(&parent));
                assert_eq!(parent_segment, before.segments[parent]);
                let old = &population.segments[parent_segment].job.axes;
                let lr = segment.job.axes["ppo.learning_rate"].as_f64().unwrap();
                let ratio = lr / old["ppo.learning_rate"].as_f64().unwrap();
                assert!((1e-5..=1e-1).contains(&lr), "{lr}");
                // Perturbed by a factor, or (a quarter of the time) drawn afresh.
                if [0.8, 1.25].iter().any(|f| (ratio / f - 1.0).abs() < 1e-4) {
                    perturbed += 1;
                }
                copies += 1;
                let epochs = segment.job.axes["ppo.update_epochs"].as_i64().unwrap();
                assert!((1..=20).contains(&epochs));
                assert_ne!(
                    segment.job.key,
                    job_key(&segment.job.config),
                    "a segment's key is its own"
                );
            }
        }
        assert!(2 * perturbed >= copies, "{perturbed} of {copies} perturbed");
        // A segment runs to the end of the last generation it is in: the last
        // generation's to the full budget, a replaced one to where it was replaced.
        let targets = population.targets();
        for (s, &target) in targets.iter().enumerate() {
            let last = population
                .generations
                .iter()
                .rposition(|g| g.segments.contains(&s))
                .unwrap();
            assert_eq!(target, 100 * (last as u64 + 1), "segment {s}");
        }
    }

    #[test]
    fn an_open_generation_opens_nothing_after_it() {
        let plan = plan(4, 3);
        let first = decide(
            &plan,
            |key| {
                if key == plan.jobs[3].key {
                    Progress::Pending
                } else {
                    Progress::Paused { reached: 100 }
                }
            },
            |_, _| Some(0.0),
        )
        .unwrap();
        assert_eq!(first.generations.len(), 1);
        assert!(!first.generations[0].decided);
        assert_eq!(first.segments.len(), 4);
        assert_eq!(first.targets(), vec![100; 4]);
        assert!(!first.finished(&plan));
    }

    #[test]
    fn pbt_moves_its_population_toward_a_known_optimum() {
        let plan = plan(8, 30);
        let population = decide_all(&plan, u64::MAX);
        let distance = |generation: &Generation| -> Vec<f64> {
            let mut d: Vec<f64> = generation.scores.iter().map(|s| -s.unwrap()).collect();
            d.sort_by(f64::total_cmp);
            d
        };
        let start = distance(&population.generations[0]);
        let end = distance(population.generations.last().unwrap());
        // The median member ends nearer the optimum than the median starts, and the best
        // within a factor 1.5 of it.
        assert!(end[4] < start[4], "{start:?} → {end:?}");
        assert!(end[0] < farm_sim::math::log10(1.5), "{end:?}");
    }
}
