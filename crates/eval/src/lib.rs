//! Trajectory evaluation for Nekton: absolute and relative trajectory error (ATE/RPE, translation
//! part) after an optional Umeyama alignment, computed the way the evaluation tool evo
//! (github.com/MichaelGrupp/evo, `evo_ape` / `evo_rpe`) computes them, so that a number in a
//! Nekton report can be reproduced with evo on the same files and vice versa.
//!
//! The pipeline mirrors evo's command-line tools:
//! 1. read the reference and the estimate ([`io::read_tum`], [`io::read_euroc_csv`]; lenient
//!    readers for outside files, not Nekton's strict DATASET/ formats);
//! 2. match them by timestamp ([`associate()`]: for each pose of the shorter trajectory, the
//!    nearest stamp of the longer one within `t_max_diff`, default 0.01 s);
//! 3. optionally align the estimate to the reference ([`align::umeyama`]: SE(3), or Sim(3) with
//!    scale), fitted on all associated positions;
//! 4. compute per-pair errors and their statistics ([`ate()`], [`rpe()`], [`ErrorStats`]:
//!    rmse, mean, median, population std, min, max, sse).
//!
//! ```no_run
//! # fn main() -> Result<(), nekton_eval::EvalError> {
//! use nekton_eval::{Alignment, AssociateOptions, associate, ate, io};
//! let reference = io::read_tum("groundtruth.tum")?;
//! let estimate = io::read_tum("estimate.tum")?;
//! let pairs = associate(&reference, &estimate, &AssociateOptions::default())?;
//! let result = ate(&pairs.reference, &pairs.estimate, Alignment::Se3)?;
//! assert!(result.stats.rmse >= 0.0);
//! # Ok(())
//! # }
//! ```
//!
//! Conventions: poses are `world_from_body` ([`nekton_geom::Pose`]), timestamps are seconds as
//! `f64` (as in evo; EuRoC nanoseconds are divided by 1e9 in `f64`, exactly as evo's reader does),
//! positions are metres. The alignment is `reference_from_estimate` ([`Sim3`]), applied on the
//! left of every estimated pose.
//!
//! Parity target: evo 1.38 (the version that computed `shared/external/evo-reference`). It
//! differs from evo 1.36 in two places this crate follows: association searches sorted stamps by
//! bisection (equal stamps resolve to the last, not the first), and RPE pairs in metres start at
//! pose 0. Where evo has a quirk (a pose of the longer trajectory may be matched twice), this
//! crate reproduces it and says so in the function's doc.

pub mod align;
mod associate;
mod ate;
mod error;
pub mod io;
mod rpe;
mod search;
mod stats;
mod trajectory;

pub use align::{Alignment, Sim3};
pub use associate::{AssociateOptions, Association, DEFAULT_T_MAX_DIFF, associate};
pub use ate::{AteResult, ate};
pub use error::EvalError;
pub use rpe::{
    DEFAULT_REL_DELTA_TOL, Delta, RpeOptions, RpeResult, pairs_by_index, pairs_by_path, rpe,
};
pub use stats::ErrorStats;
pub use trajectory::Trajectory;
