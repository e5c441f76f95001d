//! `farm plan`: the jobs a manifest expands into, and what the store already has of them.

use anyhow::Result;
use clap::Args;
use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// The experiment manifest (JSON).
    manifest: PathBuf,
    /// Print the jobs as JSON (one array, with full resolved configs).
    #[arg(long)]
    json: bool,
    /// The store to look up what is already done (read if it exists, never created).
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
}

pub fn run(args: &PlanArgs) -> Result<()> {
    let (manifest, jobs, _) = super::common::load_manifest(&args.manifest)?;
    // Each job's status in the store, or "new".
    let known: HashMap<String, String> = if args.db.exists() {
        super::common::open_existing(&args.db)?.statuses()?
    } else {
        HashMap::new()
    };
    let status_of = |key: &str| known.get(key).map_or("new", String::as_str);
    let mut out = BufWriter::new(std::io::stdout().lock());
    if args.json {
        // Streamed a job at a time: 100,000 jobs as one JSON value took 2.9 GB.
        write!(
            out,
            "{{\n  \"sweep\": {},\n  \"jobs\": [",
            serde_json::to_string(&manifest.name)?
        )?;
        // Serialised from the job itself, not through a `Value` tree: building that tree
        // was half of the time.
        #[derive(serde::Serialize)]
        struct Row<'a> {
            key: &'a str,
            status: &'a str,
            variant: Option<&'a str>,
            axes: &'a std::collections::BTreeMap<String, serde_json::Value>,
            config: &'a crate::algo::RunConfig,
        }
        for (i, j) in jobs.iter().enumerate() {
            let row = Row {
                key: &j.key,
                status: status_of(&j.key),
                variant: j.variant.as_deref(),
                axes: &j.axes,
                config: &j.config,
            };
            out.write_all(if i == 0 { b"\n" } else { b",\n" })?;
            serde_json::to_writer_pretty(&mut out, &row)?;
        }
        writeln!(out, "\n  ]\n}}")?;
        out.flush()?;
        return Ok(());
    }
    let done = jobs.iter().filter(|j| status_of(&j.key) == "done").count();
    writeln!(
        out,
        "sweep {}: {} jobs, {} already done in {}",
        manifest.name,
        jobs.len(),
        done,
        args.db.display()
    )?;
    if !manifest.description.is_empty() {
        writeln!(out, "{}", manifest.description)?;
    }
    writeln!(
        out,
        "{:>4}  {:<12}  {:<8}  {:<6}  {:<8}  {:<10}  {:<10}  axes",
        "#", "key", "status", "algo", "env", "difficulty", "budget"
    )?;
    for (i, job) in jobs.iter().enumerate() {
        let c = &job.config;
        let (env, difficulty) = match &c.env {
            crate::env::EnvConfig::Auv(auv) => ("auv", auv.difficulty.as_str()),
            crate::env::EnvConfig::Pendulum(_) => ("pendulum", "-"),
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
            "{:>4}  {:<12}  {:<8}  {:<6}  {:<8}  {:<10}  {:<10}  {}",
            i,
            &job.key[..12],
            status_of(&job.key),
            c.algorithm.as_str(),
            env,
            difficulty,
            budget,
            axes.join(" ")
        )?;
    }
    out.flush()?;
    Ok(())
}
