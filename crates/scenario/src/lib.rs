//! The scenario: the TOML file from which a whole dataset follows deterministically.
//!
//! This crate owns the schema ([`schema`], every key documented with its default), its
//! validation (errors name the field and the allowed range, e.g.
//! `camera.hfov_deg = 190: must be in (10, 170)`), and the seeded random streams ([`rng`]), one
//! per noise source, derived from `seed` and the source's name. Unknown keys are errors.

pub mod rng;
pub mod schema;
mod validate;

use std::path::Path;

pub use schema::{
    Camera, Comm, Depth, Disturbance, Formation, Imu, Jerlov, Layout, PathKind, Robot, Scenario,
    Seabed, TagFamily, Tags, Texture, Water,
};
pub use validate::{grid_shape, tag_capacity};

/// Acoustic link strength D ∈ (0, 1) at `range_m`: logistic, 0.5 at `half_range_m`, falling
/// off over `falloff_m` (`[comm]`'s `range_m` and `falloff_m`; a recorded dataset's link model).
pub fn link_strength(range_m: f64, half_range_m: f64, falloff_m: f64) -> f64 {
    1.0 / (1.0 + ((range_m - half_range_m) / falloff_m).exp())
}

/// Why a scenario could not be loaded. Display is one line.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax error or a key/type mismatch, at a 1-based line and column.
    #[error("{line}:{column}: {message}")]
    Parse {
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser said, on one line.
        message: String,
    },
    /// A value outside its allowed range, or fields that contradict each other.
    #[error("{field} {message}")]
    Invalid {
        /// TOML path of the field, e.g. `robot[0].start`.
        field: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The scenario could not be written out as TOML.
    #[error("cannot serialise the scenario: {0}")]
    Serialize(String),
}

/// 1-based line and column of a byte offset in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

impl Scenario {
    /// Parses, fills in defaults and validates a scenario from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_column(text, s.start));
            ScenarioError::Parse {
                line,
                column,
                message: e.message().replace('\n', " ").trim().to_owned(),
            }
        })?;
        validate::resolve_and_validate(&mut scenario)?;
        Ok(scenario)
    }

    /// Reads and validates a scenario file. Errors do not repeat the path: callers add it.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The scenario as TOML with every default filled in; parsing it gives the same scenario.
    pub fn to_toml_string(&self) -> Result<String, ScenarioError> {
        toml::to_string(self).map_err(|e| ScenarioError::Serialize(e.to_string()))
    }

    /// The random stream named `name` under this scenario's seed (see [`rng::stream`]).
    pub fn rng(&self, name: &str) -> rng::StreamRng {
        rng::stream(self.seed, name)
    }

    /// The robot named `name`.
    pub fn robot(&self, name: &str) -> Option<&Robot> {
        self.robots.iter().find(|r| r.name == name)
    }
}

#[cfg(test)]
mod tests;
