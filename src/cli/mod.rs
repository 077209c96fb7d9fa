//! Subcommands of the `stride` program. Each lives in its own file with a clap `Args` struct and a `run`.
use clap::{Parser, Subcommand};

/// stride: multi-contact locomotion by optimal control.
#[derive(Debug, Parser)]
#[command(name = "stride", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
}

/// Dispatches a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
    }
}
