//! `farm verdicts CLAIMS`: every claim of a claims file decided by the one rule of
//! `report::verdicts`, from the stores the file names, as the reading × claim table.

use super::UsageError;
use super::common::{BootstrapArgs, open_existing, read_input};
use super::compare_cmd::{groups_and_tasks, window_group_scores};
use super::report_cmd::Format;
use crate::farm::store::Store;
use crate::report::compare::{self, Comparison, Window};
use crate::report::verdicts::{self, ClaimsFile, Verdict};
use anyhow::{Result, bail};
use clap::Args;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct VerdictsArgs {
    /// The claims file (JSON; docs/REPORTING.md, "Verdicts").
    claims: PathBuf,
    /// Read each reading's store from this directory instead of the working directory.
    #[arg(long, value_name = "DIR")]
    root: Option<PathBuf>,
    /// Output format (md or json).
    #[arg(long, value_enum, default_value_t = Format::Md)]
    format: Format,
    /// Compare the table with the one DOC holds between `<!-- farm verdicts -->` and
    /// `<!-- end farm verdicts -->` (exit 1 at a difference, naming the first line).
    #[arg(long, value_name = "DOC", conflicts_with = "update")]
    check: Option<PathBuf>,
    /// Write the table into DOC between those two lines.
    #[arg(long, value_name = "DOC")]
    update: Option<PathBuf>,
    #[command(flatten)]
    bootstrap: BootstrapArgs,
}

/// The lines a document marks its generated verdicts table with.
const BEGIN: &str = "<!-- farm verdicts -->";
const END: &str = "<!-- end farm verdicts -->";

/// `doc`'s text before the table, the table, and the text after it.
fn split_doc<'a>(doc: &'a str, path: &Path) -> Result<(&'a str, &'a str, &'a str)> {
    let missing = || {
        UsageError(format!(
            "{}: no table between the lines `{BEGIN}` and `{END}`",
            path.display()
        ))
    };
    let start = doc.find(BEGIN).ok_or_else(missing)? + BEGIN.len();
    let end = start + doc[start..].find(END).ok_or_else(missing)?;
    Ok((&doc[..start], &doc[start..end], &doc[end..]))
}

/// One decided claim: a cell of the table.
#[derive(Debug, Serialize)]
struct Cell {
    reading: String,
    claim: String,
    sweep: String,
    window: String,
    measure: &'static str,
    x: String,
    y: String,
    direction: &'static str,
    pairs: usize,
    x_wins: usize,
    effect: f64,
    low: f64,
    high: f64,
    p: f64,
    p_exact: bool,
    family: String,
    p_holm: f64,
    verdict: &'static str,
}

