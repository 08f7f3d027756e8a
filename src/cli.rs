//! Argument parsing, subcommand dispatch and error reporting.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use nekton_scenario::{Scenario, ScenarioError};

/// Exit code for bad input (clap uses the same for bad arguments).
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for every other failure.
const EXIT_FAILURE: u8 = 1;

#[derive(Parser)]
#[command(
    name = "nekton",
    version,
    about = "Multi-robot underwater visual SLAM with fiducials"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario file and print it with every default filled in.
    Validate {
        /// The scenario TOML (e.g. datasets/tiny.toml).
        scenario: PathBuf,
    },
    /// Simulate a scenario and write its dataset (DATASET/ of datasets/FORMAT.md).
    Generate {
        /// The scenario TOML.
        scenario: PathBuf,
        /// The dataset directory to create.
        #[arg(long)]
        out: PathBuf,
        /// Write everything but the camera images (IMU, depth, links, truth, labels).
        #[arg(long)]
        no_images: bool,
        /// Replace an existing dataset at --out.
        #[arg(long)]
        force: bool,
    },
}

/// An error that is the user's input's fault: reported with exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

/// Parses arguments, runs the subcommand, and turns any error into one line and an exit code.
pub(crate) fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let line = format!("{err:#}").replace('\n', " ");
            // Nothing sensible is left to do if stderr itself is gone.
            let _ = writeln!(std::io::stderr(), "error: {line}");
            if err.chain().any(|c| c.is::<BadInput>()) {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Validate { scenario } => {
            let s = load_scenario(&scenario)?;
            let text = s.to_toml_string()?;
            std::io::stdout()
                .write_all(text.as_bytes())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Generate {
            scenario,
            out,
            no_images,
            force,
        } => {
            if !no_images {
                return Err(bad_input(anyhow::anyhow!(
                    "generate: image rendering has not landed yet (renderer issue); pass --no-images"
                )));
            }
            let s = load_scenario(&scenario)?;
            let summary = crate::generate::generate(&s, &out, force)?;
            writeln!(std::io::stdout(), "{}: {summary}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
    }
}

/// Marks an error as the user's input's fault (exit code 2), keeping its message.
pub(crate) fn bad_input(err: impl Into<anyhow::Error>) -> anyhow::Error {
    let err = err.into();
    anyhow::Error::new(BadInput(format!("{err:#}")))
}

/// Loads a scenario, reporting any problem as bad input that names the file.
pub(crate) fn load_scenario(path: &Path) -> anyhow::Result<Scenario> {
    Scenario::load(path).map_err(|e| {
        let msg = match &e {
            // The I/O error already names the path.
            ScenarioError::Io { .. } => e.to_string(),
            // `file:line:column: message`, like a compiler.
            ScenarioError::Parse { .. } => format!("{}:{e}", path.display()),
            _ => format!("{}: {e}", path.display()),
        };
        anyhow::Error::new(BadInput(msg))
    })
}

/// A panic is a bug, but the user still gets one line and a non-zero exit, not a backtrace.
pub(crate) fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let location = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()));
        let payload = info
            .payload()
            .downcast_ref::<&str>()
            .map(ToString::to_string)
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let _ = writeln!(
            std::io::stderr(),
            "error: internal error (a bug in nekton, please report it): {}{}",
            payload.replace('\n', " "),
            location.unwrap_or_default()
        );
    }));
}
