//! Experiment manifests: a base run config, a grid of axes to cross, and named variants.
//!
//! ```json
//! {
//!   "name": "ablation_arms",
//!   "description": "APPO with 6, 9 and 12 arms (paper Fig. 3b)",
//!   "base": {"algorithm": "appo", "env": {"kind": "auv"}, "budget": {"episodes": 1000}},
//!   "grid": {"appo.arms": ["arms6", "arms9", "arms12"], "seed": {"range": [0, 5]}},
//!   "variants": [{"name": "ppo", "set": {"algorithm": "ppo"}, "grid": {"seed": {"range": [0, 5]}}}]
//! }
//! ```
//!
//! Expansion: the base (unless `include_base` is false) and every variant each make a
//! group; a group's config is the base with the variant's `set` paths applied, crossed
//! with its grid (the variant's own `grid`, or else the top-level grid without the axes
//! the variant sets). Every combination is resolved into a full `RunConfig` and validated
//! before anything runs; all errors name the JSON path they are about.

use crate::algo::{LEARNER_SECTIONS, RunConfig};
use crate::config::ConfigError;
use crate::search::{Bracket, BudgetUnit, Search, Trial};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// The values one grid axis takes: a list, or `{"range": [start, end]}` (end exclusive).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Axis(pub Vec<Value>);

impl<'de> Deserialize<'de> for Axis {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match Value::deserialize(deserializer)? {
            Value::Array(values) => Ok(Axis(values)),
            Value::Object(map) if map.len() == 1 && map.contains_key("range") => {
                let range: [i64; 2] = serde_json::from_value(map["range"].clone())
                    .map_err(|_| D::Error::custom("`range` must be [start, end] with integers"))?;
                // In i128: the width of [i64::MIN, i64::MAX] overflows an i64.
                if range[1] as i128 - range[0] as i128 > 100_000 {
                    return Err(D::Error::custom("a range may hold at most 100000 values"));
                }
                Ok(Axis((range[0]..range[1]).map(Value::from).collect()))
            }
            _ => Err(D::Error::custom(
                "an axis is a list of values or {\"range\": [start, end]}",
            )),
        }
    }
}

/// A named group of jobs outside the main grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its name, recorded with each of its jobs.
    pub name: String,
    /// How legends and tables name its groups ("APPO, random ε"), instead of words made
    /// from its name; the grid's values that tell its groups apart are added after it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Config paths set for this variant (e.g. `{"algorithm": "sac"}`).
    #[serde(default)]
    pub set: BTreeMap<String, Value>,
    /// Its own grid; without one, the top-level grid minus the axes `set` fixes.
    #[serde(default)]
    pub grid: Option<BTreeMap<String, Axis>>,
}

/// An experiment manifest (see the module docs and `docs/MANIFEST.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// The sweep's name.
    pub name: String,
    /// What it is for.
    #[serde(default)]
    pub description: String,
    /// A partial run config shared by every job.
    #[serde(default = "empty_object")]
    pub base: Value,
    /// Axes crossed with each other: config path → values.
    #[serde(default)]
    pub grid: BTreeMap<String, Axis>,
    /// Named groups outside the grid.
    #[serde(default)]
    pub variants: Vec<Variant>,
    /// Whether the base itself (crossed with the grid) is a group.
    #[serde(default = "yes")]
    pub include_base: bool,
    /// The most jobs the sweep may expand to ([`DEFAULT_MAX_JOBS`] unless raised here): a
    /// grid's product is checked before anything is allocated for it.
    #[serde(default = "default_max_jobs")]
    pub max_jobs: u64,
    /// An adaptive search instead of a grid: trials drawn from a space, stopped early by
    /// successive halving or Hyperband (`search.rs`, docs/MANIFEST.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<Search>,
}

/// A search manifest's trials: the brackets, each trial's drawn values and its job (the
/// jobs in trial order, as [`Manifest::expand`] returns them).
#[derive(Debug, Clone)]
pub struct SearchPlan {
    /// The manifest's `search` section.
    pub search: Search,
    /// The full budget, in the search's unit.
    pub max_budget: u64,
    /// Its brackets (one for successive halving).
    pub brackets: Vec<Bracket>,
    /// Every trial, bracket by bracket.
    pub trials: Vec<Trial>,
    /// Each trial's job.
    pub jobs: Vec<Job>,
    /// The manifest's `base`, which a PBT member's perturbed values are set into.
    pub base: Value,
}

