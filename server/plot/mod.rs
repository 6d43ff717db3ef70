//! `coop-teleop plot FILE --figure NAME -o out.svg`: the paper's figure types drawn from a
//! recording — EE tracks during object roll and yaw (Figures 7-8), EE displacements (Figure 9),
//! the two bases and their difference during group 5 (Figure 13), EE positions during bimanual
//! manipulation (Figures 14-15), grasp strain and follower error — as SVG with plotters. The
//! samples ([`samples`]) become panels of named lines ([`figures`]), drawn by [`render`].

pub(crate) mod figures;
pub(crate) mod render;
pub(crate) mod samples;

use anyhow::Context;
use figures::{FIGURES, Names};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Options of `coop-teleop plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// The recording (an MCAP file written by `serve --record`).
    pub file: PathBuf,
    /// Which figure (`--list` names them).
    #[arg(long, required_unless_present = "list")]
    pub figure: Option<String>,
    /// Where to write the SVG.
    #[arg(short = 'o', long = "output", required_unless_present = "list")]
    pub output: Option<PathBuf>,
    /// List the figure types, and which of them this recording can make.
    #[arg(long)]
    pub list: bool,
    /// Start of the time range, seconds after the recording's first state.
    #[arg(long)]
    pub from: Option<f64>,
    /// End of the time range, seconds after the recording's first state.
    #[arg(long)]
    pub to: Option<f64>,
}

/// The part names of the recorded system, per unit.
fn names(rec: &crate::replay::recording::Recording) -> anyhow::Result<Names> {
    let plan = crate::config::from_text(
        &rec.config,
        Path::new(&format!("{} (recorded config.toml)", rec.name)),
    )
    .context("the recorded config does not load")?;
    let s = &plan.system;
    Ok(Names {
        arms: s
            .units
            .iter()
            .map(|u| u.arm.map(|i| s.arms[i].id.clone()))
            .collect(),
        bases: s
            .units
            .iter()
            .map(|u| u.base.map(|j| s.bases[j].id.clone()))
            .collect(),
    })
}

/// `coop-teleop plot`.
pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    if let (Some(a), Some(b)) = (args.from, args.to)
        && a.partial_cmp(&b) != Some(std::cmp::Ordering::Less)
    {
        anyhow::bail!("--from {a} must be before --to {b}");
    }
    let rec = crate::replay::load(&args.file)?;
    let names = names(&rec)?;
    let samples = samples::read(&rec, args.from, args.to)?;
    let can = figures::available(&samples, &names);
    if args.list {
        print!("{}", list(&can));
        return Ok(());
    }
    let (Some(name), Some(output)) = (args.figure.as_deref(), args.output.as_ref()) else {
        anyhow::bail!("give --figure NAME and -o FILE.svg (or --list)");
    };
    let Some(kind) = figures::find(name) else {
        anyhow::bail!(
            "no figure `{name}`; the figures are: {}",
            FIGURES
                .iter()
                .map(|f| f.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
    };
    let (t0, t1) = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => (a.time, b.time),
        _ => anyhow::bail!("{}: no state in this time range", rec.name),
    };
    let panels = kind.build(&samples, &names).map_err(|why| {
        let others = if can.is_empty() {
            "none".to_string()
        } else {
            can.join(", ")
        };
        anyhow::anyhow!(
            "{} cannot make the `{name}` figure: {why}. This recording (in this time range) can make: {others}",
            rec.name
        )
    })?;
    let title = format!("{} — {}, {t0:.1} to {t1:.1} s", kind.title, rec.name);
    let svg = render::svg(&title, &panels)?;
    std::fs::write(output, svg).with_context(|| format!("cannot write {}", output.display()))?;
    println!(
        "{}: {name} ({} panel(s)) from {}, {t0:.1} to {t1:.1} s",
        output.display(),
        panels.len(),
        rec.name
    );
    Ok(())
}

/// The `--list` text: every figure, marked when this recording can make it.
fn list(can: &[&str]) -> String {
    let mut out = String::new();
    for f in FIGURES {
        let mark = if can.contains(&f.name) { "yes" } else { " no" };
        let _ = writeln!(out, "{mark}  {:<15} {}", f.name, f.about);
    }
    let _ = writeln!(
        out,
        "(yes: this recording, in this time range, has the data for it)"
    );
    out
}
