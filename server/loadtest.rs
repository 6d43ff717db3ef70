//! `coop-teleop loadtest`: attacks a running console the way issue 11 did and measures what
//! its operator feels.
//!
//! An operator probe (see [`probe`]) holds the operator role for the whole run and measures
//! its round trip (`ping`/`pong`), the states it receives and the loop's figures in them, while
//! the server's process is sampled through `/proc` (resident memory, CPU time). Phases, each
//! `--phase-secs` long: quiet (the probe alone), N observers, a stalled observer (a tiny
//! receive buffer, never reads, sends WebSocket PINGs back to back) with a silent one,
//! flooding observers, a blind operator (takes over, keeps sending, never reads), a slowloris
//! (half-sent HTTP headers, and a frame header promising 1 MiB), and quiet again. Every figure
//! is printed with its ratio to the quiet phase, as a Markdown table or `--json`.
//!
//! **It never moves a robot**: the one command it sends, from every connection, has every axis
//! zero and the deadman released ([`net::released_command`]). It does take the operator role
//! (takeover): never run it against a console someone is operating.

mod net;
mod phases;
mod probe;
mod process;
mod report;
mod sleeper;

use anyhow::Context;
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Options of `coop-teleop loadtest`.
#[derive(Debug, Args)]
#[command(
    after_help = "It only ever sends commands with every axis zero and the deadman released: nothing \
moves. It takes the operator role (takeover) for the whole run: do not run it against a console \
someone operates. The server's memory and CPU are read from /proc, so the console must run on \
this machine (found by its port, or --pid)."
)]
pub struct LoadtestArgs {
    /// The console: http://HOST:PORT.
    #[arg(long)]
    url: String,
    /// The operator token (`serve --operator-token`).
    #[arg(long)]
    token: String,
    /// The console's process id (default: the process listening on the URL's port).
    #[arg(long)]
    pid: Option<u32>,
    /// Observers in the observers phase.
    #[arg(long, default_value_t = 200)]
    observers: usize,
    /// Flooding clients in the flood phase (two, as in issue 11: on two cores one leaves the
    /// operator's median round trip alone, two starve the operator).
    #[arg(long, default_value_t = 2)]
    flooders: usize,
    /// Half-open HTTP connections in the slowloris phase.
    #[arg(long, default_value_t = 200)]
    slowloris: usize,
    /// Length of each phase's measurement, seconds. 30 s gives 600 round trips per phase: a
    /// p99 of 200 (10 s) moves with the machine more than with the attack.
    #[arg(long, default_value_t = 30.0)]
    phase_secs: f64,
    /// The attack phases to run, in this order (quiet runs first and again last, always).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "observers,stalled,flood,blind,slowloris"
    )]
    phases: Vec<Attack>,
    /// Stop an attack that grows the server's resident memory beyond this, MiB (so that the
    /// tool does not get the machine's OOM killer to end the console).
    #[arg(long, default_value_t = 2048.0)]
    max_rss_mb: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
}

/// An attack phase.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Attack {
    /// N observers, each reading every state.
    Observers,
    /// An observer that never reads and sends PINGs back to back, and one that only never reads.
    Stalled,
    /// Observers (no token) sending junk and valid messages as fast as they can.
    Flood,
    /// A second operator that takes over, keeps sending commands and never reads.
    Blind,
    /// Half-sent HTTP requests, and a WebSocket frame that never completes.
    Slowloris,
}

/// A phase of the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum Phase {
    Quiet,
    Attack(Attack),
    QuietAfter,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Quiet => "quiet",
            Phase::Attack(Attack::Observers) => "observers",
            Phase::Attack(Attack::Stalled) => "stalled",
            Phase::Attack(Attack::Flood) => "flood",
            Phase::Attack(Attack::Blind) => "blind",
            Phase::Attack(Attack::Slowloris) => "slowloris",
            Phase::QuietAfter => "quiet after",
        }
    }
}

