//! The `sg-slam` command-line interface: one subcommand per job (`demo`, `eval`, `run`, ...).
//! Each subcommand lives in its own module under `src/cli/`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// SG-SLAM: RGB-D visual SLAM for dynamic scenes, with semantic, occupancy and dense maps.
#[derive(Debug, Parser)]
#[command(name = "sg-slam", version, about, long_about = None)]
struct Cli {
    /// Log level filter (error, warn, info, debug, trace), or a tracing-subscriber directive.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs the demo on built-in synthetic data (needs nothing downloaded).
    Demo(cli::demo::DemoArgs),
    /// Tracks a TUM-layout RGB-D sequence; writes trajectories and a timing report.
    Run(cli::run::RunArgs),
    /// Evaluates an estimated trajectory against ground truth (ATE/RPE as evo computes them).
    Eval(cli::eval::EvalArgs),
    /// Runs the object detector on images and prints, saves or draws the detections.
    Detect(cli::detect::DetectArgs),
    /// Writes a synthetic dynamic RGB-D sequence, or adds moving people to a real one.
    Sim(cli::sim::SimArgs),
    /// Plans a path to a semantic object ("chair" or an id) on a run's maps; `--sim` drives it.
    Goto(cli::goto::GotoArgs),
    /// ROS 1: runs on a `.bag` file, lists a bag's topics.
    Ros1(cli::ros1::Ros1Args),
    /// ROS 2: writes a run's outputs as an MCAP file with ROS 2 encodings.
    Ros2(cli::ros2::Ros2Args),
}

/// Exit status 1 with the error and its causes for a failed subcommand.
fn status(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            cli::print_error(&e);
            ExitCode::FAILURE
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_new(&cli.log)
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match cli.command {
        Command::Demo(args) => status(cli::demo::run(args)),
        Command::Run(args) => ExitCode::from(cli::run::run(args)),
        Command::Eval(args) => status(cli::eval::run(args)),
        Command::Detect(args) => status(cli::detect::run(args)),
        Command::Sim(args) => status(cli::sim::run(args)),
        Command::Goto(args) => status(cli::goto::run(args)),
        Command::Ros1(args) => status(cli::ros1::run(args)),
        Command::Ros2(args) => status(cli::ros2::run(args)),
    }
}