pub fn run(args: &VerdictsArgs) -> Result<()> {
    let bootstrap = args.bootstrap.bootstrap()?;
    if args.format == Format::Csv {
        bail!(UsageError("--format: md or json".into()));
    }
    let file: ClaimsFile = crate::config::from_str(&read_input(&args.claims, "claims file")?)
        .map_err(|e| UsageError(format!("claims file {}: {e}", args.claims.display())))?;
    let mut stores: BTreeMap<PathBuf, Store> = BTreeMap::new();
    let mut cells = Vec::new();
    for reading in &file.readings {
        let mut decided: Vec<(Comparison, &verdicts::Claim)> = Vec::new();
        for claim in &reading.claims {
            let db = args
                .root
                .as_deref()
                .unwrap_or(Path::new(""))
                .join(claim.db.as_ref().unwrap_or(&reading.db));
            if !stores.contains_key(&db) {
                stores.insert(db.clone(), open_existing(&db)?);
            }
            let store = &stores[&db];
            let context = |what: String| {
                UsageError(format!(
                    "{}: reading {}, claim {} ({} − {}): {what}",
                    args.claims.display(),
                    reading.name,
                    claim.claim,
                    claim.x,
                    claim.y
                ))
            };
            let window = Window::parse(&claim.window).map_err(context)?;
            let jobs = store.jobs(&claim.sweep)?;
            if jobs.is_empty() {
                bail!(context(format!(
                    "sweep {} has no jobs in {}",
                    claim.sweep,
                    db.display()
                )));
            }
            let (groups, tasks) = groups_and_tasks(&jobs, &claim.group_by)?;
            let scores = window_group_scores(store, &groups, &tasks, window)?;
            let find = |label: &str| {
                scores.iter().find(|g| g.label == label).ok_or_else(|| {
                    context(format!(
                        "no group {label} in sweep {}; its groups are: {}",
                        claim.sweep,
                        scores
                            .iter()
                            .map(|g| g.label.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ))
                })
            };
            let (x, y) = (find(&claim.x)?, find(&claim.y)?);
            let comparison = compare::compare(&window.name(), x, y, &bootstrap)
                .ok_or_else(|| context("the two groups have no run in common".into()))?;
            decided.push((comparison, claim));
        }
        // Holm within each family of this reading, on the measure each claim compares.
        let mut adjusted = vec![f64::NAN; decided.len()];
        let mut families: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
        for (i, (_, claim)) in decided.iter().enumerate() {
            families.entry(claim.family.as_str()).or_default().push(i);
        }
        for members in families.values() {
            let p: Vec<f64> = members
                .iter()
                .map(|&i| p_of(&decided[i].0, decided[i].1.measure).p)
                .collect();
            for (&i, q) in members.iter().zip(crate::report::stats::holm(&p)) {
                adjusted[i] = q;
            }
        }
        for ((comparison, claim), p_holm) in decided.iter().zip(adjusted) {
            let interval = comparison.studentized[claim.measure.index()];
            let p = p_of(comparison, claim.measure);
            let verdict = verdicts::decide(
                comparison.pairs,
                interval.low,
                interval.high,
                p_holm,
                claim.direction,
            );
            cells.push(Cell {
                reading: reading.name.clone(),
                claim: claim.claim.clone(),
                sweep: claim.sweep.clone(),
                window: comparison.window.clone(),
                measure: claim.measure.as_str(),
                x: claim.x.clone(),
                y: claim.y.clone(),
                direction: match claim.direction {
                    verdicts::Direction::Greater => ">",
                    verdicts::Direction::Less => "<",
                },
                pairs: comparison.pairs,
                x_wins: wins(comparison, claim.measure),
                effect: interval.estimate,
                low: interval.low,
                high: interval.high,
                p: p.p,
                p_exact: p.exact,
                family: claim.family.clone(),
                p_holm,
                verdict: verdict.as_str(),
            });
        }
    }
    if args.format == Format::Json {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{}", serde_json::to_string_pretty(&cells)?)?;
        return Ok(());
    }
    let mut table = Vec::new();
    write_markdown(&mut table, &cells, &bootstrap)?;
    let table = String::from_utf8(table).expect("the table is text");
    if let Some(path) = &args.check {
        let doc = read_input(path, "document")?;
        let (_, held, _) = split_doc(&doc, path)?;
        if held.trim() != table.trim() {
            let first = held
                .trim()
                .lines()
                .zip(table.trim().lines())
                .find(|(a, b)| a != b)
                .map_or("the tables differ in length".to_string(), |(a, b)| {
                    format!("the document has\n  {a}\nthe stores give\n  {b}")
                });
            bail!(
                "{}'s verdicts table is not what {} gives from the stores: {first}\n(rerun `farm verdicts {} --update {}`)",
                path.display(),
                args.claims.display(),
                args.claims.display(),
                path.display()
            );
        }
        println!(
            "{}: its verdicts table is the stores' ({} claims)",
            path.display(),
            cells.len()
        );
        return Ok(());
    }
    if let Some(path) = &args.update {
        let doc = read_input(path, "document")?;
        let (before, _, after) = split_doc(&doc, path)?;
        let text = format!("{before}\n{}\n{after}", table.trim());
        super::output::check_output(path, None)?;
        std::fs::write(path, text)
            .map_err(|e| anyhow::anyhow!("failed to write {}: {e}", path.display()))?;
        println!(
            "{}: verdicts table written ({} claims)",
            path.display(),
            cells.len()
        );
        return Ok(());
    }
    std::io::stdout().lock().write_all(table.as_bytes())?;
    Ok(())
}

fn write_markdown(
    out: &mut impl Write,
    cells: &[Cell],
    bootstrap: &crate::report::stats::Bootstrap,
) -> Result<()> {
    writeln!(
        out,
        "X − Y paired by task and seed; {:.0} % studentised-bootstrap interval ({} resamples); exact paired permutation p, Holm-adjusted within the claim's family in its reading; the rule of docs/REPORTING.md (\"Verdicts\"): fewer than {} pairs decide nothing.\n",
        100.0 * bootstrap.confidence,
        bootstrap.resamples,
        verdicts::MIN_PAIRS
    )?;
    writeln!(
        out,
        "| reading | claim | sweep | window | measure | paper says | pairs | X ahead | X − Y [95 %] | p | family | p (Holm) | verdict |"
    )?;
    writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|---|---|")?;
    for c in cells {
        writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} {} {} | {} | {} | {} | {:.4} | {} | {:.4} | **{}** |",
            c.reading,
            c.claim,
            c.sweep,
            c.window,
            c.measure,
            c.x,
            c.direction,
            c.y,
            c.pairs,
            c.x_wins,
            effect(c),
            c.p,
            c.family,
            c.p_holm,
            c.verdict
        )?;
    }
    write_matrix(out, cells)?;
    let more = cells
        .iter()
        .filter(|c| c.verdict == Verdict::MoreSeeds.as_str())
        .count();
    if more > 0 {
        writeln!(
            out,
            "\n{more} of {} claims have fewer than {} pairs: no interval holds its level there, so they wait for more seeds.",
            cells.len(),
            verdicts::MIN_PAIRS
        )?;
    }
    Ok(())
}

