//! The running console: control loop, back ends and server, wired together.

use std::path::PathBuf;

/// Options of `coop-teleop serve`.
#[derive(Debug, Default, clap::Args)]
pub struct ServeArgs {
    /// Config file. Default: config/sim-paper.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Address to listen on (overrides the config), e.g. 127.0.0.1:0 for a free port.
    #[arg(long)]
    pub bind: Option<String>,
    /// Operator token (default: a random one, printed at start).
    #[arg(long)]
    pub operator_token: Option<String>,
}

/// Runs the console until interrupted.
pub fn serve(args: ServeArgs) -> anyhow::Result<()> {
    anyhow::bail!("serve {args:?}: runtime under construction")
}
