//! Compiles the root package's `sg-slam goto` subcommand module (`src/cli/goto.rs`) against this
//! crate alone and runs it, so the command can be exercised without building the whole system:
//! `cargo run -p sg-robot --example goto_cli_check -- --map RUN_DIR --object chair --sim`.

#[path = "../../../src/cli/goto.rs"]
mod goto;

use clap::Parser;

/// `sg-slam goto`, standalone.
#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    args: goto::GotoArgs,
}

fn main() -> anyhow::Result<()> {
    goto::run(Cli::parse().args)
}