/// The same cells as the reading × claim table: a row per reading, a column per claim
/// (in the order the file first names them), each claim of a cell with its comparison.
fn write_matrix(out: &mut impl Write, cells: &[Cell]) -> Result<()> {
    let mut readings: Vec<&str> = Vec::new();
    let mut claims: Vec<&str> = Vec::new();
    for c in cells {
        if !readings.contains(&c.reading.as_str()) {
            readings.push(&c.reading);
        }
        if !claims.contains(&c.claim.as_str()) {
            claims.push(&c.claim);
        }
    }
    writeln!(out, "\nThe same, reading × claim (X − Y [95 %], pairs):\n")?;
    writeln!(out, "| reading | {} |", claims.join(" | "))?;
    writeln!(out, "|---|{}", "---|".repeat(claims.len()))?;
    for reading in readings {
        let row: Vec<String> = claims
            .iter()
            .map(|claim| {
                cells
                    .iter()
                    .filter(|c| c.reading == reading && c.claim == *claim)
                    .map(|c| {
                        format!(
                            "**{}**: {} − {} {}, {}",
                            c.verdict,
                            c.x,
                            c.y,
                            effect(c),
                            c.pairs
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .collect();
        writeln!(out, "| {reading} | {} |", row.join(" | "))?;
    }
    Ok(())
}

fn p_of(c: &Comparison, measure: verdicts::Measure) -> crate::report::stats::PValue {
    match measure {
        verdicts::Measure::Return => c.return_p,
        verdicts::Measure::Success => c.success_p,
        verdicts::Measure::Variance => c.variance_p,
    }
}

/// Pairs in which X's measure is the higher.
fn wins(c: &Comparison, measure: verdicts::Measure) -> usize {
    c.x_ahead[measure.index()]
}

/// A cell's X − Y with its interval, "+182 [+59, +301]".
fn effect(c: &Cell) -> String {
    format!(
        "{} [{}, {}]",
        number(c.effect, c.measure),
        number(c.low, c.measure),
        number(c.high, c.measure)
    )
}

/// A value as the table shows it: returns whole, rates to two places, variances in
/// millions.
fn number(value: f64, measure: &str) -> String {
    match measure {
        "success" => format!("{value:+.2}"),
        "variance" => format!("{:+.2} M", value / 1e6),
        _ => format!("{value:+.0}"),
    }
}
