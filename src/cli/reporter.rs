//! What `farm run` shows while it works: an overall bar (jobs done of total, ETA) and a
//! line per running job on a terminal (indicatif), plain lines otherwise. It reads run
//! events only, as cargo-nextest's reporter does.

use crate::farm::runner::RunEvent;
use crate::farm::search::BudgetUnit;
use crate::farm::store::Summary;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// The display of a run: an overall bar (jobs done of total, ETA) and one line per running
/// job on a terminal; plain log lines otherwise, or with `--quiet`. It changes only in
/// response to run events.
pub(crate) struct Reporter {
    bars: Option<(MultiProgress, ProgressBar)>,
    running: BTreeMap<String, (String, Option<ProgressBar>, Vec<f64>, crate::algo::Budget)>,
    /// Per running job, the fraction of its budget done.
    progress: BTreeMap<String, f64>,
    done: u64,
    done_before: u64,
    total: u64,
    started: Instant,
    /// A search's progress, which the overall bar and the ETA count instead of jobs.
    search: Option<SearchWork>,
}

/// A search's work in its budget unit: most of its trials stop early, so jobs finished
/// of jobs in all would count them as work still to do (at a search's last trial it said
/// "ETA 15h 40m").
pub(crate) struct SearchWork {
    pub unit: BudgetUnit,
    /// The units the search gives its trials in all (of this shard's share).
    pub planned: u64,
    /// The units they had run before this run.
    pub run_before: u64,
    /// Per job of this run, (its units when this run first heard of it, its latest).
    seen: BTreeMap<String, (u64, u64)>,
}

impl SearchWork {
    pub(crate) fn new(unit: BudgetUnit, planned: u64, run_before: u64) -> Self {
        SearchWork {
            unit,
            planned,
            run_before,
            seen: BTreeMap::new(),
        }
    }

    fn observe(&mut self, key: &str, episode: &crate::algo::EpisodeRecord) {
        let (before, after) = match self.unit {
            BudgetUnit::Episodes => (episode.index, episode.index + 1),
            BudgetUnit::EnvSteps => (
                episode.env_steps.saturating_sub(episode.length.into()),
                episode.env_steps,
            ),
        };
        // Episodes come often: a key is copied only the first time it is seen.
        match self.seen.get_mut(key) {
            Some(seen) => seen.1 = after,
            None => {
                self.seen.insert(key.to_string(), (before, after));
            }
        }
    }

    /// The units run by this run.
    fn run_here(&self) -> u64 {
        self.seen.values().map(|(first, last)| last - first).sum()
    }
}

/// The sweep's time left, from the work this run has done: a finished job counts 1, a
/// running one the fraction of its budget done, and the rest goes at the rate of that
/// work over the elapsed wall time (so it is spread over the workers). `None` until there
/// is a basis: 2 s and a hundredth of a job.
fn time_left(
    total: u64,
    done_before: u64,
    finished: u64,
    running: impl Iterator<Item = f64>,
    elapsed: Duration,
) -> Option<Duration> {
    let work = finished as f64 + running.sum::<f64>();
    if elapsed < Duration::from_secs(2) || work < 0.01 {
        return None;
    }
    let left = (total.saturating_sub(done_before) as f64 - work).max(0.0);
    Some(Duration::from_secs_f64(left * elapsed.as_secs_f64() / work))
}

/// A duration as a person reads an ETA: `45s`, `12m 05s`, `3h 20m`.
fn human(duration: Duration) -> String {
    let s = duration.as_secs();
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}

