//! Nekton as a library: generate synthetic datasets, run the pipeline on them (front-end,
//! data association, SEIF/ESEIF/EKF back-end, team merging over the acoustic links), write
//! RESULTS/ and evaluate them, from a Rust program instead of the `nekton` command.
//!
//! Every entry point takes paths of the directories of `datasets/FORMAT.md` (a DATASET/ from
//! [`generate()`] or any tool that writes the format, a RESULTS/ that [`run()`] writes), the
//! settings as plain structs ([`RunOptions`]), and an [`Observer`] that receives progress,
//! warnings and notes ([`Quiet`] to ignore them). Errors are one [`Error`] type that says
//! whether the input was at fault. Results are deterministic: the same dataset and options
//! give the same RESULTS/ byte for byte (but `timing.json` and the `*_ms` columns of
//! `timing.csv`, which measure wall time), whatever the thread count.
//!
//! Two robots, generated, run and evaluated (`examples/two_robots.rs`, run by the tests):
//!
//! ```no_run
#![doc = include_str!("../examples/two_robots.rs")]
//! ```
//!
//! The stages are public too, for a program that drives the robots itself:
//! [`input::load_robot`] reads a robot's sensors and runs its front-end (or
//! [`input::robot_sensors`] reads the sensors alone, for a live camera), [`detection`] turns
//! a front-end's output into detections, [`association::Associator`] matches them with a
//! filter's landmarks ([`association::make_backend`] makes the filter), and
//! [`team::run_team`] (decentral or alone) and [`central::run_central`] drive several robots
//! to a [`team::TeamOutcome`] (what [`run()`] writes as RESULTS/).

pub mod assemble;
pub mod association;
pub mod central;
pub mod detection;
pub mod envelope;
mod error;
pub mod evaluate;
pub mod generate;
pub mod input;
pub mod node;
mod observer;
mod options;
pub mod output;
pub mod predict;
pub mod recorded;
pub mod render;
mod run;
pub mod score;
pub mod team;
pub mod text;
mod views;
#[cfg(feature = "zenoh")]
pub mod zenoh_transport;

pub use error::{Error, Result, bad_input};
pub use evaluate::{EvalOutput, demo, evaluate, load_scenario};
pub use generate::{Summary as GenerateSummary, generate};
pub use observer::{Observer, Quiet};
pub use options::{
    AssociationKind, BackendKind, DEFAULT_COUPLING_SIGMA_M, FrontendKind, MAX_BUDGET_S, MergeKind,
    ModeKind, RunOptions, Setting, check_budget, check_tag_size,
};
pub use run::{RunSummary, detect, run};