impl SearchPlan {
    /// Each trial's job key, in trial order (what ties are broken by).
    pub fn keys(&self) -> Vec<String> {
        self.jobs.iter().map(|j| j.key.clone()).collect()
    }

    /// How many rounds shards of the search run, meeting at a merged store after each:
    /// a round decides at most one more rung of every bracket, so the longest bracket's
    /// rung count.
    pub fn rounds(&self) -> usize {
        self.brackets
            .iter()
            .map(|b| b.budgets.len())
            .max()
            .unwrap_or(0)
    }
}

/// How many jobs a manifest may expand to unless its `max_jobs` says otherwise.
pub const DEFAULT_MAX_JOBS: u64 = 1_000_000;

fn default_max_jobs() -> u64 {
    DEFAULT_MAX_JOBS
}

/// Refuses a sweep or variant name that could not safely name a file (figures go to
/// `<out>/<sweep>/`): 1–100 of `A–Z a–z 0–9 . _ - +`, not starting with `.` or `-`.
pub fn check_name(name: &str) -> Result<(), String> {
    let allowed = |c: char| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-' | '+');
    if name.is_empty() || name.len() > 100 {
        return Err("must be 1 to 100 characters".into());
    }
    if !name.chars().all(allowed) || name.starts_with(['.', '-']) {
        return Err(format!(
            "`{name}` may use only letters, digits, `.`, `_`, `-` and `+`, and not start with `.` or `-`"
        ));
    }
    Ok(())
}

fn empty_object() -> Value {
    Value::Object(Default::default())
}

fn yes() -> bool {
    true
}

/// One training run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Stable identity: 32 hex digits of the FNV-1a-128 hash of the canonical config.
    pub key: String,
    /// The variant that produced it, or `None` for the base grid.
    pub variant: Option<String>,
    /// The axis values that distinguish it (grid path → value).
    pub axes: BTreeMap<String, Value>,
    /// The fully resolved config.
    pub config: RunConfig,
}

impl Manifest {
    /// Parses and checks a manifest's JSON text, naming the path of the first problem.
    pub fn parse(text: &str) -> Result<Manifest, ConfigError> {
        let manifest: Manifest = crate::config::from_str(text)?;
        check_name(&manifest.name).map_err(|e| ConfigError::new("name", e))?;
        for (i, variant) in manifest.variants.iter().enumerate() {
            check_name(&variant.name)
                .map_err(|e| ConfigError::new(format!("variants[{i}].name"), e))?;
        }
        if !manifest.base.is_object() {
            return Err(ConfigError::new(
                "base",
                "must be an object (a partial run config)",
            ));
        }
        Ok(manifest)
    }

    /// A search manifest's trials and their jobs (`None` for a grid manifest).
    pub fn search_plan(&self) -> Result<Option<SearchPlan>, ConfigError> {
        let Some(search) = &self.search else {
            return Ok(None);
        };
        if !self.grid.is_empty() || !self.variants.is_empty() || !self.include_base {
            return Err(ConfigError::new(
                "search",
                "a search draws its trials from `search.space`, so its manifest has no `grid`, `variants` or `include_base`: put a grid axis into the space as a `choice`, or run the grid as a manifest of its own",
            ));
        }
        let base = RunConfig::resolve(&self.base)?;
        let max_budget = match search.budget {
            BudgetUnit::Episodes => base.budget.episodes,
            BudgetUnit::EnvSteps => base.budget.env_steps,
        };
        search.validate(max_budget)?;
        let max_budget = max_budget.expect("validated");
        let brackets = search.brackets(max_budget);
        let total: usize = brackets.iter().map(|b| b.trials).sum();
        if total as u64 > self.max_jobs {
            return Err(ConfigError::new(
                "search.method",
                format!(
                    "the search draws {total} trials, more than max_jobs = {}",
                    self.max_jobs
                ),
            ));
        }
        let mut jobs: Vec<Job> = Vec::with_capacity(total);
        let mut seen = std::collections::BTreeSet::new();
        let trials = search.draw(&brackets, |values| {
            let config = RunConfig::resolve(&Search::apply(&self.base, values)).map_err(|e| {
                ConfigError::new(
                    e.path.clone(),
                    format!(
                        "{} (in trial {}{})",
                        e.message,
                        jobs.len(),
                        describe(values)
                    ),
                )
            })?;
            let key = job_key(&config);
            if !seen.insert(key.clone()) {
                return Ok(false);
            }
            jobs.push(Job {
                key,
                variant: None,
                axes: values.clone(),
                config,
            });
            Ok(true)
        })?;
        Ok(Some(SearchPlan {
            search: search.clone(),
            max_budget,
            brackets,
            trials,
            jobs,
            base: self.base.clone(),
        }))
    }