impl Reporter {
    pub(crate) fn new(total: u64, done: u64, search: Option<SearchWork>, quiet: bool) -> Self {
        let bars = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let (len, position, unit) = match &search {
                Some(work) => (work.planned, work.run_before, work.unit.as_str()),
                None => (total, done, "jobs"),
            };
            let overall = multi.add(ProgressBar::new(len));
            overall.set_style(
                ProgressStyle::with_template(&format!(
                    "{{prefix:.bold}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{elapsed_precise}} elapsed, {{msg}}"
                ))
                .expect("valid template")
                .progress_chars("=> "),
            );
            overall.set_prefix(if search.is_some() { "search" } else { "sweep" });
            overall.set_position(position);
            overall.set_message("ETA estimating…");
            overall.enable_steady_tick(Duration::from_millis(500));
            (multi, overall)
        });
        Reporter {
            bars,
            running: BTreeMap::new(),
            progress: BTreeMap::new(),
            done,
            done_before: done,
            total,
            started: Instant::now(),
            search,
        }
    }

    fn line(&self, text: String) {
        match &self.bars {
            Some((multi, _)) => {
                let _ = multi.println(text);
            }
            None => super::note!("{text}"),
        }
    }

    pub(crate) fn report(&mut self, event: RunEvent) {
        match event {
            RunEvent::JobStarted { key, label, budget } => {
                let bar = self.bars.as_ref().map(|(multi, _)| {
                    let bar = multi.add(ProgressBar::new_spinner());
                    bar.set_style(
                        ProgressStyle::with_template("  {spinner} {msg}").expect("valid template"),
                    );
                    bar.set_message(format!("{label}: starting"));
                    bar.enable_steady_tick(Duration::from_millis(200));
                    bar
                });
                self.running.insert(key, (label, bar, Vec::new(), budget));
            }
            RunEvent::JobProgress { key, episode } => {
                if let Some(work) = &mut self.search {
                    work.observe(&key, &episode);
                    if let Some((_, overall)) = &self.bars {
                        overall.set_position(work.run_before + work.run_here());
                    }
                }
                if let Some((label, bar, returns, budget)) = self.running.get_mut(&key) {
                    returns.push(episode.episode_return);
                    let of_episodes = budget
                        .episodes
                        .map_or(0.0, |n| (episode.index + 1) as f64 / n as f64);
                    let of_steps = budget
                        .env_steps
                        .map_or(0.0, |n| episode.env_steps as f64 / n as f64);
                    self.progress
                        .insert(key.clone(), of_episodes.max(of_steps).min(1.0));
                    if let Some(bar) = bar {
                        let recent = &returns[returns.len().saturating_sub(20)..];
                        let mean = recent.iter().sum::<f64>() / recent.len() as f64;
                        let of =
                            |limit: Option<u64>| limit.map_or(String::new(), |l| format!("/{l}"));
                        bar.set_message(format!(
                            "{label}: episode {}{}, {}{} env steps, recent return {mean:.1}",
                            episode.index + 1,
                            of(budget.episodes),
                            episode.env_steps,
                            of(budget.env_steps)
                        ));
                    }
                }
                self.show_eta();
            }
            RunEvent::JobFinished { key, summary } => {
                self.done += 1;
                self.progress.remove(&key);
                let label = self.close(&key);
                let eta = self.eta_text();
                self.line(format!(
                    "{}; {} {eta}",
                    finished_line(self.done, self.total, &label, &key, &summary),
                    self.whole()
                ));
                if let (Some((_, overall)), None) = (&self.bars, &self.search) {
                    overall.inc(1);
                }
                self.show_eta();
            }
            RunEvent::JobFailed { key, error } => {
                let label = self.close(&key);
                self.line(format!(
                    "farm: job {label} ({}) failed: {error}",
                    &key[..12]
                ));
            }
            RunEvent::JobDeferred { key, reason } => {
                self.line(format!(
                    "farm: job {} left pending (it does not fit here): {reason}",
                    &key[..12]
                ));
            }
            RunEvent::JobPaused { key, episodes } => {
                self.progress.remove(&key);
                let label = self.close(&key);
                let eta = self.eta_text();
                self.line(format!(
                    "farm: trial {label} ({}) paused after episode {episodes}, its rung's budget; {} {eta}",
                    &key[..12],
                    self.whole()
                ));
            }
            RunEvent::JobResumed { key, episodes } => {
                let label = self.running.get(&key).map_or("", |r| r.0.as_str());
                self.line(format!(
                    "farm: job {label} ({}) continues from its checkpoint after episode {episodes}",
                    &key[..12]
                ));
            }
            // The progress display shows episodes; TensorBoard shows the rest.
            RunEvent::JobRecorded { .. } => {}
            RunEvent::CheckpointRefused { key, reason } => {
                let label = self.running.get(&key).map_or("", |r| r.0.as_str());
                self.line(format!(
                    "farm: warning: job {label} ({}) starts again from episode 0: its checkpoint cannot be used ({reason})",
                    &key[..12]
                ));
            }
        }
    }

    fn eta_text(&self) -> String {
        match &self.search {
            Some(work) => time_left(
                work.planned,
                work.run_before,
                0,
                std::iter::once(work.run_here() as f64),
                self.started.elapsed(),
            ),
            None => time_left(
                self.total,
                self.done_before,
                self.done - self.done_before,
                self.progress.values().copied(),
                self.started.elapsed(),
            ),
        }
        .map_or("ETA estimating…".into(), |left| {
            format!("ETA {}", human(left))
        })
    }

    /// What the ETA is of: the sweep, or the search with its trials stopped early.
    fn whole(&self) -> &'static str {
        if self.search.is_some() {
            "search"
        } else {
            "sweep"
        }
    }

    fn show_eta(&self) {
        if let Some((_, overall)) = &self.bars {
            overall.set_message(self.eta_text());
        }
    }

    fn close(&mut self, key: &str) -> String {
        match self.running.remove(key) {
            Some((label, bar, _, _)) => {
                if let (Some(bar), Some((multi, _))) = (bar, &self.bars) {
                    bar.finish_and_clear();
                    multi.remove(&bar);
                }
                label
            }
            None => String::new(),
        }
    }

    pub(crate) fn finish(&mut self) {
        if let Some((_, overall)) = &self.bars {
            overall.finish_and_clear();
        }
    }
}

