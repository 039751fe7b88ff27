//! Subcommands of the `sg-slam` binary, one module each.

pub mod demo;
pub mod detect;
pub mod eval;
pub mod goto;
pub mod ros1;
pub mod ros2;
pub mod run;
pub mod sim;

/// Prints `error` and its chain of causes to stderr (without a backtrace).
pub fn print_error(error: &anyhow::Error) {
    eprintln!("Error: {error}");
    let mut causes = error.chain().skip(1).peekable();
    if causes.peek().is_some() {
        eprintln!("\nCaused by:");
        for cause in causes {
            eprintln!("    {cause}");
        }
    }
}
