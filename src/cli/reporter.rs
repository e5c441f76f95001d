//! What `farm run` shows while it works: an overall bar (jobs done of total, ETA) and a
//! line per running job on a terminal (indicatif), plain lines otherwise. It reads run
//! events only, as cargo-nextest's reporter does.

use crate::farm::runner::RunEvent;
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
    pub(crate) fn new(total: u64, done: u64, quiet: bool) -> Self {
        let bars = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let overall = multi.add(ProgressBar::new(total));
            overall.set_style(
                ProgressStyle::with_template(
                    "{prefix:.bold} [{bar:30}] {pos}/{len} jobs  {elapsed_precise} elapsed, {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            overall.set_prefix("sweep");
            overall.set_position(done);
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
                    "{}; sweep {eta}",
                    finished_line(self.done, self.total, &label, &key, &summary)
                ));
                if let Some((_, overall)) = &self.bars {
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
                self.line(format!(
                    "farm: trial {label} ({}) paused after episode {episodes}, its rung's budget",
                    &key[..12]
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
        time_left(
            self.total,
            self.done_before,
            self.done - self.done_before,
            self.progress.values().copied(),
            self.started.elapsed(),
        )
        .map_or("ETA estimating…".into(), |left| {
            format!("ETA {}", human(left))
        })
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
