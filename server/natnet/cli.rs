//! `coop-teleop natnet …`: lab commands to see what Motive streams.

use clap::Subcommand;

/// The `natnet` subcommands.
#[derive(Debug, Subcommand)]
pub enum NatnetCommand {
    /// Print the rigid bodies received from Motive.
    Listen,
    /// Decode raw NatNet packet files.
    Decode,
}

/// Runs a `natnet` subcommand.
pub fn run(cmd: NatnetCommand) -> anyhow::Result<()> {
    anyhow::bail!("natnet {cmd:?} is being implemented")
}