/// Runs `coop-teleop loadtest`.
pub fn run(args: LoadtestArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.phase_secs.is_finite() && (0.2..=3600.0).contains(&args.phase_secs),
        "--phase-secs must be between 0.2 and 3600"
    );
    anyhow::ensure!(args.max_rss_mb > 0.0, "--max-rss-mb must be positive");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("the tokio runtime")?;
    let result = rt.block_on(run_async(&args));
    rt.shutdown_timeout(Duration::from_secs(1));
    let report = result?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    if let Some(why) = &report.interrupted {
        anyhow::bail!("the run did not finish: {why}");
    }
    Ok(())
}

async fn run_async(args: &LoadtestArgs) -> anyhow::Result<report::Report> {
    let target = net::Target::resolve(&args.url, args.token.clone()).await?;
    let process = match args.pid {
        Some(pid) => process::Process { pid },
        None => process::find_listener(target.addr.port())?,
    };
    anyhow::ensure!(
        process.alive(),
        "no process {} (or it has exited)",
        process.pid
    );
    let epoch = Instant::now();
    let probe = probe::Probe::start(target.clone(), epoch)?;
    let server = match probe.ready(Duration::from_secs(10)).await {
        Ok(server) => server,
        Err(e) => {
            probe.stop();
            return Err(e);
        }
    };
    tracing::info!(pid = process.pid, ?server, "load test started");
    let sleeper = sleeper::Sleeper::start(server.loop_rate_hz.unwrap_or(250.0))
        .context("cannot start the machine sleeper thread")?;
    let ctx = Ctx {
        target,
        process,
        probe,
        secs: Duration::from_secs_f64(args.phase_secs),
        observers: args.observers,
        flooders: args.flooders,
        slowloris: args.slowloris,
        max_rss_mb: args.max_rss_mb,
        rss_capped: Arc::new(AtomicBool::new(false)),
        server: server.clone(),
        baseline_clients: Mutex::new(0),
        sleeper,
    };
    let mut report = report::Report::new(args, &ctx, server);
    let mut plan = vec![Phase::Quiet];
    plan.extend(args.phases.iter().map(|a| Phase::Attack(*a)));
    plan.push(Phase::QuietAfter);
    let done = Mutex::new(Vec::new());
    let all = async {
        for phase in plan {
            tracing::info!(phase = phase.name(), "phase");
            let result = ctx.run_phase(phase).await;
            let gone = !ctx.process.alive();
            lock(&done).push(result);
            if gone {
                return Some(format!(
                    "the console's process {} exited during the {} phase",
                    ctx.process.pid,
                    phase.name()
                ));
            }
        }
        None
    };
    report.interrupted = tokio::select! {
        gone = all => gone,
        signal = tokio::signal::ctrl_c() => Some(match signal {
            Ok(()) => "interrupted (Ctrl-C)".to_string(),
            Err(e) => format!("cannot listen for Ctrl-C: {e}"),
        }),
    };
    report.finish(std::mem::take(&mut *lock(&done)));
    ctx.probe.stop();
    Ok(report)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// What every phase uses.
struct Ctx {
    target: net::Target,
    process: process::Process,
    probe: probe::Probe,
    secs: Duration,
    observers: usize,
    flooders: usize,
    slowloris: usize,
    max_rss_mb: f64,
    /// Set while the server's RSS is over `max_rss_mb`: attacks stop growing it.
    rss_capped: Arc<AtomicBool>,
    server: probe::ServerInfo,
    /// Clients the server counts with only the probe connected (other users, or none).
    baseline_clients: Mutex<u64>,
    /// The machine's own missed ticks, to read the console's overruns against.
    sleeper: sleeper::Sleeper,
}

/// What one phase measured.
struct Measured {
    secs: f64,
    window: probe::Window,
    rss_start_mb: Option<f64>,
    rss_end_mb: Option<f64>,
    rss_peak_mb: Option<f64>,
    /// Seconds into the window of the RSS peak.
    rss_peak_at: f64,
    cpu_pct: Option<f64>,
    tool_cpu_pct: Option<f64>,
    /// Slots this tool's idle sleeper missed at the loop's rate during the phase.
    machine_missed: u64,
}

/// What a phase's clients report besides the measurement.
#[derive(Default)]
struct Outcome {
    notes: Vec<String>,
    details: serde_json::Map<String, serde_json::Value>,
}

impl Outcome {
    fn note(&mut self, text: impl Into<String>) {
        self.notes.push(text.into());
    }

    fn detail(&mut self, key: &str, value: impl Serialize) {
        if let Ok(v) = serde_json::to_value(value) {
            self.details.insert(key.to_string(), v);
        }
    }
}

impl Ctx {
    async fn run_phase(&self, phase: Phase) -> report::PhaseReport {
        let (measured, mut outcome) = match phase {
            Phase::Quiet | Phase::QuietAfter => {
                let deadline = tokio::time::Instant::now() + self.secs;
                let (m, _) = self.measure(deadline, async {}).await;
                (m, Outcome::default())
            }
            Phase::Attack(Attack::Observers) => phases::observers(self).await,
            Phase::Attack(Attack::Stalled) => phases::stalled(self).await,
            Phase::Attack(Attack::Flood) => phases::flood(self).await,
            Phase::Attack(Attack::Blind) => phases::blind(self).await,
            Phase::Attack(Attack::Slowloris) => phases::slowloris(self).await,
        };
        if phase == Phase::Quiet {
            *lock(&self.baseline_clients) = self.probe.live().observers.unwrap_or(0);
        } else {
            self.settle(&mut outcome).await;
        }
        report::PhaseReport::new(phase, measured, outcome, &self.server)
    }

    /// Measures one window: from now until `deadline`, while `attack` runs (an attack future
    /// must end by the deadline; it is cut 10 s after it).
    async fn measure<F: std::future::Future>(
        &self,
        deadline: tokio::time::Instant,
        attack: F,
    ) -> (Measured, Option<F::Output>) {
        self.rss_capped.store(false, Ordering::SeqCst);
        self.probe.begin();
        let started = Instant::now();
        let cpu0 = self.process.cpu_s();
        let own0 = process::own_cpu_s();
        let rss0 = self.process.rss_mb();
        let missed0 = self.sleeper.missed();
        let work = async {
            let out = tokio::time::timeout_at(deadline + Duration::from_secs(10), attack).await;
            tokio::time::sleep_until(deadline).await;
            out.ok()
        };
        let sample = async {
            let (mut peak, mut peak_at) = (rss0, 0.0);
            while tokio::time::Instant::now() < deadline {
                tokio::time::sleep(Duration::from_millis(100)).await;
                let Some(rss) = self.process.rss_mb() else {
                    break;
                };
                if peak.is_none_or(|p| rss > p) {
                    peak = Some(rss);
                    peak_at = started.elapsed().as_secs_f64();
                }
                if rss > self.max_rss_mb {
                    self.rss_capped.store(true, Ordering::SeqCst);
                }
            }
            (peak, peak_at)
        };
        let (out, (peak, peak_at)) = tokio::join!(work, sample);
        let window = self.probe.end();
        let secs = started.elapsed().as_secs_f64();
        let pct = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) if secs > 0.0 => Some((b - a) / secs * 100.0),
            _ => None,
        };
        let measured = Measured {
            secs,
            window,
            rss_start_mb: rss0,
            rss_end_mb: self.process.rss_mb(),
            rss_peak_mb: peak,
            rss_peak_at: peak_at,
            cpu_pct: pct(cpu0, self.process.cpu_s()),
            tool_cpu_pct: pct(own0, process::own_cpu_s()),
            machine_missed: self.sleeper.missed().saturating_sub(missed0),
        };
        (measured, out)
    }

    /// After a phase's clients are gone: waits (up to 5 s) until the server counts no more
    /// clients than in the quiet phase and the probe operates again, and says so if not.
    async fn settle(&self, outcome: &mut Outcome) {
        let baseline = *lock(&self.baseline_clients);
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let live = self.probe.live();
            let extra = live.observers.unwrap_or(0).saturating_sub(baseline);
            if extra == 0 && live.operating {
                break;
            }
            if Instant::now() >= deadline {
                if extra > 0 {
                    outcome.note(format!(
                        "5 s after the phase's clients closed, the server still counted {extra} more observers than in the quiet phase"
                    ));
                }
                if !live.operating {
                    outcome.note("the probe did not get the operator role back within 5 s");
                    self.probe.send(self.target.claim(true));
                }
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}
