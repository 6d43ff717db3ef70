//! The running console: config, back ends, control loop and web server, wired together.
//!
//! Lifecycle: [`Console::start`] loads nothing itself (it takes a [`Plan`]), starts the
//! back ends the plan names, starts the control-loop thread and the HTTP/WebSocket server, and returns the
//! bound address and operator token; [`Console::shutdown`] stops the loop (which sends every
//! base a zero velocity), then the servers, then finishes the recording. [`serve`] is the
//! binary's `serve` command around it.

mod backends;
pub(crate) mod control_loop;
pub(crate) mod desk;
pub(crate) mod journal;
pub mod signals;
pub(crate) mod snapshot;
pub(crate) mod timing;
mod wake;

use crate::backend::Clock;
use crate::config::{self, ConfigError, Plan};
use crate::control::Controller;
use crate::system::System;
use crate::web::listener;
use crate::web::tls::Tls;
pub use crate::web::tls::TlsSource;
use anyhow::Context;
use desk::Desk;
use journal::Journal;
use rand::Rng;
use snapshot::Snapshot;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{oneshot, watch};

/// The config the console runs when none is given.
pub const DEFAULT_CONFIG: &str = "config/sim-paper.toml";
/// A copy of it built into the binary, used when the file is not there (binary run elsewhere).
const BUILTIN_CONFIG: &str = include_str!("../../config/sim-paper.toml");

/// Options of `coop-teleop serve`.
#[derive(Debug, Default, clap::Args)]
pub struct ServeArgs {
    /// Config file. Default: config/sim-paper.toml (the paper's simulation; a built-in copy is
    /// used when the file is not found).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on, overriding the config's `server.bind`. 127.0.0.1:0 picks a free
    /// port; 0.0.0.0:8080 accepts browsers on other machines.
    #[arg(long)]
    pub bind: Option<String>,
    /// Operator token, at least 12 printable characters (default: a random one of 32 hex
    /// digits, printed at start).
    #[arg(long)]
    pub operator_token: Option<String>,
    /// Serve HTTPS/WSS with this PEM certificate chain (with `--tls-key`).
    #[arg(long, requires = "tls_key", conflicts_with = "tls")]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of `--tls-cert`.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Record the session to MCAP from the start, into this directory (see `[record]`).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Serve the live Foxglove feed (read-only) on this address, e.g. 127.0.0.1:8765,
    /// overriding `[foxglove] bind`.
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<String>,
    /// `--tls self-signed`: serve HTTPS/WSS with a certificate made at start for this
    /// machine's names and addresses; its SHA-256 fingerprint is printed to check against
    /// the browser's warning.
    #[arg(long, value_enum)]
    pub tls: Option<TlsMode>,
}

/// `--tls` modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TlsMode {
    /// A certificate made at start (for a lab without a CA).
    SelfSigned,
}

/// Shortest operator token accepted.
pub const MIN_TOKEN_LEN: usize = 12;

/// A running console.
pub struct Console {
    /// Where it listens.
    pub addr: SocketAddr,
    /// The operator token.
    pub token: String,
    /// The TLS certificate's SHA-256 fingerprint, when serving HTTPS.
    pub fingerprint: Option<String>,
    /// Where the Foxglove feed listens, when it is on.
    pub foxglove: Option<SocketAddr>,
    feed: Option<crate::foxglove::Feed>,
    stop_server: Option<oneshot::Sender<()>>,
    server: Option<tokio::task::JoinHandle<()>>,
    control: Option<control_loop::LoopHandle>,
    gamepad: Option<crate::gamepad::GamepadHandle>,
    journal: Arc<Journal>,
    /// Observers' writers run here, not on the main runtime.
    observer_lane: Option<crate::web::lane::ObserverLane>,
}

/// How to start a console besides its plan.
#[derive(Clone, Debug)]
pub struct Launch {
    /// Address to listen on.
    pub bind: String,
    /// The operator token.
    pub token: String,
    /// Serve HTTPS/WSS.
    pub tls: Option<TlsSource>,
    /// The config file's text (attached to recordings).
    pub config_text: String,
    /// Record from the start into this directory.
    pub record: Option<PathBuf>,
    /// Serve the Foxglove feed on this address (else on `[foxglove] bind`, if set).
    pub foxglove: Option<String>,
}

