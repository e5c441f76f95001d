//! The `farm` command line: argument parsing, dispatch, and how errors reach the user.
//!
//! The binary is glue: every command parses its flags here and calls into the library.
//! Errors are printed as `farm: {error:#}` (the whole context chain). Exit codes:
//! 0 success, 1 a command failed, 2 bad usage or bad input (flags, config files).

/// `eprintln!` that never panics: a closed stderr (`farm run M 2>&1 | head -1`) is the
/// reader's choice and must not kill a run halfway (it left jobs `running`).
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}
pub(crate) use note;

mod cluster_cmd;
mod common;
mod compare_cmd;
mod env_cmd;
mod eval_cmd;
mod export_cmd;
mod gc_cmd;
mod output;
pub mod plan_cmd;
pub mod plot_cmd;
pub mod report_cmd;
mod reporter;
pub mod run_cmd;
mod search_view;
pub mod train_cmd;
mod verdicts_cmd;
mod verify_cmd;

pub use common::{LeftPending, UsageError};

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// An experiment farm for reinforcement learning on AUV navigation.
#[derive(Debug, Parser)]
#[command(name = "farm", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect, drive and draw the environments.
    #[command(subcommand)]
    Env(env_cmd::EnvCommand),
    /// Train one run (PPO, APPO or SAC) and write its curve, policy and summary.
    Train(train_cmd::TrainArgs),
    /// Evaluate a finished job's stored final policy again (deterministic, JSON summary).
    Eval(eval_cmd::EvalArgs),
    /// Expand an experiment manifest and list its jobs (validating everything first).
    Plan(plan_cmd::PlanArgs),
    /// Run a manifest's jobs on all cores into the store; rerun to resume.
    Run(run_cmd::RunArgs),
    /// Per sweep: jobs by status, env steps, throughput, failures with their reasons.
    Status(report_cmd::StatusArgs),
    /// One row per group of jobs: seeds done, last-100 mean ± std across seeds, variance,
    /// success rate, env steps, wall time; `--stats` adds bootstrap intervals, `--html` a page.
    Report(report_cmd::ReportArgs),
    /// Fold shard stores (from `farm run --shard`) into one store, idempotently.
    Merge(cluster_cmd::MergeArgs),
    /// Write (and with --submit or --wait, submit) a Slurm job array running a manifest's
    /// shards; --wait then merges them.
    Slurm(cluster_cmd::SlurmArgs),
    /// Paired comparisons between groups (by task and seed) in windows of episodes or on
    /// held-out layouts: differences with intervals, permutation p-values, Holm.
    Compare(compare_cmd::CompareArgs),
    /// Draw the paper's Fig. 3-5 and the bandit's choices from the store (SVG and PNG).
    Plot(plot_cmd::PlotArgs),
    /// Re-run the first episodes of finished jobs and compare them bit for bit with the
    /// store (exit 1 at the first difference).
    Verify(verify_cmd::VerifyArgs),
    /// Decide every claim of a claims file by one rule (studentised-bootstrap intervals,
    /// exact paired p, Holm within families, no decision below ten pairs): the reading ×
    /// claim table.
    Verdicts(verdicts_cmd::VerdictsArgs),
    /// Write a store's runs in another tool's format (TensorBoard event files).
    #[command(subcommand)]
    Export(export_cmd::ExportCommand),
    /// Remove jobs that belong to no sweep and checkpoint files no job can use.
    Gc(gc_cmd::GcArgs),
}

/// Runs the command line and returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(message) = crate::nn::simd::selected() {
        eprintln!("farm: {message}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Env(command) => env_cmd::run(command),
        Command::Train(args) => train_cmd::run(&args),
        Command::Eval(args) => eval_cmd::run(&args),
        Command::Plan(args) => plan_cmd::run(&args),
        Command::Run(args) => run_cmd::run(&args),
        Command::Status(args) => report_cmd::status(&args),
        Command::Compare(args) => compare_cmd::run(&args),
        Command::Export(command) => export_cmd::run(&command),
        Command::Report(args) => report_cmd::report(&args),
        Command::Plot(args) => plot_cmd::run(&args),
        Command::Merge(args) => cluster_cmd::merge(&args),
        Command::Slurm(args) => cluster_cmd::slurm(&args),
        Command::Verify(args) => verify_cmd::run(&args),
        Command::Verdicts(args) => verdicts_cmd::run(&args),
        Command::Gc(args) => gc_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) if is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("farm: {err:#}");
            let usage = err
                .chain()
                .any(|cause| cause.is::<UsageError>() || cause.is::<crate::config::ConfigError>());
            let left_pending = err.chain().any(|cause| cause.is::<LeftPending>());
            ExitCode::from(match (usage, left_pending) {
                (true, _) => 2,
                (false, true) => 3,
                (false, false) => 1,
            })
        }
    }
}

/// A closed stdout (`farm env rollout | head`) is the reader's choice, not an error.
fn is_broken_pipe(err: &anyhow::Error) -> bool {
    use std::io::ErrorKind::BrokenPipe;
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == BrokenPipe)
            || cause
                .downcast_ref::<serde_json::Error>()
                .is_some_and(|e| e.io_error_kind() == Some(BrokenPipe))
    })
}
