//! `farm merge` and `farm slurm`: a sweep past one machine. Shards run anywhere with
//! `farm run --shard M/N` into their own stores; `merge` folds them into one. A search's
//! shards meet at a merged store once per rung (`farm run --rungs-from`).

use super::UsageError;
use super::common::choice;
use crate::farm::shard::{Partition, Shard};
use crate::farm::slurm::ArrayJob;
use crate::farm::store::{MergeStats, Store};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The store to merge into (created if absent).
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    into: PathBuf,
    /// Only this sweep of each input and its jobs (repeat for several; default: all)
    #[arg(long = "sweep", value_name = "NAME")]
    sweeps: Vec<String>,
    /// The shard stores to fold in.
    #[arg(required = true)]
    shards: Vec<PathBuf>,
}

pub fn merge(args: &MergeArgs) -> Result<()> {
    merge_into(&args.into, &args.shards, &args.sweeps)?;
    Ok(())
}

/// Folds `shards` into `into`, all or nothing: every input is checked first (it exists,
/// is a farm store, is not the target), and several inputs are first folded into a
/// staging store beside the target, where a conflict between two of them is found before
/// the target is touched; the target then takes everything in one transaction.
fn merge_into(into: &Path, shards: &[PathBuf], only: &[String]) -> Result<MergeStats> {
    // The sweeps the merge takes, whose searches' decisions are written anew after it.
    let mut taken = std::collections::BTreeSet::new();
    for shard in shards {
        if !shard.exists() {
            bail!(UsageError(format!("no store at {}", shard.display())));
        }
        if std::fs::canonicalize(shard).ok() == std::fs::canonicalize(into).ok() {
            bail!(UsageError(format!(
                "{} is the store being merged into",
                shard.display()
            )));
        }
        // Refuses a file that is not a farm store before anything is written anywhere.
        let store = super::common::open_existing(shard)?;
        let present = store.sweeps()?;
        taken.extend(
            present
                .iter()
                .filter(|name| only.is_empty() || only.contains(name))
                .cloned(),
        );
        if let Some(missing) = only.iter().find(|name| !present.contains(name)) {
            bail!(UsageError(format!(
                "{} has no sweep `{missing}` (it has: {})",
                shard.display(),
                present.join(", ")
            )));
        }
    }
    if let Some(dir) = into.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("failed to create {}", dir.display()))?;
    }
    let target = super::common::open_for_writing(into)?;
    let stats = if let [shard] = shards {
        target.merge_sweeps_from(shard, only)?
    } else {
        let staging = Staging::beside(into);
        let store = Store::open(&staging.path)?;
        for shard in shards {
            store.merge_sweeps_from(shard, only).map_err(|e| {
                anyhow::Error::new(e).context(format!(
                    "nothing was merged into {}: the inputs conflict",
                    into.display()
                ))
            })?;
        }
        drop(store);
        target
            .merge_from(&staging.path)
            .with_context(|| format!("nothing was merged into {}", into.display()))?
    };
    let mut carried = 0;
    for shard in shards {
        carried += super::common::carry_checkpoints(shard, &target, into)?;
    }
    if carried > 0 {
        tracing::info!(carried, "paused trials' checkpoints carried");
    }
    // The searches' decisions the merged rows give: a trial's budget and PBT's lineage
    // are written by whoever decides, and the last decision of a search sharded to the
    // end is no shard's to make.
    for sweep in &taken {
        super::run_cmd::record_decisions(&target, sweep).with_context(|| {
            format!("recording search {sweep}'s decisions in {}", into.display())
        })?;
    }
    eprintln!(
        "farm: merged {} store{} into {}: {} new jobs, {} completed here, {} already identical, {}{} unfinished there",
        shards.len(),
        if shards.len() == 1 { "" } else { "s" },
        into.display(),
        stats.added,
        stats.completed,
        stats.identical,
        if stats.advanced > 0 {
            format!(
                "{} search trials paused further along taken, ",
                stats.advanced
            )
        } else {
            String::new()
        },
        stats.unfinished
    );
    Ok(stats)
}

/// A scratch store beside the merge target, removed (with its side files) when dropped.
struct Staging {
    path: PathBuf,
}

impl Staging {
    fn beside(into: &Path) -> Staging {
        let name = into
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let path = into.with_file_name(format!(".{name}.merge-{}.sqlite", std::process::id()));
        let staging = Staging { path };
        staging.remove();
        staging
    }

    fn remove(&self) {
        let _ = std::fs::remove_file(&self.path);
        for suffix in crate::farm::store::SIDE_FILES {
            let mut side = self.path.as_os_str().to_os_string();
            side.push(suffix);
            let _ = std::fs::remove_file(PathBuf::from(side));
        }
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        self.remove();
    }
}