/// Loads a config file, or the built-in paper simulation for the default path when the file is
/// missing. Returns the plan and where it came from.
pub fn load_config(path: Option<&Path>) -> Result<(Plan, String), ConfigError> {
    match path {
        Some(p) => Ok((config::load(p)?, p.display().to_string())),
        None if Path::new(DEFAULT_CONFIG).exists() => Ok((
            config::load(Path::new(DEFAULT_CONFIG))?,
            DEFAULT_CONFIG.to_string(),
        )),
        None => Ok((
            config::from_text(BUILTIN_CONFIG, Path::new("built-in sim-paper.toml"))?,
            "built-in copy of config/sim-paper.toml".into(),
        )),
    }
}

/// A random operator token (128 bits, hex).
pub fn random_token() -> String {
    let bytes: [u8; 16] = rand::rng().random();
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Console {
    /// Starts everything on the current tokio runtime.
    pub async fn start(plan: Plan, launch: Launch) -> anyhow::Result<Console> {
        let Launch {
            bind,
            token,
            tls,
            config_text,
            record,
            foxglove,
        } = launch;
        let (bind, tls) = (bind.as_str(), tls.as_ref());
        if token.len() < MIN_TOKEN_LEN
            || token.len() > 256
            || !token.chars().all(|c| c.is_ascii_graphic())
        {
            anyhow::bail!(
                "the operator token must be {MIN_TOKEN_LEN} to 256 printable ASCII characters \
                 without spaces (leave --operator-token out for a random one)"
            );
        }
        let system = Arc::new(plan.system.clone());
        let clock = Clock::start();
        let handle = tokio::runtime::Handle::current();
        let backends = backends::start(&plan.backends, &system, &handle, clock)?;
        let controller = Controller::new(Arc::clone(&system), plan.control.clone())
            .with_filter(plan.filter.clone());
        let (desk, requests) = Desk::new(token.clone());
        let desk = Arc::new(desk);
        let initial = initial_snapshot(&system, &plan);
        let (snap_tx, snap_rx) = watch::channel(Arc::new(initial));
        let feed_snapshots = snap_rx.clone();
        let (journal, journal_tx) = Journal::start(
            Arc::clone(&system),
            Arc::clone(&desk),
            plan.control.rate_hz,
            config_text,
            PathBuf::from(&plan.record.dir),
            record.or_else(|| {
                plan.record
                    .on_start
                    .then(|| PathBuf::from(&plan.record.dir))
            }),
        )
        .context("cannot start the journal thread")?;
        let journal = Arc::new(journal);
        let control = control_loop::spawn(control_loop::LoopParts {
            controller,
            backends,
            desk: Arc::clone(&desk),
            requests,
            clock,
            rate_hz: plan.control.rate_hz,
            snapshots: snap_tx,
            journal: journal_tx,
        })
        .context("cannot start the control loop thread")?;
        let tls = tls.map(Tls::new).transpose()?;
        let (listener, addr, limits) = listen(bind, plan.server.max_connections).await?;
        let gamepad =
            crate::gamepad::spawn(&plan.gamepad, Arc::clone(&desk), clock, snap_rx.clone());
        let feed = match foxglove.or_else(|| plan.foxglove.bind.clone()) {
            Some(bind) => Some(
                crate::foxglove::Feed::start(
                    &bind,
                    &plan.foxglove,
                    &plan.server.allowed_hosts,
                    crate::foxglove::hub::Sources {
                        system: Arc::clone(&system),
                        desk: Arc::clone(&desk),
                        snapshots: feed_snapshots,
                        journal: Arc::clone(&journal.shared),
                        rate_hz: plan.foxglove.rate_hz,
                    },
                )
                .await?,
            ),
            None => None,
        };
        let registry = Arc::new(listener::Registry::default());
        let observer_lane = crate::web::lane::ObserverLane::start()
            .context("cannot start the observers' writer thread")?;
        let app = crate::web::app(
            &plan,
            Arc::clone(&system),
            desk,
            clock,
            snap_rx,
            Arc::clone(&journal),
            crate::web::Serving {
                tls: tls.is_some(),
                connections: Arc::clone(&registry),
                max_connections: limits.max_connections,
                observer_lane: observer_lane.handle().clone(),
            },
        );
        let router = crate::web::router(app);
        let (stop_tx, stop_rx) = oneshot::channel::<()>();
        let fingerprint = tls.as_ref().map(|t| t.fingerprint.clone());
        let acceptor = tls.map(|t| t.acceptor);
        let server = tokio::spawn(listener::serve(
            listener, router, limits, registry, acceptor, stop_rx,
        ));
        Ok(Console {
            addr,
            token,
            fingerprint,
            foxglove: feed.as_ref().map(|f| f.addr),
            feed,
            stop_server: Some(stop_tx),
            server: Some(server),
            control: Some(control),
            gamepad,
            journal,
            observer_lane: Some(observer_lane),
        })
    }

    /// Stops the loop first (every base gets zero velocity, at once), then the servers, then
    /// finishes the recording.
    pub async fn shutdown(mut self) {
        if let Some(c) = self.control.take() {
            let _ = tokio::task::spawn_blocking(move || c.stop()).await;
        }
        if let Some(tx) = self.stop_server.take() {
            let _ = tx.send(());
        }
        if let Some(feed) = self.feed.take() {
            feed.stop();
        }
        if let Some(s) = self.server.take() {
            // Open WebSockets do not end a graceful shutdown; give it a moment, then move on.
            let _ = tokio::time::timeout(std::time::Duration::from_secs(2), s).await;
        }
        // Whatever observers' writers are left end with their runtime.
        drop(self.observer_lane.take());
        drop(self.gamepad.take());
        // The loop is gone, so is the journal's input: it finishes the recording's file.
        let journal = Arc::clone(&self.journal);
        let _ = tokio::task::spawn_blocking(move || journal.join(Duration::from_secs(5))).await;
    }
}

/// The async runtime the web server (live or replay) runs on: two workers, the loop has its
/// own thread.
pub(crate) fn async_runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// The console's listening socket on `bind`, its address, and the connection cap
/// (`max_connections`, lowered to what the open-file limit allows).
pub(crate) async fn listen(
    bind: &str,
    max_connections: usize,
) -> anyhow::Result<(tokio::net::TcpListener, SocketAddr, listener::Limits)> {
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .with_context(|| format!("cannot listen on {bind}"))?;
    let addr = listener.local_addr()?;
    let limits = listener::Limits {
        max_connections: listener::connection_cap(max_connections),
    };
    Ok((listener, addr, limits))
}

/// Names a self-signed certificate is made for: `localhost`, this machine's name, the bind
/// address when it is a specific one, and the loopback addresses.
fn certificate_names(bind: &str) -> Vec<String> {
    let mut names = vec!["localhost".to_string(), "127.0.0.1".into(), "::1".into()];
    if let Ok(host) = std::fs::read_to_string("/proc/sys/kernel/hostname") {
        let host = host.trim();
        if !host.is_empty() {
            names.push(host.to_string());
            names.push(format!("{host}.local"));
        }
    }
    if let Ok(addr) = bind.parse::<SocketAddr>()
        && !addr.ip().is_unspecified()
        && !addr.ip().is_loopback()
    {
        names.push(addr.ip().to_string());
    }
    names
}

/// The snapshot served before the loop's first tick: one controller step with no feedback.
fn initial_snapshot(system: &Arc<System>, plan: &Plan) -> Snapshot {
    let (n, m) = (system.n(), system.m());
    let mut c = Controller::new(Arc::clone(system), plan.control.clone());
    let input = crate::control::TickInput {
        time: 0.0,
        operator: Default::default(),
        events: vec![],
        bases: vec![
            crate::control::BaseFeedback {
                world_from_body: None,
                link_ok: false
            };
            m
        ],
        arms: vec![
            crate::control::ArmFeedback {
                mount_from_ee: None,
                link_ok: false,
                gripper: None,
            };
            n
        ],
    };
    let mut output = c.step(&input);
    // Not a tick of the loop (whose first is tick 1): what clients see before it runs.
    output.tick = 0;
    let down = || crate::backend::Link::down("none", "starting");
    Snapshot {
        output,
        last_world_from_base: vec![None; m],
        mount_from_ee: vec![None; n],
        base_links: (0..m).map(|_| down()).collect(),
        arm_links: (0..n).map(|_| down()).collect(),
        gripper_links: vec![None; n],
        odometry: vec![None; m],
        localisation: down(),
        truth: None,
        operator: Default::default(),
        motion: Default::default(),
        stats: Default::default(),
        object_axes: c.object_axes(),
        stops_applied: 0,
        estop_by: None,
        anchored: Default::default(),
    }
}

/// Set when something went wrong that the console cannot run on with (a panic anywhere).
static FATAL: tokio::sync::Notify = tokio::sync::Notify::const_new();
static FATAL_SET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Tells `serve` to stop the console (every base gets zero) and exit with an error.
pub fn fatal() {
    FATAL_SET.store(true, std::sync::atomic::Ordering::SeqCst);
    FATAL.notify_one();
}

/// Makes a panic in any thread stop the console: the panic is reported as usual, then
/// [`fatal`] asks `serve` to send every base zero and exit.
fn stop_on_panic() {
    let report = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        report(info);
        fatal();
    }));
}

