//! The command line's input errors: each is `nekton_pipeline::Error::BadInput`, exit code 2.

use std::path::Path;

use nekton_pipeline as pipeline;
use nekton_scenario::Scenario;

/// Marks an error as the user's input's fault (exit code 2), keeping its message.
pub(crate) use pipeline::bad_input;

/// Loads a scenario, reporting any problem as bad input that names the file.
pub(crate) fn load_scenario(path: &Path) -> anyhow::Result<Scenario> {
    Ok(pipeline::load_scenario(path)?)
}

/// A wall-time budget in seconds must be a finite number ≥ 0 (0: stop before the first frame).
pub(crate) fn check_budget(flag: &str, seconds: f64) -> anyhow::Result<()> {
    Ok(pipeline::check_budget(flag, seconds)?)
}
