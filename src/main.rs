//! `nekton`: the command-line front door to Nekton (generate, run, evaluate).
//!
//! Errors are printed as one line on stderr. Exit codes: 0 success, 2 bad input (a scenario,
//! dataset or results file that is missing or malformed, or bad arguments), 1 anything else.

mod bench;
mod central;
mod cli;
mod eval_cmd;
mod generate;
mod predict;
mod progress;
mod render;
mod run;
mod team;

use std::process::ExitCode;

fn main() -> ExitCode {
    cli::install_panic_hook();
    cli::main()
}