/// Why the console stops.
#[derive(Clone, Debug)]
enum Ending {
    /// A signal asked it to (its name).
    Signal(String),
    /// A panic somewhere.
    Fatal,
}

/// Logs to stderr at `RUST_LOG` (default `info`): the binary's servers (`serve`, `replay`).
pub fn init_logging() {
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// `coop-teleop serve`: runs the console until Ctrl-C or SIGTERM.
pub fn serve(args: ServeArgs) -> anyhow::Result<()> {
    init_logging();
    stop_on_panic();
    let (plan, source) = load_config(args.config.as_deref())?;
    let bind = args.bind.unwrap_or_else(|| plan.server.bind.clone());
    let token = args.operator_token.unwrap_or_else(random_token);
    let tls = match (&args.tls_cert, &args.tls_key, args.tls) {
        (Some(cert), Some(key), _) => Some(TlsSource::Files {
            cert: cert.clone(),
            key: key.clone(),
        }),
        (_, _, Some(TlsMode::SelfSigned)) => Some(TlsSource::SelfSigned {
            names: certificate_names(&bind),
        }),
        _ => None,
    };
    let runtime = async_runtime()?;
    runtime.block_on(async move {
        // Before anything moves: from here on no signal ends the process unseen.
        let mut signals = signals::Signals::watch()?;
        tracing::info!(
            "system `{}` from {source}: {} arm(s), {} base(s)",
            plan.system.name,
            plan.system.n(),
            plan.system.m()
        );
        let config_text = match args.config.as_deref() {
            Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
            None => std::fs::read_to_string(DEFAULT_CONFIG)
                .unwrap_or_else(|_| BUILTIN_CONFIG.to_string()),
        };
        let launch = Launch {
            bind,
            token,
            tls,
            config_text,
            record: args.record,
            foxglove: args.foxglove,
        };
        let console = Console::start(plan, launch).await?;
        let addr = console.addr;
        let scheme = if console.fingerprint.is_some() {
            "https"
        } else {
            "http"
        };
        println!("listening on {scheme}://{addr}");
        if let Some(f) = console.foxglove {
            println!("foxglove feed: ws://{f} (read-only)");
        }
        println!("operator: {scheme}://{addr}/?token={}", console.token);
        if let Some(f) = &console.fingerprint {
            println!("TLS certificate SHA-256 fingerprint: {f}");
        }
        if addr.ip().is_unspecified() {
            println!(
                "(from other machines use this machine's address instead of {})",
                addr.ip()
            );
        }
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let ending = tokio::select! {
            name = signals.next() => Ending::Signal(name?),
            _ = FATAL.notified() => Ending::Fatal,
        };
        let why = match &ending {
            Ending::Signal(name) => name.as_str(),
            Ending::Fatal => "internal error",
        };
        tracing::info!("shutting down ({why}): stopping all bases");
        console.shutdown().await;
        if matches!(ending, Ending::Fatal) || FATAL_SET.load(std::sync::atomic::Ordering::SeqCst) {
            anyhow::bail!("the console stopped after an internal error (every base was sent zero)");
        }
        if let Ending::Signal(name) = &ending
            && !signals::ASKED.contains(&name.as_str())
        {
            anyhow::bail!("the console was stopped by {name} (every base was sent zero)");
        }
        Ok(())
    })
}
