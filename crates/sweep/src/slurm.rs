//! The sbatch script of a sweep: a Slurm job array whose task M runs `farm run --shard M/N`
//! into its own SQLite file; for a search, also the merge step its rounds meet at.
//! Writing the text is here; submitting it is the CLI's.

use std::fmt::Write;
use std::path::PathBuf;

/// Everything the script needs. Paths should be absolute: tasks start on other nodes.
#[derive(Debug, Clone)]
pub struct ArrayJob {
    /// Sweep name (job name and file names).
    pub sweep: String,
    /// The manifest every task expands.
    pub manifest: PathBuf,
    /// The `farm` binary the tasks run.
    pub farm: PathBuf,
    /// Directory the tasks start in.
    pub workdir: PathBuf,
    /// Where task M writes `<sweep>-<M>.sqlite`.
    pub shards_dir: PathBuf,
    /// Where task M writes its log `<sweep>-<M>.out`.
    pub logs_dir: PathBuf,
    /// Array size N.
    pub shards: u64,
    /// At most this many tasks at once (`%K`).
    pub throttle: Option<u64>,
    /// Slurm partition (default: the cluster's).
    pub partition: Option<String>,
    /// Wall-time limit per task, Slurm syntax (default: the partition's).
    pub time: Option<String>,
    /// CPUs per task; the task runs that many jobs at once.
    pub cpus_per_task: u64,
    /// How jobs are dealt to the tasks.
    pub shard_by: crate::shard::Partition,
    /// For a search: the store the shards are merged into after every round, which each
    /// task takes the other shards' progress from first (`farm run --rungs-from`).
    pub rungs_from: Option<PathBuf>,
}

impl ArrayJob {
    /// The SQLite file of shard `index`.
    pub fn shard_store(&self, index: u64) -> PathBuf {
        self.shards_dir
            .join(format!("{}-{index}.sqlite", self.sweep))
    }

    /// The sbatch script.
    pub fn script(&self) -> String {
        let quote = |p: &std::path::Path| shell_quote(&p.to_string_lossy());
        let mut s = String::new();
        let _ = writeln!(s, "#!/bin/bash");
        let _ = writeln!(
            s,
            "# Written by `farm slurm` for sweep {}: array task M runs shard M of {} into its own store.",
            self.sweep, self.shards
        );
        let _ = writeln!(
            s,
            "# Rerunning a task resumes it; resubmit one alone with `sbatch --array=M <this script>`."
        );
        let _ = writeln!(s, "#SBATCH --job-name=farm-{}", self.sweep);
        let throttle = self.throttle.map(|k| format!("%{k}")).unwrap_or_default();
        let _ = writeln!(s, "#SBATCH --array=0-{}{throttle}", self.shards - 1);
        let _ = writeln!(s, "#SBATCH --cpus-per-task={}", self.cpus_per_task);
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        // SIGTERM to farm (the batch shell execs it) two minutes before the time limit:
        // it checkpoints its running jobs and exits, and a requeued (after preemption)
        // or resubmitted task continues them where they stopped.
        let _ = writeln!(s, "#SBATCH --signal=B:TERM@120");
        let _ = writeln!(s, "#SBATCH --requeue");
        if let Some(partition) = &self.partition {
            let _ = writeln!(s, "#SBATCH --partition={partition}");
        }
        if let Some(time) = &self.time {
            let _ = writeln!(s, "#SBATCH --time={time}");
        }
        let _ = writeln!(
            s,
            "#SBATCH --output={}",
            self.logs_dir
                .join(format!("{}-%a.out", self.sweep))
                .display()
        );
        let _ = writeln!(s, "set -euo pipefail");
        let _ = writeln!(s, "cd {}", quote(&self.workdir));
        let rungs_from = self
            .rungs_from
            .as_deref()
            .map(|merged| format!(" --rungs-from {}", quote(merged)))
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "exec {} run {} --shard \"{}${{SLURM_ARRAY_TASK_ID}}/{}\" --db {}/{}-\"${{SLURM_ARRAY_TASK_ID}}\".sqlite --jobs \"${{SLURM_CPUS_PER_TASK:-{}}}\"{rungs_from} --quiet",
            quote(&self.farm),
            quote(&self.manifest),
            match self.shard_by {
                crate::shard::Partition::Hash => "",
                crate::shard::Partition::Count => "count:",
            },
            self.shards,
            quote(&self.shards_dir),
            shell_quote(&self.sweep),
            self.cpus_per_task
        );
        s
    }

    /// A search's merge step: one task that folds every shard store into `into` (the
    /// store the next round's tasks take the rungs from), run after each array.
    pub fn merge_script(&self, into: &std::path::Path) -> String {
        let quote = |p: &std::path::Path| shell_quote(&p.to_string_lossy());
        let mut s = String::new();
        let _ = writeln!(s, "#!/bin/bash");
        let _ = writeln!(
            s,
            "# Written by `farm slurm` for search {}: after a round of its array, the shards meet here.",
            self.sweep
        );
        let _ = writeln!(s, "#SBATCH --job-name=farm-{}-merge", self.sweep);
        let _ = writeln!(s, "#SBATCH --ntasks=1");
        let _ = writeln!(s, "#SBATCH --cpus-per-task=1");
        if let Some(partition) = &self.partition {
            let _ = writeln!(s, "#SBATCH --partition={partition}");
        }
        let _ = writeln!(
            s,
            "#SBATCH --output={}",
            self.logs_dir
                .join(format!("{}-merge-%j.out", self.sweep))
                .display()
        );
        let _ = writeln!(s, "set -euo pipefail");
        let _ = writeln!(s, "cd {}", quote(&self.workdir));
        let shards: Vec<String> = (0..self.shards)
            .map(|m| quote(&self.shard_store(m)))
            .collect();
        let _ = writeln!(
            s,
            "exec {} merge --into {} --sweep {} {}",
            quote(&self.farm),
            quote(into),
            shell_quote(&self.sweep),
            shards.join(" ")
        );
        s
    }
}

/// `text` as one shell word.
fn shell_quote(text: &str) -> String {
    if !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        text.to_string()
    } else {
        format!("'{}'", text.replace('\'', r"'\''"))
    }
}