    /// Expands into jobs, in a deterministic order; every job is resolved and validated.
    /// A search manifest's jobs are its trials ([`Manifest::search_plan`]).
    pub fn expand(&self) -> Result<Vec<Job>, ConfigError> {
        if let Some(plan) = self.search_plan()? {
            return Ok(plan.jobs);
        }
        // (variant, JSON path of its grid, the grid it is crossed with)
        let mut groups: Vec<(Option<&Variant>, String, BTreeMap<String, Axis>)> = Vec::new();
        if self.include_base {
            groups.push((None, "grid".into(), self.grid.clone()));
        }
        for (i, variant) in self.variants.iter().enumerate() {
            let grid = variant.grid.clone().unwrap_or_else(|| {
                let mut grid = self.grid.clone();
                grid.retain(|path, _| !variant.set.contains_key(path));
                grid
            });
            groups.push((Some(variant), format!("variants[{i}].grid"), grid));
        }
        if groups.is_empty() {
            return Err(ConfigError::new(
                "",
                "no jobs: include_base is false and there are no variants",
            ));
        }
        let mut names = std::collections::BTreeSet::new();
        for (i, variant) in self.variants.iter().enumerate() {
            if variant.name.trim().is_empty() || !names.insert(variant.name.as_str()) {
                return Err(ConfigError::new(
                    format!("variants[{i}].name"),
                    "must be a unique, non-empty name",
                ));
            }
        }

        // Count before expanding: two 100,000-value axes must not allocate 10^10 jobs.
        let mut total: u64 = 0;
        for (_, _, grid) in &groups {
            let product = grid
                .values()
                .try_fold(1u64, |n, axis| n.checked_mul(axis.0.len() as u64));
            total = product
                .and_then(|p| total.checked_add(p))
                .unwrap_or(u64::MAX);
        }
        if total > self.max_jobs {
            return Err(ConfigError::new(
                "grid",
                format!(
                    "the sweep expands to {} jobs, more than max_jobs = {}: shrink the grid, or raise `max_jobs` if you mean it",
                    if total == u64::MAX {
                        "over 2^64".to_string()
                    } else {
                        total.to_string()
                    },
                    self.max_jobs
                ),
            ));
        }

        let mut jobs: Vec<Job> = Vec::with_capacity(total as usize);
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for (variant, grid_path, grid) in groups {
            let mut base = self.base.clone();
            if let Some(variant) = variant {
                for (path, value) in &variant.set {
                    set_path(&mut base, path, value.clone());
                }
            }
            for (path, axis) in &grid {
                if axis.0.is_empty() {
                    return Err(ConfigError::new(
                        format!("{grid_path}.{path}"),
                        "an axis needs at least one value",
                    ));
                }
            }
            // Resolving and hashing a job's config is most of an expansion's time and
            // independent per job: in parallel, collected in order, so the jobs and the
            // first error reported are what a sequential expansion gives.
            let resolved: Vec<Result<Job, ConfigError>> = cartesian(&grid)
                .into_par_iter()
                .map(|combination| {
                    let mut config = base.clone();
                    for (path, value) in &combination {
                        set_path(&mut config, path, value.clone());
                    }
                    let resolved = RunConfig::resolve(&config).map_err(|e| {
                        let origin = match variant {
                            Some(v) => format!("variant `{}`", v.name),
                            None => "the base grid".into(),
                        };
                        let at = describe(&combination);
                        ConfigError::new(e.path.clone(), format!("{} (in {origin}{at})", e.message))
                    })?;
                    Ok(Job {
                        key: job_key(&resolved),
                        variant: variant.map(|v| v.name.clone()),
                        axes: combination,
                        config: resolved,
                    })
                })
                .collect();
            for job in resolved {
                let job = job?;
                if let Some(&other) = seen.get(&job.key) {
                    return Err(ConfigError::new(
                        grid_path.clone(),
                        format!(
                            "duplicate job: {}{} resolves to the same config as job {other} ({}{})",
                            variant.map_or("the base grid".to_string(), |v| format!(
                                "variant `{}`",
                                v.name
                            )),
                            describe(&job.axes),
                            jobs[other]
                                .variant
                                .as_deref()
                                .map_or("the base grid".to_string(), |v| format!("variant `{v}`")),
                            describe(&jobs[other].axes),
                        ),
                    ));
                }
                seen.insert(job.key.clone(), jobs.len());
                jobs.push(job);
            }
        }
        Ok(jobs)
    }
}

