//! The `coop-teleop` binary: the console server and its lab commands.
//!
//! `coop-teleop` alone runs the console on the paper's simulated system; see `--help`.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "coop-teleop",
    version,
    about = "Cooperative teleoperation console for several mobile manipulators"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the console (the default): control loop, robots, motion capture, web UI.
    Serve(coop_teleop::runtime::ServeArgs),
    /// Count (and list) the modes of a system: Equation (1) per group.
    Modes {
        /// Number of arms (manipulators), n >= 2.
        #[arg(long, required_unless_present = "config")]
        arms: Option<u64>,
        /// Number of mobile bases, m >= 0.
        #[arg(long, default_value_t = 0)]
        bases: u64,
        /// Take n, m and the part ids from a config file instead.
        #[arg(long, conflicts_with = "arms")]
        config: Option<PathBuf>,
        /// Print exactly one JSON object.
        #[arg(long)]
        json: bool,
        /// Also list every mode (small systems only).
        #[arg(long)]
        list: bool,
    },
    /// Validate a config file and print the system summary.
    CheckConfig {
        /// The config file.
        file: PathBuf,
    },
    /// Run the control benchmarks: deterministic simulated scenarios on every shipped config
    /// (or the given ones), faster than real time, with a table of follower errors, grasp
    /// strain, reach margins and speeds, and the goals checked.
    Bench {
        /// Config files (default: every simulated config in config/).
        #[arg(long = "config")]
        configs: Vec<PathBuf>,
        /// Print one JSON object (scenarios, metrics, goals) instead of the table.
        #[arg(long)]
        json: bool,
        /// Only scenarios of this group.
        #[arg(long)]
        group: Option<u8>,
        /// Worker threads (default: the machine's cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Run only the first scenario of this manoeuvre (with `--config`, and `--group`) and
        /// print its time series as CSV, one row per tick.
        #[arg(long, value_name = "MANOEUVRE")]
        trace: Option<String>,
        /// With `--trace`: the stick deflection of the scenario (1 or 0.5).
        #[arg(long, default_value_t = 1.0)]
        stick: f64,
        /// With `--trace`: run the scenario without localisation noise.
        #[arg(long)]
        quiet: bool,
    },
    /// OptiTrack NatNet tools.
    #[command(subcommand)]
    Natnet(coop_teleop::natnet::cli::NatnetCommand),
    /// Load a running console the way an attacker would (observers, a stalled client, a
    /// flooder, a blind operator, a slowloris) and print what its operator feels, phase by
    /// phase, against the quiet figures. Sends only deadman-released commands.
    Loadtest(coop_teleop::loadtest::LoadtestArgs),
    /// Serve a recording (`serve --record`) to the web console with a timeline: everyone
    /// observes, each with their own play/pause, speed and seek; nothing moves.
    Replay(coop_teleop::replay::ReplayArgs),
    /// Render one of the paper's figure types from a recording as SVG (`--list` names them).
    Plot(coop_teleop::plot::PlotArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        None => coop_teleop::runtime::serve(coop_teleop::runtime::ServeArgs::default()),
        Some(Command::Serve(args)) => coop_teleop::runtime::serve(args),
        Some(Command::Modes {
            arms,
            bases,
            config,
            json,
            list,
        }) => {
            let system = match (config, arms) {
                (Some(file), _) => coop_teleop::config::load(&file)?.system,
                (None, Some(n)) => {
                    coop_teleop::cli::synthetic_system(n, bases).map_err(anyhow::Error::msg)?
                }
                (None, None) => anyhow::bail!("give --arms N (and --bases M), or --config FILE"),
            };
            let report =
                coop_teleop::cli::modes_report(&system, json, list).map_err(anyhow::Error::msg)?;
            print!("{report}");
            if json {
                println!();
            }
            Ok(())
        }
        Some(Command::CheckConfig { file }) => {
            // Exactly what `serve --config FILE` loads: it accepts what serve starts.
            let (plan, _) = coop_teleop::runtime::load_config(Some(&file))
                .with_context(|| "the config is not valid")?;
            println!("{}: ok", file.display());
            print!("{}", coop_teleop::cli::plan_summary(&plan));
            Ok(())
        }
        Some(Command::Bench {
            configs,
            json,
            group,
            threads,
            trace,
            stick,
            quiet,
        }) => coop_teleop::bench::cli(
            &configs,
            json,
            group,
            threads,
            trace.map(|m| (m, stick, !quiet)),
        ),
        Some(Command::Natnet(cmd)) => coop_teleop::natnet::cli::run(cmd),
        Some(Command::Loadtest(args)) => coop_teleop::loadtest::run(args),
        Some(Command::Replay(args)) => coop_teleop::replay::run(args),
        Some(Command::Plot(args)) => coop_teleop::plot::run(args),
    }
}