#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// The experiment manifest (JSON); it must be readable on the compute nodes.
    manifest: PathBuf,
    /// Array tasks, one shard each.
    #[arg(long, default_value_t = 4)]
    shards: u64,
    /// How jobs are dealt to the tasks: `count` (by manifest position, balanced to one
    /// job) or `hash` (by key, stable when the manifest is edited between submissions).
    #[arg(long, value_parser = choice(&Partition::ALL, Partition::as_str), default_value = "count")]
    shard_by: Partition,
    /// Run at most K tasks at once (`--array=…%K`).
    #[arg(long, value_name = "K")]
    throttle: Option<u64>,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Wall-time limit per task (Slurm syntax, e.g. 04:00:00).
    #[arg(long)]
    time: Option<String>,
    /// CPUs per task; each task runs that many jobs at once.
    #[arg(long, default_value_t = 2)]
    cpus_per_task: u64,
    /// Directory of the shard stores.
    #[arg(long, default_value = "results/shards")]
    shards_dir: PathBuf,
    /// Where the script and the task logs go.
    #[arg(long, default_value = "results/slurm")]
    script_dir: PathBuf,
    /// The farm binary the tasks run (default: this one).
    #[arg(long)]
    farm: Option<PathBuf>,
    /// Submit the script with sbatch.
    #[arg(long)]
    submit: bool,
    /// Submit, wait for every task to end, then merge the shards into --into.
    #[arg(long)]
    wait: bool,
    /// The store --wait merges into.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    into: PathBuf,
}

fn absolute(path: &Path) -> Result<PathBuf> {
    std::path::absolute(path).with_context(|| format!("cannot resolve {}", path.display()))
}

pub fn slurm(args: &SlurmArgs) -> Result<()> {
    let (manifest, jobs, _) = super::common::load_manifest(&args.manifest)?;
    let search = manifest
        .search_plan()
        .map_err(|e| UsageError(format!("{}: {e}", args.manifest.display())))?;
    if args.shards == 0 {
        bail!(UsageError("--shards must be at least 1".into()));
    }
    if args.cpus_per_task == 0 || args.throttle == Some(0) {
        bail!(UsageError(
            "--cpus-per-task and --throttle must be at least 1".into()
        ));
    }
    let farm = match &args.farm {
        Some(path) => absolute(path)?,
        None => std::env::current_exe().context("cannot find the farm binary; pass --farm")?,
    };
    let into = absolute(&args.into)?;
    let array = ArrayJob {
        sweep: manifest.name.clone(),
        manifest: absolute(&args.manifest)?,
        farm,
        workdir: absolute(Path::new("."))?,
        shards_dir: absolute(&args.shards_dir)?,
        logs_dir: absolute(&args.script_dir)?,
        shards: args.shards,
        throttle: args.throttle,
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus_per_task: args.cpus_per_task,
        shard_by: args.shard_by,
        rungs_from: search.as_ref().map(|_| into.clone()),
    };
    for dir in [&array.shards_dir, &array.logs_dir] {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("failed to create {}", dir.display()))?;
    }
    let script = array.logs_dir.join(format!("{}.sbatch", manifest.name));
    super::output::write_output(&script, array.script().as_bytes(), None)?;
    let shard = |index| Shard {
        index,
        count: args.shards,
        by: args.shard_by,
    };
    let members = |index| {
        (0u64..)
            .zip(&jobs)
            .filter(|(p, j)| shard(index).contains(&j.key, *p))
            .count() as u64
    };
    let empty = (0..args.shards).filter(|&m| members(m) == 0).count();
    println!(
        "wrote {}: {} jobs in {} array tasks{}",
        script.display(),
        jobs.len(),
        args.shards,
        if empty > 0 {
            format!(" ({empty} of them with no job)")
        } else {
            String::new()
        }
    );
    if let Some(plan) = &search {
        let merge_script = array
            .logs_dir
            .join(format!("{}-merge.sbatch", manifest.name));
        super::output::write_output(&merge_script, array.merge_script(&into).as_bytes(), None)?;
        println!(
            "wrote {}: search {} runs in at most {} rounds, each the array, then this merge into {}, which the next round's tasks take the rungs from",
            merge_script.display(),
            manifest.name,
            plan.rounds(),
            args.into.display()
        );
        if !(args.submit || args.wait) {
            println!(
                "submit the rounds with: farm slurm {} --shards {} --submit (or --wait)",
                args.manifest.display(),
                args.shards
            );
            return Ok(());
        }
        return submit_search(args, &array, plan, &script, &merge_script);
    }
    if !(args.submit || args.wait) {
        println!("submit it with: sbatch {}", script.display());
        return Ok(());
    }
    let (job_id, output) = sbatch(&script, None, args.wait)?;
    if !args.wait {
        println!(
            "submitted job array {job_id}; when it is done: farm merge --into {} {}/{}-*.sqlite",
            args.into.display(),
            args.shards_dir.display(),
            manifest.name
        );
        return Ok(());
    }
    // `sbatch --wait` exits with the highest task exit code; merge what finished either way.
    let shards: Vec<PathBuf> = (0..args.shards)
        .map(|m| array.shard_store(m))
        .filter(|p| p.exists())
        .collect();
    merge_into(&args.into, &shards, &[])?;
    let mut unfinished = Vec::new();
    for m in 0..args.shards {
        let expected = members(m);
        let done = if array.shard_store(m).exists() {
            Store::open(&array.shard_store(m))?
                .counts(&manifest.name, Some(shard(m)))?
                .done
        } else {
            0
        };
        if done < expected {
            unfinished.push(m.to_string());
        }
    }
    if !output.status.success() || !unfinished.is_empty() {
        bail!(
            "job array {job_id} did not finish every shard (unfinished: {}; sbatch: {}); logs in {}; resubmit with `sbatch --array={} {}`, then `farm merge`",
            if unfinished.is_empty() {
                "none".into()
            } else {
                unfinished.join(",")
            },
            String::from_utf8_lossy(&output.stderr).trim(),
            array.logs_dir.display(),
            if unfinished.is_empty() {
                "M".into()
            } else {
                unfinished.join(",")
            },
            script.display()
        );
    }
    println!(
        "job array {job_id} finished; merged {} shards into {}",
        shards.len(),
        args.into.display()
    );
    Ok(())
}