fn finished_line(done: u64, total: u64, label: &str, key: &str, summary: &Summary) -> String {
    let result = if summary.episodes == 0 {
        // A budget shorter than an episode: there is no return to show (and the empty
        // mean would print as -0.0).
        "no episode finished".to_string()
    } else {
        format!(
            "last-100 return {:.1} ± {:.1}, {} episodes",
            summary.last100_mean,
            summary.last100_var.sqrt(),
            summary.episodes
        )
    };
    format!(
        "[{done}/{total} done] {label} ({}): {result} in {:.1} s",
        &key[..12],
        summary.wall_seconds
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(index: u64, env_steps: u64, length: u32) -> crate::algo::EpisodeRecord {
        crate::algo::EpisodeRecord {
            index,
            env_steps,
            episode_return: 0.0,
            length,
            outcome: crate::env::Outcome::Timeout,
            reward_terms: [0.0; crate::env::MAX_REWARD_TERMS],
            targets_reached: 0,
        }
    }

    #[test]
    fn a_search_counts_the_units_this_run_runs_from_where_each_trial_was() {
        // A trial resumed after episode 9 runs to its rung at 27, then on after its
        // promotion; another starts from nothing.
        let mut work = SearchWork::new(BudgetUnit::Episodes, 300, 40);
        for index in 9..27 {
            work.observe("a", &episode(index, 0, 10));
        }
        assert_eq!(work.run_here(), 18);
        for index in 27..30 {
            work.observe("a", &episode(index, 0, 10));
        }
        work.observe("b", &episode(0, 0, 10));
        assert_eq!(work.run_here(), 21 + 1);
        // The time left is the search's units left at this run's rate: 22 units in 11 s,
        // 300 - 40 - 22 to go.
        let left = time_left(
            work.planned,
            work.run_before,
            0,
            std::iter::once(work.run_here() as f64),
            Duration::from_secs(11),
        );
        assert_eq!(left, Some(Duration::from_secs(119)));
        // In env steps, a trial's first episode seen counts its own steps.
        let mut work = SearchWork::new(BudgetUnit::EnvSteps, 10_000, 0);
        work.observe("a", &episode(5, 1200, 200));
        work.observe("a", &episode(6, 1350, 150));
        assert_eq!(work.run_here(), 350);
    }

    #[test]
    fn time_left_counts_running_jobs_and_waits_for_a_basis() {
        let s = Duration::from_secs_f64;
        assert_eq!(time_left(15, 0, 0, [0.3].into_iter(), s(1.0)), None);
        assert_eq!(time_left(15, 0, 0, [0.0].into_iter(), s(30.0)), None);
        // The case: one worker, 69 s jobs. Before the first job ends the running
        // one already gives a rate (not "0s"); right after, the rest is ~15 minutes (not
        // "6d").
        let before = time_left(15, 0, 0, [0.5].into_iter(), s(34.5)).unwrap();
        assert!(
            (before.as_secs_f64() - 14.5 * 69.0).abs() < 1e-6,
            "{before:?}"
        );
        let after = time_left(15, 0, 1, [0.0].into_iter(), s(69.0)).unwrap();
        assert!(
            (after.as_secs_f64() - 14.0 * 69.0).abs() < 1e-6,
            "{after:?}"
        );
        // Jobs done by an earlier run are neither work of this run nor left to do.
        let resumed = time_left(15, 10, 1, [0.0].into_iter(), s(69.0)).unwrap();
        assert!((resumed.as_secs_f64() - 4.0 * 69.0).abs() < 1e-6);
        assert_eq!(time_left(3, 0, 3, std::iter::empty(), s(9.0)), Some(s(0.0)));
    }

    #[test]
    fn etas_read_as_minutes_and_hours() {
        assert_eq!(human(Duration::from_secs(45)), "45s");
        assert_eq!(human(Duration::from_secs(725)), "12m 05s");
        assert_eq!(human(Duration::from_secs(12_000)), "3h 20m");
    }
}