fn describe(axes: &BTreeMap<String, Value>) -> String {
    if axes.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = axes.iter().map(|(k, v)| format!("{k}={v}")).collect();
    format!(" at {}", parts.join(", "))
}

/// Every combination of the axes' values, the last axis varying fastest.
fn cartesian(grid: &BTreeMap<String, Axis>) -> Vec<BTreeMap<String, Value>> {
    let mut combinations = vec![BTreeMap::new()];
    for (path, axis) in grid {
        combinations = combinations
            .into_iter()
            .flat_map(|partial| {
                axis.0.iter().map(move |value| {
                    let mut next = partial.clone();
                    next.insert(path.clone(), value.clone());
                    next
                })
            })
            .collect();
    }
    combinations
}

pub use crate::config::set_path;

/// The job key: FNV-1a-128 over the canonical JSON of the resolved config — every object's
/// keys sorted, at every depth — so it depends on the config alone, never on how it was
/// written or which crate features order serde_json's maps. Only the sections the
/// algorithm reads count: a SAC job keeps its key (and its stored results) when PPO's or
/// the bandit's defaults change, and a PPO job when SAC's do.
pub fn job_key(config: &RunConfig) -> String {
    let mut value = serde_json::to_value(config).expect("configs serialise");
    let sections = value.as_object_mut().expect("a run config is an object");
    for section in LEARNER_SECTIONS {
        if !config.algorithm.sections().contains(&section) {
            sections.remove(section);
        }
    }
    let mut canonical = Vec::with_capacity(4096);
    write_canonical(&value, &mut canonical);
    bytes_key(&canonical)
}

/// 32 hex digits of the mixed FNV-1a-128 hash of `bytes`: a job key ([`job_key`]), or a
/// PBT segment's (`crate::pbt`), whose bytes name its config and where it starts.
pub fn bytes_key(canonical: &[u8]) -> String {
    const OFFSET: u128 = 0x6c62272e07bb014262b821756295c58d;
    const PRIME: u128 = 0x0000000001000000000000000000013B;
    let mut hash = canonical
        .iter()
        .fold(OFFSET, |h, &byte| (h ^ byte as u128).wrapping_mul(PRIME));
    // FNV's last bytes barely reach the high digits; a final xorshift-multiply mix makes
    // every digit depend on every byte, so short key prefixes tell jobs apart.
    const MIX: u128 = 0x9E37_79B9_7F4A_7C15_F39C_C060_5CED_C835;
    hash ^= hash >> 64;
    hash = hash.wrapping_mul(MIX);
    hash ^= hash >> 61;
    hash = hash.wrapping_mul(MIX);
    hash ^= hash >> 64;
    format!("{hash:032x}")
}

fn write_canonical(value: &Value, out: &mut Vec<u8>) {
    match value {
        Value::Object(map) => {
            let mut entries: Vec<(&String, &Value)> = map.iter().collect();
            // Sorted already unless serde_json keeps insertion order somewhere.
            if !entries.is_sorted_by(|a, b| a.0 <= b.0) {
                entries.sort_by(|a, b| a.0.cmp(b.0));
            }
            out.push(b'{');
            for (i, (key, item)) in entries.into_iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                write_compact(key, out);
                out.push(b':');
                write_canonical(item, out);
            }
            out.push(b'}');
        }
        Value::Array(items) => {
            out.push(b'[');
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    out.push(b',');
                }
                write_canonical(item, out);
            }
            out.push(b']');
        }
        scalar => write_compact(scalar, out),
    }
}

/// Compact JSON of a key or a scalar, straight into the canonical text (what `Value`'s
/// `to_string` gives, without its allocation).
fn write_compact<T: serde::Serialize + ?Sized>(value: &T, out: &mut Vec<u8>) {
    serde_json::to_writer(&mut *out, value).expect("keys and scalars serialise");
}