/// Submits `script` with sbatch (after job `after` has succeeded, if given; waiting for
/// it to end with `wait`): its job id, and sbatch's output. Without `wait`, a refusal is
/// an error.
fn sbatch(
    script: &Path,
    after: Option<&str>,
    wait: bool,
) -> Result<(String, std::process::Output)> {
    let mut sbatch = Command::new("sbatch");
    sbatch.arg("--parsable");
    if let Some(job) = after {
        // A failed round cancels the rounds after it instead of leaving them pending.
        sbatch.arg(format!("--dependency=afterok:{job}"));
        sbatch.arg("--kill-on-invalid-dep=yes");
    }
    if wait {
        sbatch.arg("--wait");
    }
    let output = sbatch
        .arg(script)
        .output()
        .context("failed to run sbatch: is Slurm installed and on PATH?")?;
    if !wait && !output.status.success() {
        bail!(
            "sbatch refused {}: {}",
            script.display(),
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let job_id = stdout.trim().split(';').next().unwrap_or("").to_string();
    Ok((job_id, output))
}

/// A search as Slurm jobs, round by round: the array (every shard runs until its trials
/// reach a rung), then the merge the next round's tasks take the rungs from. `--submit`
/// chains every round at once with dependencies; `--wait` submits a round, waits for
/// it, merges here, and stops as soon as the merged store says the search is finished.
fn submit_search(
    args: &SlurmArgs,
    array: &ArrayJob,
    plan: &crate::farm::manifest::SearchPlan,
    script: &Path,
    merge_script: &Path,
) -> Result<()> {
    let sweep = &array.sweep;
    if !args.wait {
        let mut after: Option<String> = None;
        let mut submitted = Vec::new();
        for _ in 0..plan.rounds() {
            let (tasks, _) = sbatch(script, after.as_deref(), false)?;
            let (merge, _) = sbatch(merge_script, Some(&tasks), false)?;
            submitted.push(format!("{tasks} then {merge}"));
            after = Some(merge);
        }
        println!(
            "submitted search {sweep} as {} rounds (array then merge): {}; when the last is done, `farm status --db {}` shows it",
            plan.rounds(),
            submitted.join(", "),
            args.into.display()
        );
        return Ok(());
    }
    let shards: Vec<PathBuf> = (0..args.shards).map(|m| array.shard_store(m)).collect();
    for round in 1..=plan.rounds() {
        let (job_id, output) = sbatch(script, None, true)?;
        let present: Vec<PathBuf> = shards.iter().filter(|p| p.exists()).cloned().collect();
        if !present.is_empty() {
            merge_into(&args.into, &present, std::slice::from_ref(sweep))?;
        }
        if !output.status.success() || present.len() < shards.len() {
            bail!(
                "round {round} of search {sweep} (job array {job_id}) did not finish every shard (sbatch: {}); logs in {}; the same `farm slurm … --wait` resumes it",
                String::from_utf8_lossy(&output.stderr).trim(),
                array.logs_dir.display()
            );
        }
        let merged = Store::open_read_only(&args.into)?;
        if crate::farm::search::finished(&merged, plan)? {
            println!(
                "search {sweep} finished after {round} round(s) of job arrays; merged into {}",
                args.into.display()
            );
            return Ok(());
        }
    }
    bail!(
        "search {sweep} did not finish in {} rounds: `farm status --db {}` shows where it stands (a failed shard task leaves its trials unfinished; its log is in {})",
        plan.rounds(),
        args.into.display(),
        array.logs_dir.display()
    )
}
