//! What `farm status` and `farm report --search` show of a search: its rungs, every
//! trial with the budget it got and where it stopped, the winner, and the compute spent
//! against running every trial to the full budget.

use crate::farm::manifest::SearchPlan;
use crate::farm::pbt::Population;
use crate::farm::search::{self, Decisions, Method, Progress};
use crate::farm::store::Store;
use anyhow::Result;
use serde::Serialize;
use serde_json::{Map, Value};
use std::io::Write;

/// A search sweep as the store holds it now.
pub struct SearchView {
    pub plan: SearchPlan,
    pub decisions: Decisions,
    pub progress: Vec<Progress>,
    /// A PBT search's members and generations (its trials are the first segments).
    pub population: Option<Population>,
    /// Whether each trial is running now.
    pub running: Vec<bool>,
}

/// The search of `sweep`, if its stored manifest has one.
pub fn view(store: &Store, sweep: &str) -> Result<Option<SearchView>> {
    let Some(plan) = search::stored_plan(store, sweep)? else {
        return Ok(None);
    };
    // A PBT search is read as generations; rungs would say nothing of it.
    let (decisions, progress, population) = match plan.search.method {
        Method::Pbt(_) => {
            let trials = plan.trials.len();
            let none = Decisions {
                rungs: Vec::new(),
                targets: vec![0; trials],
            };
            let population = crate::farm::pbt::read_population(store, &plan)?;
            (none, vec![Progress::Pending; trials], Some(population))
        }
        _ => {
            let (decisions, progress) = search::read_decisions_as_stored(store, &plan)?;
            (decisions, progress, None)
        }
    };
    let statuses = store.statuses()?;
    let running = plan
        .jobs
        .iter()
        .map(|j| statuses.get(&j.key).map(String::as_str) == Some("running"))
        .collect();
    Ok(Some(SearchView {
        plan,
        decisions,
        progress,
        population,
        running,
    }))
}

/// One generation of a PBT search, as a table row.
#[derive(Debug, Default, Serialize)]
pub struct GenerationRow {
    pub generation: usize,
    pub end: u64,
    pub reached: usize,
    pub decided: bool,
    pub best: Option<f64>,
    pub best_member: Option<usize>,
    pub copied: usize,
}

/// One rung of a bracket, as a table row.
#[derive(Debug, Default, Serialize)]
pub struct RungRow {
    pub bracket: usize,
    pub rung: usize,
    pub budget: u64,
    pub trials: usize,
    pub reached: usize,
    pub decided: bool,
    pub promoted: usize,
    pub best: Option<f64>,
    pub best_trial: Option<usize>,
}

impl SearchView {
    fn method(&self) -> String {
        match &self.plan.search.method {
            Method::SuccessiveHalving {
                trials,
                eta,
                min_budget,
            } => format!("successive halving, {trials} trials, η = {eta}, first rung {min_budget}"),
            Method::Hyperband { eta, min_budget } => format!(
                "Hyperband, {} brackets, {} trials, η = {eta}, smallest rung {min_budget}",
                self.plan.brackets.len(),
                self.plan.trials.len()
            ),
            Method::Pbt(pbt) => format!(
                "PBT, {} members, generations of {} {} ({} in all), the bottom and top {} % exploit and explore (factors {} and {}, resampling {} %)",
                pbt.population,
                pbt.generation,
                self.unit(),
                self.plan.brackets[0].budgets.len(),
                pbt.fraction * 100.0,
                pbt.perturb[0],
                pbt.perturb[1],
                pbt.resample * 100.0
            ),
        }
    }

    /// A PBT search's generations opened so far, and those to come.
    pub fn generations(&self, population: &Population) -> Vec<GenerationRow> {
        self.plan.brackets[0]
            .budgets
            .iter()
            .enumerate()
            .map(|(g, &end)| match population.generations.get(g) {
                Some(generation) => {
                    let best = generation
                        .order
                        .first()
                        .and_then(|&m| generation.scores[m].map(|s| (m, s)));
                    GenerationRow {
                        generation: g,
                        end,
                        reached: generation.scores.iter().filter(|s| s.is_some()).count(),
                        decided: generation.decided,
                        best: best.map(|b| b.1),
                        best_member: best.map(|b| b.0),
                        copied: population
                            .segments
                            .iter()
                            .filter(|s| s.generation == g + 1)
                            .count(),
                    }
                }
                None => GenerationRow {
                    generation: g,
                    end,
                    ..GenerationRow::default()
                },
            })
            .collect()
    }

