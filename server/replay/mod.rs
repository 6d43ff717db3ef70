//! `coop-teleop replay FILE`: a recording served to the same web console, read-only — no
//! control loop, no back end, nothing can move anything. The file is read once into memory
//! ([`recording`]); each connection has its own playback cursor ([`cursor`]); the HTTP and
//! WebSocket side is `web::replay`.

pub mod cursor;
pub mod recording;

use anyhow::Context;
use recording::Recording;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Options of `coop-teleop replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (an MCAP file written by `serve --record`; an unfinished one replays up
    /// to its last whole chunk).
    pub file: PathBuf,
    /// Address to listen on (default: the recorded config's `server.bind`). 127.0.0.1:0 picks
    /// a free port.
    #[arg(long)]
    pub bind: Option<String>,
    /// Playback speed each connection starts at, times real time (0.1 to 10).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
}

/// Reads a recording file whole.
pub fn load(file: &Path) -> anyhow::Result<Recording> {
    let bytes = std::fs::read(file).with_context(|| format!("cannot read {}", file.display()))?;
    let name = file.file_name().map_or_else(
        || file.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let rec = Recording::read(&bytes, &name)
        .with_context(|| format!("cannot replay {}", file.display()))?;
    if let Some(why) = &rec.truncated {
        tracing::warn!(
            "{name} was not finished ({why}): it is read up to its last whole chunk, {:.1} s",
            rec.end() - rec.start()
        );
    }
    Ok(rec)
}

/// `coop-teleop replay`: serves the recording until Ctrl-C or SIGTERM.
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    crate::runtime::init_logging();
    use crate::protocol::client::{MAX_PLAYBACK_SPEED, MIN_PLAYBACK_SPEED};
    if !(args.speed.is_finite() && (MIN_PLAYBACK_SPEED..=MAX_PLAYBACK_SPEED).contains(&args.speed))
    {
        anyhow::bail!(
            "--speed {} is outside {MIN_PLAYBACK_SPEED} to {MAX_PLAYBACK_SPEED}",
            args.speed
        );
    }
    let rec = Arc::new(load(&args.file)?);
    let plan = crate::config::from_text(
        &rec.config,
        Path::new(&format!("{} (recorded config.toml)", rec.name)),
    )
    .context("the recorded config does not load")?;
    let bind = args.bind.unwrap_or_else(|| plan.server.bind.clone());
    let runtime = crate::runtime::async_runtime()?;
    runtime.block_on(async move {
        let mut signals = crate::runtime::signals::Signals::watch()?;
        let running = crate::web::replay::start(Arc::clone(&rec), &plan, &bind, args.speed).await?;
        tracing::info!(
            "replaying {}: system `{}`, {} states over {:.1} s, {} events, {} chunks \
             ({:.1} MB in memory)",
            rec.name,
            plan.system.name,
            rec.states.len(),
            rec.end() - rec.start(),
            rec.events.len(),
            rec.chunk_count(),
            rec.memory_bytes() as f64 / 1e6
        );
        println!("listening on http://{}", running.addr);
        println!("replay: {} (everyone observes; nothing moves)", rec.name);
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let why = signals.next().await?;
        tracing::info!("replay stopped ({why})");
        running.shutdown().await;
        Ok(())
    })
}
