//! `nekton`: the command-line front door to Nekton (generate, run, evaluate), a thin layer over
//! the `nekton-pipeline` library.
//!
//! Errors are printed as one line on stderr. Exit codes: 0 success, 2 bad input (a scenario,
//! dataset or results file that is missing or malformed, or bad arguments), 1 anything else.

mod bench;
mod cli;
mod errors;
mod node;
mod progress;
mod view;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::install_panic_hook();
    cli::main()
}