    /// Every member in every generation opened: its segment, values, score and the
    /// member it copied at the generation's start.
    pub fn lineage(&self, population: &Population) -> Vec<Value> {
        let mut rows = Vec::new();
        for row in crate::farm::pbt::lineage(population) {
            let segment = population
                .segments
                .iter()
                .find(|s| s.job.key == row.key)
                .expect("a lineage row names a segment");
            let mut out = Map::new();
            out.insert("member".into(), row.member.into());
            out.insert("generation".into(), row.generation.into());
            out.insert("segment".into(), row.key[..12].into());
            for (path, value) in &segment.job.axes {
                out.insert(path.clone(), value.clone());
            }
            out.insert("score".into(), row.score.into());
            out.insert(
                "copied".into(),
                row.parent
                    .map_or(Value::Null, |(m, _)| format!("member {m}").into()),
            );
            rows.push(Value::Object(out));
        }
        rows
    }

    fn pbt_status_lines(
        &self,
        population: &Population,
        stored: &std::collections::BTreeMap<&str, u64>,
        out: &mut impl Write,
    ) -> std::io::Result<()> {
        writeln!(
            out,
            "  search: {}; budgets in {}",
            self.method(),
            self.unit()
        )?;
        for g in self.generations(population) {
            let state = if g.decided {
                format!("decided, {} member(s) copied a top member", g.copied)
            } else if g.reached > 0 || population.generations.len() > g.generation {
                "open".to_string()
            } else {
                "to come".to_string()
            };
            writeln!(
                out,
                "    generation {} (to {}): {} of {} reached its end; {state}",
                g.generation,
                g.end,
                g.reached,
                self.plan.trials.len()
            )?;
        }
        self.progress_line(stored, out)
    }

    fn pbt_report(
        &self,
        population: &Population,
        out: &mut impl Write,
        markdown: bool,
    ) -> Result<()> {
        let generations = self.generations(population);
        super::report_cmd::write_table(
            out,
            &crate::report::tables::objects(&generations),
            &crate::report::tables::header::<GenerationRow>(),
            markdown,
            &[],
        )?;
        writeln!(out)?;
        let mut columns: Vec<String> = vec!["member".into(), "generation".into(), "segment".into()];
        columns.extend(self.plan.search.space.keys().cloned());
        columns.extend(["score".into(), "copied".into()]);
        let as_written: Vec<String> = self.plan.search.space.keys().cloned().collect();
        super::report_cmd::write_table(
            out,
            &self.lineage(population),
            &columns,
            markdown,
            &as_written,
        )?;
        writeln!(out)?;
        match population.winner(&self.plan) {
            Some(m) => {
                let last = population.generations.last().expect("finished");
                let segment = &population.segments[last.segments[m]];
                let schedule: Vec<String> = weights_history(population, last.segments[m])
                    .into_iter()
                    .map(|(g, member, values)| {
                        let values: Vec<String> =
                            values.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                        match g {
                            0 => format!("from the start (member {member}) {}", values.join(", ")),
                            _ => format!(
                                "from generation {g} (member {member}) {}",
                                values.join(", ")
                            ),
                        }
                    })
                    .collect();
                writeln!(
                    out,
                    "Winner: member {m} (segment {}), score {} at the full budget; its weights trained under: {} (`--format json` gives this schedule as a run config, `replay`).",
                    &segment.job.key[..12],
                    last.scores[m].map_or("none".into(), |s| format!("{s:.4}")),
                    schedule.join("; ")
                )?;
            }
            None => writeln!(out, "No winner yet: a generation is still open.")?,
        }
        writeln!(
            out,
            "Compute: every member trains to the full budget, {} {} each ({} in all, as {} full runs); PBT stops no member early.",
            self.plan.max_budget,
            self.unit(),
            self.plan.max_budget * self.plan.trials.len() as u64,
            self.plan.trials.len()
        )?;
        Ok(())
    }

