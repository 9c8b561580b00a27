//! The `bonvol` command line: see `bonvol --help`.

use std::process::ExitCode;

fn main() -> ExitCode {
    bonvol_cli::run()
}

#[path = "cli/mod.rs"]
mod bonvol_cli;
