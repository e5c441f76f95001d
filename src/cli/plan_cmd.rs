//! `farm plan`: the jobs a manifest expands into.

use super::UsageError;
use crate::farm::manifest::Manifest;
use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The experiment manifest (JSON).
    manifest: PathBuf,
    /// Print the jobs as JSON (one array, with full resolved configs).
    #[arg(long)]
    json: bool,
}

/// Reads, validates and expands a manifest; errors name the file and the JSON path.
pub fn load(path: &PathBuf) -> Result<(Manifest, Vec<crate::farm::manifest::Job>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("failed to read manifest {}", path.display()))?;
    let manifest =
        Manifest::parse(&text).map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    let jobs = manifest
        .expand()
        .map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    Ok((manifest, jobs))
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let (manifest, jobs) = load(&args.manifest)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        let rows: Vec<_> = jobs
            .iter()
            .map(
                |j| json!({"key": j.key, "variant": j.variant, "axes": j.axes, "config": j.config}),
            )
            .collect();
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&json!({"sweep": manifest.name, "jobs": rows}))?
        )?;
        return Ok(());
    }
    writeln!(out, "sweep {}: {} jobs", manifest.name, jobs.len())?;
    if !manifest.description.is_empty() {
        writeln!(out, "{}", manifest.description)?;
    }
    writeln!(
        out,
        "{:>4}  {:<12}  {:<6}  {:<8}  {:<10}  {:<10}  axes",
        "#", "key", "algo", "env", "difficulty", "budget"
    )?;
    for (i, job) in jobs.iter().enumerate() {
        let c = &job.config;
        let difficulty = match &c.env {
            crate::env::EnvConfig::Auv(auv) => auv.difficulty.as_str(),
            crate::env::EnvConfig::Pendulum(_) => "-",
        };
        let budget = match (c.budget.episodes, c.budget.env_steps) {
            (Some(e), _) => format!("{e} ep"),
            (None, Some(s)) => format!("{s} steps"),
            _ => "-".into(),
        };
        let mut axes: Vec<String> = job.variant.iter().map(|v| format!("variant={v}")).collect();
        axes.extend(job.axes.iter().map(|(k, v)| format!("{k}={v}")));
        writeln!(
            out,
            "{:>4}  {:<12}  {:<6}  {:<8}  {:<10}  {:<10}  {}",
            i,
            &job.key[..12],
            c.algorithm.as_str(),
            match c.env.kind() {
                crate::env::EnvKind::Auv => "auv",
                crate::env::EnvKind::Pendulum => "pendulum",
            },
            difficulty,
            budget,
            axes.join(" ")
        )?;
    }
    Ok(())
}