    /// What the search gave trial `t`: the budget of the highest rung it entered. Its
    /// stored rows may go further (to the next checkpoint, or because another sweep of
    /// the store ran the same key on), and are not this search's spending.
    fn budget_given(&self, t: usize) -> u64 {
        self.decisions.targets[t]
    }

    fn unit(&self) -> &'static str {
        self.plan.search.budget.as_str()
    }

    /// Every rung opened so far, and those not yet opened (no trials).
    pub fn rungs(&self) -> Vec<RungRow> {
        let mut rows = Vec::new();
        for bracket in &self.plan.brackets {
            for (index, (&budget, &size)) in bracket.budgets.iter().zip(&bracket.sizes).enumerate()
            {
                let opened = self
                    .decisions
                    .rungs
                    .iter()
                    .find(|r| r.bracket == bracket.index && r.index == index);
                let row = match opened {
                    Some(r) => {
                        let best = r
                            .trials
                            .iter()
                            .zip(&r.scores)
                            .filter_map(|(&t, s)| s.map(|s| (t, s)))
                            .next()
                            .filter(|_| r.decided);
                        RungRow {
                            bracket: bracket.index,
                            rung: index,
                            budget,
                            trials: r.trials.len(),
                            reached: r.scores.iter().filter(|s| s.is_some()).count(),
                            decided: r.decided,
                            promoted: r.promoted,
                            best: best.map(|b| b.1),
                            best_trial: best.map(|b| b.0),
                        }
                    }
                    None => RungRow {
                        bracket: bracket.index,
                        rung: index,
                        budget,
                        trials: size,
                        ..RungRow::default()
                    },
                };
                rows.push(row);
            }
        }
        rows
    }

    /// One row per trial: its values, how far it ran, where it stopped and its last score.
    pub fn trials(&self) -> Vec<Value> {
        let winner = self.winner();
        (0..self.plan.trials.len())
            .map(|t| {
                let mut row = Map::new();
                row.insert("trial".into(), t.into());
                row.insert("bracket".into(), self.plan.trials[t].bracket.into());
                row.insert("key".into(), self.plan.jobs[t].key[..12].into());
                for (path, value) in &self.plan.trials[t].values {
                    row.insert(path.clone(), value.clone());
                }
                row.insert("budget".into(), self.budget_given(t).into());
                let last = self
                    .decisions
                    .rungs
                    .iter()
                    .rev()
                    .find_map(|r| r.trials.iter().position(|&x| x == t).map(|i| (r, i)));
                let (rung, score) =
                    last.map_or((None, None), |(r, i)| (Some(r.index), r.scores[i]));
                // The search's decision first: in a store shared with other sweeps, a
                // trial it stopped may have been run on to the end by another.
                let full = self.plan.max_budget;
                let state = match (self.progress[t], last) {
                    (Progress::Failed, _) => "failed".to_string(),
                    _ if winner == Some(t) => "winner".to_string(),
                    (_, Some((r, i))) if r.decided && i >= r.promoted && r.budget < full => {
                        format!("stopped at rung {}", r.index)
                    }
                    (_, Some((r, _))) if r.decided && r.budget == full => {
                        "ran to the full budget".to_string()
                    }
                    _ if self.running[t] => "running".to_string(),
                    // At the full budget before the last rung is decided.
                    (Progress::Done, _) => "ran to the full budget".to_string(),
                    (Progress::Paused { .. }, _) => "waiting for its rung".to_string(),
                    _ => "to run".to_string(),
                };
                row.insert("rung".into(), rung.into());
                row.insert("score".into(), score.into());
                row.insert("state".into(), state.into());
                Value::Object(row)
            })
            .collect()
    }

    /// Trial `t`'s score at the last rung it entered.
    fn last_score(&self, t: usize) -> Option<f64> {
        self.decisions
            .rungs
            .iter()
            .rev()
            .find_map(|r| r.trials.iter().position(|&x| x == t).map(|i| r.scores[i]))
            .flatten()
    }

    /// `farm report --search --format json`: what the text says, as one object, with
    /// whole keys.
    pub fn report_json(&self, sweep: &str) -> Value {
        let metric = &self.plan.search.metric;
        let mut out = Map::new();
        out.insert("sweep".into(), sweep.into());
        out.insert("method".into(), self.method().into());
        out.insert(
            "metric".into(),
            serde_json::json!({
                "score": match metric.score {
                    search::Score::Return => "return",
                    search::Score::Success => "success",
                },
                "last": metric.last,
                "goal": match metric.goal {
                    search::Goal::Max => "max",
                    search::Goal::Min => "min",
                },
            }),
        );
        out.insert("budget_unit".into(), self.unit().into());
        out.insert("full_budget".into(), self.plan.max_budget.into());
        let whole_key = |mut row: Value, field: &str, key: &str| {
            row[field] = key.into();
            row
        };
        if let Some(population) = &self.population {
            out.insert(
                "generations".into(),
                crate::report::tables::objects(&self.generations(population)).into(),
            );
            let lineage: Vec<Value> = self
                .lineage(population)
                .into_iter()
                .zip(crate::farm::pbt::lineage(population))
                .map(|(row, stored)| whole_key(row, "segment", &stored.key))
                .collect();
            out.insert("lineage".into(), lineage.into());
            let winner = population.winner(&self.plan).map(|m| {
                let last = population.generations.last().expect("finished");
                let history: Vec<Value> = weights_history(population, last.segments[m])
                    .into_iter()
                    .map(|(g, member, values)| {
                        serde_json::json!({"generation": g, "member": member, "values": values})
                    })
                    .collect();
                serde_json::json!({
                    "member": m,
                    "segment": population.segments[last.segments[m]].job.key,
                    "score": last.scores[m],
                    "history": history,
                    "replay": population.replay(&self.plan, last.segments[m]),
                })
            });
            out.insert("winner".into(), winner.into());
            let runs = self.plan.trials.len() as u64;
            out.insert(
                "compute".into(),
                serde_json::json!({"given": self.plan.max_budget * runs, "full_runs": runs}),
            );
        } else {
            out.insert(
                "rungs".into(),
                crate::report::tables::objects(&self.rungs()).into(),
            );
            let trials: Vec<Value> = self
                .trials()
                .into_iter()
                .zip(&self.plan.jobs)
                .map(|(row, job)| whole_key(row, "key", &job.key))
                .collect();
            out.insert("trials".into(), trials.into());
            let winner = self.winner().map(|t| {
                serde_json::json!({
                    "trial": t,
                    "key": self.plan.jobs[t].key,
                    "values": self.plan.trials[t].values,
                    "score": self.last_score(t),
                })
            });
            out.insert("winner".into(), winner.into());
            let (spent, full) = self.compute();
            out.insert(
                "compute".into(),
                serde_json::json!({
                    "given": spent,
                    "full_grid": full,
                    "fraction": spent as f64 / full.max(1) as f64,
                }),
            );
        }
        Value::Object(out)
    }

    pub fn winner(&self) -> Option<usize> {
        let keys = self.plan.keys();
        self.decisions
            .winner(&self.plan.brackets, &self.plan.search.metric, &keys)
    }

    /// (units spent, units a full run of every trial takes).
    pub fn compute(&self) -> (u64, u64) {
        (
            (0..self.plan.trials.len())
                .map(|t| self.budget_given(t))
                .sum(),
            self.plan.max_budget * self.plan.trials.len() as u64,
        )
    }

    /// The units a finished search gives its trials in all: each rung's trials their
    /// budget beyond the rung before (a PBT search: every member the full budget).
    pub fn planned(&self) -> u64 {
        if self.population.is_some() {
            return self.plan.max_budget * self.plan.trials.len() as u64;
        }
        self.plan
            .brackets
            .iter()
            .flat_map(|b| {
                b.budgets
                    .iter()
                    .zip(&b.sizes)
                    .scan(0, |before, (&budget, &size)| {
                        let more = (budget - *before) * size as u64;
                        *before = budget;
                        Some(more)
                    })
            })
            .sum()
    }

    /// Every job's stored units of the search's budget (episodes or env steps), by key:
    /// what [`SearchView::run_so_far`] and [`SearchView::status_lines`] read.
    pub fn stored_units<'a>(
        &self,
        jobs: &'a [crate::farm::store::JobRow],
    ) -> std::collections::BTreeMap<&'a str, u64> {
        jobs.iter()
            .map(|j| {
                let units = match self.plan.search.budget {
                    crate::farm::search::BudgetUnit::Episodes => j.episodes,
                    crate::farm::search::BudgetUnit::EnvSteps => j.env_steps,
                };
                (j.key.as_str(), units.max(0) as u64)
            })
            .collect()
    }

    /// The units the trials have run of what the search gives them so far: each trial's
    /// stored units (`stored`, by key) up to its highest rung's budget.
    pub fn run_so_far(&self, stored: &std::collections::BTreeMap<&str, u64>) -> u64 {
        let units = |key: &str| stored.get(key).copied().unwrap_or(0);
        // A PBT segment's rows are its whole lineage's: a member has run what its
        // current segment holds.
        if let Some(population) = &self.population {
            let current: Vec<&str> = match population.generations.last() {
                Some(g) => g
                    .segments
                    .iter()
                    .map(|&s| population.segments[s].job.key.as_str())
                    .collect(),
                None => self.plan.jobs.iter().map(|j| j.key.as_str()).collect(),
            };
            return current
                .into_iter()
                .map(|key| units(key).min(self.plan.max_budget))
                .sum();
        }
        self.plan
            .jobs
            .iter()
            .enumerate()
            .map(|(t, job)| units(&job.key).min(self.budget_given(t)))
            .sum()
    }

    /// The trials the search has stopped for good (PBT: the segments replaced by a
    /// copy), by key: pending in the store, they will not run again.
    pub fn stopped_early(&self) -> std::collections::BTreeSet<String> {
        if let Some(population) = &self.population {
            let current = population
                .generations
                .last()
                .map(|g| g.segments.clone())
                .unwrap_or_default();
            return (0..population.segments.len())
                .filter(|s| !current.contains(s))
                .map(|s| population.segments[s].job.key.clone())
                .collect();
        }
        self.trials()
            .iter()
            .zip(&self.plan.jobs)
            .filter(|(t, _)| {
                t["state"]
                    .as_str()
                    .is_some_and(|s| s.starts_with("stopped"))
            })
            .map(|(_, job)| job.key.clone())
            .collect()
    }

    /// What [`SearchView::stopped_early`]'s trials are called: a PBT search stops none
    /// early, it replaces segments by copies.
    pub fn stopped_name(&self) -> &'static str {
        if self.population.is_some() {
            "replaced by a copy"
        } else {
            "stopped early"
        }
    }

    /// `farm status`'s lines: one per rung (a PBT search: one per generation). `stored`
    /// holds each job's stored units (episodes or env steps, as the search counts).
    pub fn status_lines(
        &self,
        stored: &std::collections::BTreeMap<&str, u64>,
        out: &mut impl Write,
    ) -> std::io::Result<()> {
        if let Some(population) = &self.population {
            return self.pbt_status_lines(population, stored, out);
        }
        let states: Vec<String> = self
            .trials()
            .iter()
            .map(|t| t["state"].as_str().unwrap_or_default().to_string())
            .collect();
        let stopped = states.iter().filter(|s| s.starts_with("stopped")).count();
        let waiting = states
            .iter()
            .filter(|s| *s == "waiting for its rung")
            .count();
        writeln!(
            out,
            "  search: {}; budgets in {}; {stopped} trial(s) stopped early, {waiting} paused until their rung is decided",
            self.method(),
            self.unit()
        )?;
        for r in self.rungs() {
            let state = if r.decided {
                format!("decided, {} promoted", r.promoted)
            } else {
                "open".to_string()
            };
            writeln!(
                out,
                "    bracket {} rung {} (budget {}): {} trial(s), {} reached it; {state}",
                r.bracket, r.rung, r.budget, r.trials, r.reached
            )?;
        }
        self.progress_line(stored, out)
    }

    /// How far the search has run of what it gives, and what that is of the full grid.
    fn progress_line(
        &self,
        stored: &std::collections::BTreeMap<&str, u64>,
        out: &mut impl Write,
    ) -> std::io::Result<()> {
        let (run, planned, full) = (self.run_so_far(stored), self.planned(), self.compute().1);
        writeln!(
            out,
            "    {run} of the {planned} {} the search gives its trials have run ({:.0} %); it gives {:.0} % of the {full} that every trial at the full budget takes",
            self.unit(),
            100.0 * run as f64 / planned.max(1) as f64,
            100.0 * planned as f64 / full.max(1) as f64
        )?;
        Ok(())
    }

    /// `farm report --search`'s text: the rungs, the trials, the winner and the compute.
    pub fn report(&self, sweep: &str, out: &mut impl Write, markdown: bool) -> Result<()> {
        let metric = &self.plan.search.metric;
        writeln!(
            out,
            "Search {sweep}: {}; metric: mean {} over the last {} episodes within a {}'s budget, {} is better; budgets in {}.\n",
            self.method(),
            match metric.score {
                search::Score::Return => "return",
                search::Score::Success => "success",
            },
            metric.last,
            if self.population.is_some() {
                "generation"
            } else {
                "rung"
            },
            match metric.goal {
                search::Goal::Max => "higher",
                search::Goal::Min => "lower",
            },
            self.unit()
        )?;
        if let Some(population) = &self.population {
            return self.pbt_report(population, out, markdown);
        }
        let rungs = self.rungs();
        super::report_cmd::write_table(
            out,
            &crate::report::tables::objects(&rungs),
            &crate::report::tables::header::<RungRow>(),
            markdown,
            &[],
        )?;
        writeln!(out)?;
        let trials = self.trials();
        let mut columns: Vec<String> = vec!["trial".into(), "bracket".into(), "key".into()];
        columns.extend(self.plan.search.space.keys().cloned());
        columns.extend([
            "budget".into(),
            "rung".into(),
            "score".into(),
            "state".into(),
        ]);
        let as_written: Vec<String> = self.plan.search.space.keys().cloned().collect();
        super::report_cmd::write_table(out, &trials, &columns, markdown, &as_written)?;
        writeln!(out)?;
        match self.winner() {
            Some(t) => {
                let values: Vec<String> = self.plan.trials[t]
                    .values
                    .iter()
                    .map(|(k, v)| format!("{k} = {v}"))
                    .collect();
                let score = self.last_score(t);
                writeln!(
                    out,
                    "Winner: trial {t} ({}), {}; score {} at the full budget.",
                    &self.plan.jobs[t].key[..12],
                    values.join(", "),
                    score.map_or("none".into(), |s| format!("{s:.4}"))
                )?;
            }
            None => writeln!(out, "No winner yet: a rung is still open.")?,
        }
        let (spent, full) = self.compute();
        writeln!(
            out,
            "Compute: {spent} {} given to the trials (each its highest rung's budget), against {full} for the full grid of these {} trials ({:.1} %).",
            self.unit(),
            self.plan.trials.len(),
            100.0 * spent as f64 / full.max(1) as f64
        )?;
        Ok(())
    }
}

/// The values `segment`'s weights trained under, in turn: (the generation each ancestor
/// starts in, its member, its searched values). A copy goes on from another member's
/// weights, so this follows the copies back, not the member's own earlier values.
fn weights_history(
    population: &Population,
    segment: usize,
) -> Vec<(usize, usize, Map<String, Value>)> {
    population
        .ancestry(segment)
        .into_iter()
        .map(|s| {
            let segment = &population.segments[s];
            (
                segment.generation,
                segment.member,
                segment.job.axes.clone().into_iter().collect(),
            )
        })
        .collect()
}
