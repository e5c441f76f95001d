//! `farm plot`: the paper's figures (and the bandit's) from a store, as SVG and PNG.

use super::common::{BootstrapArgs, chosen_sweeps, dimensions, open_existing};
use crate::plot::{self, FigureOptions};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The SQLite store.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// The sweep (default: every sweep in the store).
    #[arg(long)]
    sweep: Option<String>,
    /// Directory for the figures; each sweep gets a subdirectory.
    #[arg(long, default_value = "results/figures")]
    out: PathBuf,
    /// One line, bar or panel per group of these dimensions, comma-separated (as for
    /// `farm report`). Default: the variant and every grid axis except `seed`.
    #[arg(long, value_delimiter = ',')]
    group_by: Option<Vec<String>>,
    /// Reward curves: trailing moving-average window in episodes (1 for none).
    #[arg(long, default_value_t = 20)]
    smoothing: usize,
    #[command(flatten)]
    bootstrap: BootstrapArgs,
    /// Also draw the paper's Fig. 3 layout, `<out>/fig3_panels.svg`: one panel per sweep
    /// given, in order (the paper's: the comparison, the arm ablation, the generalisation
    /// sweep), each grouped by its own default dimensions.
    #[arg(long, value_delimiter = ',', value_name = "SWEEP,SWEEP,…")]
    fig3_panels: Option<Vec<String>>,
}

pub fn run(args: &PlotArgs) -> Result<()> {
    let store = open_existing(&args.db)?;
    let bootstrap = args.bootstrap.bootstrap()?;
    let mut out = std::io::stdout().lock();
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs = store.jobs(&sweep)?;
        let options = FigureOptions {
            group_by: dimensions(&jobs, &args.group_by)?,
            smoothing: args.smoothing.max(1),
            bootstrap,
        };
        let (figures, skipped) = plot::sweep_figures(&store, &sweep, &jobs, &options)?;
        // The name comes from the store, which any program may have written: check it
        // before it becomes a path.
        crate::farm::manifest::check_name(&sweep).map_err(|e| {
            super::UsageError(format!(
                "sweep name in {}: {e}; refusing to build a path from it",
                args.db.display()
            ))
        })?;
        let dir = args.out.join(&sweep);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("failed to create {}", dir.display()))?;
        for figure in &figures {
            write_figure(&mut out, &dir, figure, &args.db)?;
        }
        for note in skipped {
            writeln!(out, "skipped {note}")?;
        }
    }
    if let Some(sweeps) = &args.fig3_panels {
        let figure = fig3_panels(&store, &args.db, sweeps, args.smoothing, bootstrap)?;
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("failed to create {}", args.out.display()))?;
        write_figure(&mut out, &args.out, &figure, &args.db)?;
    }
    Ok(())
}

/// The paper's Fig. 3 layout of `sweeps` (one panel each, in order, each grouped by its
/// own default dimensions), for `farm plot` and the HTML page alike.
pub(crate) fn fig3_panels(
    store: &crate::farm::store::Store,
    db: &std::path::Path,
    sweeps: &[String],
    smoothing: usize,
    bootstrap: crate::report::stats::Bootstrap,
) -> Result<plot::Figure> {
    let known = store.sweeps()?;
    let mut panels = Vec::new();
    for sweep in sweeps {
        if !known.contains(sweep) {
            bail!(super::UsageError(format!(
                "--fig3-panels: no sweep {sweep} in {} (it has: {})",
                db.display(),
                known.join(", ")
            )));
        }
        let jobs = store.jobs(sweep)?;
        let dims = dimensions(&jobs, &None)?;
        panels.push((sweep.clone(), jobs, dims));
    }
    let options = FigureOptions {
        group_by: Vec::new(),
        smoothing: smoothing.max(1),
        bootstrap,
    };
    Ok(plot::fig3_panels(store, &panels, &options)?)
}

/// `dir/<name>.svg` and its PNG.
fn write_figure(
    out: &mut impl Write,
    dir: &std::path::Path,
    figure: &plot::Figure,
    db: &std::path::Path,
) -> Result<()> {
    let svg_path = dir.join(format!("{}.svg", figure.name));
    super::output::write_output(&svg_path, figure.svg.as_bytes(), Some(db))?;
    let png = plot::png::render(&figure.svg)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("failed to render {} as PNG", figure.name))?;
    let png_path = svg_path.with_extension("png");
    super::output::write_output(&png_path, &png, Some(db))?;
    writeln!(out, "wrote {} and .png", svg_path.display())?;
    // The data decides how long labels are; say so where one does not fit the page.
    let width = plot::print_width(figure.name);
    for problem in plot::png::text_problems(&figure.svg, width).map_err(anyhow::Error::msg)? {
        super::note!(
            "farm: {}: at {width} in wide, {problem}",
            svg_path.display()
        );
    }
    Ok(())
}
